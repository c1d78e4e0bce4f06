#pragma once
// glibc's allocator serves blocks above its mmap threshold (128 KB, growing to at most 32 MB) with fresh
// mmap pages, and returns freed heap top above 128 KB to the system: every large temporary of a tensor
// expression is then page-faulted and zeroed anew. den's batches make many such temporaries of 1-50 MB.
// tune_allocator keeps blocks up to 32 MB on the heap and the freed heap mapped. Measured on the ball crop
// (2 threads): an IO alternation 3-5x faster, a DEN epoch 7 % faster; results are bit-identical.
// The den program calls it first thing; a host program may call it too (it changes the whole process).
namespace den {

/// Raise glibc's mmap and trim thresholds (mallopt). Returns false where that is not available.
bool tune_allocator();

}  // namespace den
