// What the subcommands share beyond their options: refused old spellings of renamed flags and the --json flag.
#include "commands.h"

namespace den::cli {
namespace {
/// The parse error of a renamed flag: CLI11 prints its message and the usage hint, and den exits with 2.
class RenamedFlag : public CLI::ParseError {
 public:
  explicit RenamedFlag(const std::string& message) : CLI::ParseError(message, kUsageStatus) {}

 private:
  static constexpr int kUsageStatus = 2;  // the shell's status for a usage error
};
}  // namespace

std::string command_path(const CLI::App& cmd) {
  if (cmd.get_parent() == nullptr) return "den";
  return command_path(*cmd.get_parent()) + " " + cmd.get_name();
}

void refuse_renamed(CLI::App& cmd, const std::string& old_name, const std::string& new_name, bool takes_value) {
  const std::string message = command_path(cmd) + ": " + old_name + " was renamed " + new_name;
  if (takes_value) {
    cmd.add_option(old_name, [message](const CLI::results_t&) -> bool { throw RenamedFlag(message); })
        ->group("");  // hidden from --help
  } else {
    cmd.add_flag_callback(old_name, [message] { throw RenamedFlag(message); })->group("");
  }
}

void add_json_flag(CLI::App& cmd) {
  cmd.add_flag("--json", "print the result as one JSON line on stdout (as without it)");
}

void add_json_flag(CLI::App& cmd, bool& json) {
  cmd.add_flag("--json", json, "print the result as one JSON line on stdout");
}

}  // namespace den::cli
