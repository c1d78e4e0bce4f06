// den: SVBRDF estimation with the Deep Embedding Network. `den --help` lists the subcommands.
#include "commands.h"

#include <den/modules/kernel_isa.h>
#include <den/util/allocator.h>
#include <den/util/blas.h>
#include <den/util/interrupt.h>

#include <torch/torch.h>

#include <cstdlib>
#include <iostream>
#include <thread>

namespace den::cli {
void apply_threads(const GlobalOptions& global) {
  // Default: all cores, shared among the ranks torchrun starts on this machine (LOCAL_WORLD_SIZE).
  const char* local = std::getenv("LOCAL_WORLD_SIZE");
  const int ranks_here = local && std::atoi(local) > 0 ? std::atoi(local) : 1;
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int n = global.threads > 0 ? global.threads : std::max(1, cores / ranks_here);
  at::set_num_threads(n);
  (void)den::kernel_isa();  // a bad DEN_KERNEL_ISA is refused before any work (den/modules/kernel_isa.h)
}
}  // namespace den::cli

int main(int argc, char** argv) {
  den::tune_allocator();      // large tensor temporaries reuse heap pages (den/util/allocator.h)
  den::limit_blas_threads();  // OpenBLAS's spinning workers would take the cores from torch's (den/util/blas.h)
  // Named: help and usage say "den" whichever path started the program (den-core behind the launcher).
  CLI::App app{"den: spatially-varying BRDFs from photographs with the Deep Embedding Network (Kim & Lee 2022)", "den"};
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default();  // every command's --help shows its defaults
  den::cli::GlobalOptions global;
  app.add_option("--threads", global.threads, "CPU threads (0: all cores)")->check(CLI::NonNegativeNumber);
  den::cli::add_fit_command(app, global);
  den::cli::add_gradcheck_command(app, global);
  den::cli::add_eval_command(app, global);
  den::cli::add_relight_command(app, global);
  den::cli::add_export_command(app, global);
  den::cli::add_synth_command(app, global);
  den::cli::add_bench_command(app, global);
  // A command stopped by SIGINT or SIGTERM (den fit handles them: den/util/interrupt.h) exits with the shell's
  // status for the signal, 128 + its number.
  auto signal_status = [] { return den::stop_signal() > 0 ? 128 + den::stop_signal() : 1; };
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const den::Interrupted& e) {
    std::cerr << "den: " << e.what() << "\n";
    return signal_status();
  } catch (const c10::Error& e) {
    std::cerr << "den: error: " << e.what_without_backtrace() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "den: error: " << e.what() << "\n";
    return 1;
  }
  if (den::stop_requested()) {  // the command finished early at the request, with what it had
    std::cerr << "den: stopped by " << den::stop_reason_name() << "; what was written is whole\n";
    return signal_status();
  }
  return 0;
}
