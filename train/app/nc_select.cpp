#include <den/train/app/nc_select.h>

#include <den/io/files.h>
#include <den/io/folder_lock.h>
#include <den/io/plot.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

namespace den {
namespace fs = std::filesystem;

NcSweepResult sweep_nc(const RunOptions& options, const NcSweepOptions& sweep) {
  TORCH_CHECK(options.test_stride() > 0, "--nc auto scores each n_c on held-out images: set --test-images > 0");
  TORCH_CHECK(!sweep.candidates().empty(), "sweep_nc: no candidate n_c");
  NcSweepResult r;
  std::vector<nlohmann::json> results;
  FolderLock lock;  // the sweep's folder, claimed before the capture loads (den/io/folder_lock.h)
  if (!options.out().empty()) lock = FolderLock::acquire(options.out(), "den fit");
  const auto capture = load_prepared_capture(options);  // loaded and prepared once for every candidate
  for (int64_t n_c : sweep.candidates()) {
    TORCH_CHECK(n_c >= 1, "sweep_nc: candidate n_c must be >= 1, got ", n_c);
    auto o = options;
    o.n_c(n_c).resume(false);
    if (!options.out().empty()) o.out((fs::path(options.out()) / "nc_sweep" / ("nc" + std::to_string(n_c))).string());
    auto j = run_fit(o, capture);
    j.erase("trace");
    NcSweepRow row;
    row.n_c = n_c;
    row.psnr_db = j.at("psnr_db");
    row.psnr_test_db = j.at("psnr_test_db");
    row.rmse = j.at("rmse");
    row.rmse_test = j.at("rmse_test");
    row.seconds = j.at("seconds");
    r.rows.push_back(row);
    results.push_back(j);
    if (options.progress())
      std::cerr << "n_c " << n_c << ": train " << row.psnr_db << " dB, held out " << row.psnr_test_db << " dB ("
                << row.seconds << " s)\n";
  }
  double best = std::numeric_limits<double>::infinity();
  for (const auto& row : r.rows) best = std::min(best, row.rmse_test);
  size_t pick = 0;
  int64_t smallest = std::numeric_limits<int64_t>::max();
  for (size_t k = 0; k < r.rows.size(); ++k) {
    if (r.rows[k].rmse_test <= (1.0 + sweep.tolerance()) * best && r.rows[k].n_c < smallest) {
      smallest = r.rows[k].n_c;
      pick = k;
    }
  }
  r.chosen = r.rows[pick].n_c;
  r.chosen_metrics = results[pick];
  r.chosen_metrics["nc_sweep"] = nlohmann::json::array();
  for (const auto& row : r.rows)
    r.chosen_metrics["nc_sweep"].push_back({{"n_c", row.n_c}, {"psnr_db", row.psnr_db},
                                            {"psnr_test_db", row.psnr_test_db}, {"rmse_test", row.rmse_test}});
  r.chosen_metrics["nc_tolerance"] = sweep.tolerance();
  if (!options.out().empty()) {
    const fs::path out = options.out();
    std::ostringstream csv;
    csv.precision(9);
    csv << "n_c,psnr_db,psnr_test_db,rmse,rmse_test,seconds,chosen\n";
    for (const auto& row : r.rows)
      csv << row.n_c << "," << row.psnr_db << "," << row.psnr_test_db << "," << row.rmse << "," << row.rmse_test
          << "," << row.seconds << "," << (row.n_c == r.chosen ? 1 : 0) << "\n";
    write_file_atomically((out / "nc_sweep.csv").string(), csv.str());
    const auto why = plot_png((out / "nc_sweep.png").string(),
                              {{"training", (out / "nc_sweep.csv").string(), 1, 2},
                               {"held out", (out / "nc_sweep.csv").string(), 1, 3}},
                              {"n_c sweep (chosen: " + std::to_string(r.chosen) + ")", "n_c", "PSNR (dB)"});
    if (!why.empty()) std::cerr << "den: no nc_sweep.png: " << why << "\n";
    // The chosen fit's outputs become the run's outputs.
    const fs::path chosen = out / "nc_sweep" / ("nc" + std::to_string(r.chosen));
    for (const auto& entry : fs::directory_iterator(chosen))
      fs::copy(entry.path(), out / entry.path().filename(),
               fs::copy_options::recursive | fs::copy_options::overwrite_existing);
    write_file_atomically((out / "metrics.json").string(), r.chosen_metrics.dump(1));
  }
  return r;
}

}  // namespace den
