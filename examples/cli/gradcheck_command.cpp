// `den gradcheck`: the explicit backward passes of RP and DM against autograd and finite differences (float64).
#include "commands.h"

#include <den/modules/gradcheck.h>

#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>

namespace den::cli {
namespace {
nlohmann::json layer_json(const LayerReport& l) {
  nlohmann::json cases = nlohmann::json::array();
  for (const auto& c : l.cases) {
    cases.push_back({{"case", c.case_name},
                     {"rel_err_autograd", c.rel_err_autograd},
                     {"rel_err_fd", c.rel_err_fd},
                     {"rel_err_exact_fd", c.rel_err_exact_fd},
                     {"exact_fd_judged", c.exact_fd_resolvable},
                     {"eq11_vs_exact", c.eq11_vs_exact},
                     {"eq11_vs_exact_norm", c.eq11_vs_exact_norm}});
  }
  return {{"max_rel_err_autograd", l.max_rel_err_autograd},
          {"max_rel_err_fd", l.max_rel_err_fd},
          {"max_rel_err_exact_fd", l.max_rel_err_exact_fd},
          {"max_eq11_vs_exact", l.max_eq11_vs_exact},
          {"max_eq11_vs_exact_norm", l.max_eq11_vs_exact_norm},
          {"median_eq11_vs_exact_norm", l.median_eq11_vs_exact_norm},
          {"cases", cases}};
}
}  // namespace

void add_gradcheck_command(CLI::App& app, const GlobalOptions& global) {
  auto json = std::make_shared<bool>(false);
  auto seed = std::make_shared<uint64_t>(GradcheckOptions().seed());
  auto* cmd = app.add_subcommand("gradcheck", "Check the layers' explicit gradients (float64)");
  add_json_flag(*cmd, *json);
  cmd->add_option("--seed", *seed, "seed of the random cases");
  cmd->callback([json, seed, &global] {
    apply_threads(global);
    const GradcheckOptions opts = GradcheckOptions().seed(*seed);
    auto report = run_gradcheck(opts);
    nlohmann::json out = {{"reprojection", layer_json(report.reprojection)},
                          {"distance_measure", layer_json(report.distance_measure)},
                          {"tolerances", {{"autograd", opts.tol_autograd()}, {"fd", opts.tol_fd()}}},
                          {"passed", report.passed}};
    if (*json) {
      std::cout << out.dump() << std::endl;
    } else {
      for (const LayerReport* l : {&report.reprojection, &report.distance_measure}) {
        std::fprintf(stdout, "%-17s %-28s %12s %12s %12s %12s\n", l->layer.c_str(), "case", "vs autograd", "vs FD",
                     "exact vs FD", "Eq.11 gap|.|");
        for (const auto& c : l->cases)
          std::fprintf(stdout, "%-17s %-28s %12.3e %12.3e %12.3e %12.3e\n", "", c.case_name.c_str(),
                       c.rel_err_autograd, c.rel_err_fd, c.rel_err_exact_fd, c.eq11_vs_exact_norm);
      }
      std::fprintf(stdout, "passed: %s\n", report.passed ? "yes" : "no");
    }
    if (!report.passed) throw std::runtime_error("gradient check failed");
  });
}

}  // namespace den::cli
