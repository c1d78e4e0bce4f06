// The den program's flags: one meaning per name (a renamed flag's old spelling is refused with a usage error
// that names the new one), and --json on every command that reports a result.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#ifdef DEN_CLI_PATH
namespace {
/// `den-core args` with its exit status and what it printed (stdout and stderr).
std::pair<int, std::string> run_cli(const std::string& args) {
  FILE* p = ::popen((std::string(DEN_CLI_PATH) + " " + args + " 2>&1").c_str(), "r");
  std::string text;
  char buf[4096];
  while (p && std::fgets(buf, sizeof buf, p)) text += buf;
  const int status = p ? ::pclose(p) : -1;
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text};
}
}  // namespace

TEST(CliFlags, ARenamedFlagIsRefusedNamingTheNewOne) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"fit --model auto --epochs 1", "den fit: --model was renamed --terms"},
      {"relight --spp 8", "den relight: --spp was renamed --env-samples"},
      {"synth --spp 4", "den synth: --spp was renamed --samples-per-pixel"},
      {"bench envmap --spp 4", "den bench envmap: --spp was renamed --env-samples"},
      {"bench relight --spp 4", "den bench relight: --spp was renamed --env-samples"},
      {"bench scale --half", "den bench scale: --half was renamed --half-observations"}};
  for (const auto& [args, message] : cases) {
    const auto [status, text] = run_cli(args);
    EXPECT_EQ(status, 2) << args << ":\n" << text;
    EXPECT_NE(text.find(message), std::string::npos) << args << ":\n" << text;
  }
}

TEST(CliFlags, EveryReportingCommandTakesJson) {
  for (const std::string command :
       {"fit", "eval", "gradcheck", "relight", "export", "synth", "bench backward", "bench convergence",
        "bench trade", "bench normal-noise", "bench gather", "bench envmap", "bench relight", "bench shadows",
        "bench frontier", "bench epoch", "bench scale"}) {
    const auto [status, text] = run_cli(command + " --help");
    EXPECT_EQ(status, 0) << command << ":\n" << text;
    EXPECT_NE(text.find("  --json"), std::string::npos) << command << " --help lists no --json:\n" << text;
  }
}

TEST(CliFlags, NoProgressLeavesOnlyTheResult) {
  // --no-progress: the JSON line on stdout and nothing on stderr; without it, the epochs and the summary line.
  const auto [status, text] = run_cli("fit --epochs 3 --seconds 0 --no-progress --json");
  ASSERT_EQ(status, 0) << text;
  EXPECT_EQ(text.front(), '{') << text;
  EXPECT_EQ(text.find('\n'), text.size() - 1) << "more than the JSON line:\n" << text;
  const auto [status_shown, shown] = run_cli("fit --epochs 3 --seconds 0 --json");
  ASSERT_EQ(status_shown, 0) << shown;
  EXPECT_NE(shown.find("epoch 3/3"), std::string::npos) << shown;
  EXPECT_NE(shown.find("den fit: den, PSNR "), std::string::npos) << shown;
}
#endif
