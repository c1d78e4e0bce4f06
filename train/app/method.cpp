#include <den/train/app/method.h>

#include <den/train/baselines/acls.h>
#include <den/train/baselines/acls_model.h>
#include <den/train/baselines/dsc.h>
#include <den/train/baselines/dsc_model.h>
#include <den/train/baselines/io.h>
#include <den/train/tabulated_fit.h>

#include <algorithm>
#include <sstream>

namespace den {
namespace {
std::vector<MethodInfo> make_method_registry() {
  std::vector<MethodInfo> m(5);
  m[0] = {Method::Den, "den", "DEN from a k-means start", /*den=*/true};
  m[1] = {Method::Rden, "rden", "DEN from a random start", /*den=*/true, /*random_start=*/true};
  m[2] = {Method::Io, "io", "the baseline of Nam et al. 2018 (inverse optimisation of tabulated bases)"};
  m[2].fit = [](const PreparedObservations& t, const BaselineOptions& o) { return fit_io(t, o); };
  m[3] = {Method::Dsc, "dsc", "the baseline of discrete spatial clustering (Cook-Torrance per cluster)"};
  m[3].fit = fit_dsc;
  m[3].load = [](const std::string&, const std::map<std::string, torch::Tensor>& s) { return load_dsc(s); };
  m[4] = {Method::Acls, "acls", "the baseline of Alldrin et al. 2008 (bivariate tables)"};
  m[4].default_n_c = 3;  // Alldrin et al.'s 3 bases, as DiLiGenT's own ACLS fits
  m[4].fit = [](const PreparedObservations& t, const BaselineOptions& o) { return fit_acls(t, o); };
  m[4].load = [](const std::string&, const std::map<std::string, torch::Tensor>& s) { return load_acls(s); };
  for (auto* tabulated : {&m[0], &m[1], &m[2]}) tabulated->load = load_tabulated_fit;
  return m;
}
}  // namespace

const std::vector<MethodInfo>& methods() {
  static const std::vector<MethodInfo> registry = make_method_registry();
  return registry;
}

const MethodInfo& method_info(Method method) {
  const auto& all = methods();
  const auto it = std::find_if(all.begin(), all.end(), [&](const MethodInfo& m) { return m.method == method; });
  TORCH_CHECK(it != all.end(), "den: method ", static_cast<int>(method), " is not in the registry");
  return *it;
}

std::string method_name(Method method) { return method_info(method).name; }

std::ostream& operator<<(std::ostream& os, Method method) { return os << method_info(method).name; }

std::optional<Method> find_method(const std::string& name) {
  for (const auto& m : methods())
    if (name == m.name) return m.method;
  return std::nullopt;
}

std::string method_names() {
  std::ostringstream list;
  for (const auto& m : methods()) list << (&m == &methods().front() ? "" : ", ") << m.name;
  return list.str();
}

Method parse_method(const std::string& name, const std::string& where) {
  const auto m = find_method(name);
  TORCH_CHECK(m.has_value(), where, ": unknown method '", name, "'; expected one of ", method_names());
  return *m;
}

std::pair<Method, InitMethod> resolve_start(Method method, InitMethod init) {
  const auto& info = method_info(method);
  if (info.random_start) return {method, InitMethod::Random};
  if (info.den && init == InitMethod::Random) {
    for (const auto& m : methods())
      if (m.den && m.random_start) return {m.method, InitMethod::Random};
  }
  return {method, init};
}

}  // namespace den
