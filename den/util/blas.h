#pragma once
// OpenBLAS (Debian's libopenblas0-pthread, which libtorch's BLAS calls resolve to here) runs its own pool of
// worker threads beside torch's OpenMP pool. After each call its workers spin and sched_yield for a while,
// and on a 2-core machine they take the cores from torch's threads in the kernels that follow. den's BLAS
// calls are small (the encoder's layers on a batch, normal equations), so they gain little from BLAS threads,
// and one BLAS thread leaves the cores to torch's kernels (the timings are in docs/performance.md).
// The den program calls limit_blas_threads first thing; a host program may call it too (it changes the
// whole process), or set OPENBLAS_NUM_THREADS=1 before start.
namespace den {

/// Set OpenBLAS's own thread count to `threads` (openblas_set_num_threads, looked up at run time so den
/// does not link OpenBLAS itself). Returns false when the process has no OpenBLAS (another BLAS: nothing done).
bool limit_blas_threads(int threads = 1);

/// The kernels OpenBLAS runs in this process (openblas_get_corename: "Haswell", "SkylakeX", "Cooperlake", ...),
/// or "none" when the process has no OpenBLAS. OpenBLAS chooses them for the CPU as it loads, unless
/// OPENBLAS_CORETYPE names a core; metrics.json and `den bench epoch` record it (`blas_core`), since the
/// encoder's GEMMs run at the rate of those kernels.
const char* blas_core();

}  // namespace den
