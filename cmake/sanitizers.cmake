# The fuzzing build (DEN_BUILD_FUZZERS): every den source compiled with AddressSanitizer, UndefinedBehaviorSanitizer
# and libFuzzer's coverage instrumentation; the harnesses (tests/fuzz/fuzzers.cmake) link libFuzzer's main.
# LibTorch, libpng, OpenEXR, matio and tinygltf are Debian's uninstrumented builds: ASan still sees their heap
# (malloc is intercepted) and their crashes, not their out-of-bounds reads inside a live block.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "DEN_BUILD_FUZZERS needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++, "
                      "got ${CMAKE_CXX_COMPILER_ID}")
endif()
# vptr is left out: LibTorch's type information comes from a gcc build, so UBSan's dynamic type check would report
# LibTorch's own classes. Every other UBSan check aborts the run (no recovery), as a crash does.
set(DEN_SANITIZE -fsanitize=address,undefined -fno-sanitize=vptr -fno-sanitize-recover=all)
add_compile_options(${DEN_SANITIZE} -fsanitize=fuzzer-no-link -fno-omit-frame-pointer -g)
add_link_options(${DEN_SANITIZE})
