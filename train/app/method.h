#pragma once
// The methods den fit runs, in one registry: each method's name (as den fit's --method takes it and
// metrics.json and model.json write it), what it is, and how it fits and loads. A name is parsed once where it
// comes in (the command line, a saved model.json, a frontier spec); inside, methods compare as the enum.
#include <den/data/observations.h>
#include <den/train/fitted_svbrdf.h>
#include <den/train/init.h>

#include <map>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

namespace den {

struct BaselineOptions;

enum class Method { Den, Rden, Io, Dsc, Acls };

struct MethodInfo {
  Method method;
  const char* name;         ///< den fit --method, metrics.json and model.json "method"
  const char* description;  ///< for --help and error messages
  /// Trained by DEN (train/trainer.h: checkpoints, resume, the closing refinement of the weights) rather than
  /// by a baseline.
  bool den = false;
  /// DEN from random tables instead of the k-means start (InitMethod::Random): resolve_start says what it means.
  bool random_start = false;
  /// The bases RunOptions::n_c 0 stands for (0: the capture's known count, else 9).
  int64_t default_n_c = 0;
  /// A baseline's fit of the training observations (null for DEN's methods: run_fit trains DEN itself).
  std::unique_ptr<FittedSvbrdf> (*fit)(const PreparedObservations& train, const BaselineOptions& options) = nullptr;
  /// The fit again from its saved state (fit.pt; DEN: the weights refined after training, over its bases).
  std::unique_ptr<FittedSvbrdf> (*load)(const std::string& name,
                                        const std::map<std::string, torch::Tensor>& state) = nullptr;
};

/// Every method, in den fit's order (den, rden, io, dsc, acls).
const std::vector<MethodInfo>& methods();
const MethodInfo& method_info(Method method);
/// The method's name (method_info(method).name).
std::string method_name(Method method);
std::ostream& operator<<(std::ostream& os, Method method);

/// The method of that name, if any.
std::optional<Method> find_method(const std::string& name);
/// The method of that name; refuses another name, saying `where` it came from and listing the registry's names.
Method parse_method(const std::string& name, const std::string& where = "den");
/// The registry's names joined by ", " (what an unknown name is told).
std::string method_names();

/// The one meaning of rden: DEN from a random start. rden takes the random start, and DEN asked to start at
/// random (--init random) is rden; every other method keeps its start as given.
std::pair<Method, InitMethod> resolve_start(Method method, InitMethod init);

}  // namespace den
