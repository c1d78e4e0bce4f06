# CTest script (FuzzSmoke): configure and build den's libFuzzer harnesses with clang, ASan and UBSan
# (DEN_BUILD_FUZZERS) in BIN/fuzz-build, then run each for SECONDS on corpora seeded from ../shared/data
# (tests/fuzz/run.sh). A crash, a sanitizer report, a leak, an out-of-memory, a timeout or an error message that
# does not name its file fails the test.
set(build ${BIN}/fuzz-build)
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SRC} -B ${build} -G Ninja -DCMAKE_CXX_COMPILER=clang++
                        -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDEN_BUILD_FUZZERS=ON -DDEN_BUILD_TESTS=OFF
                        -DDEN_BUILD_CLI=OFF RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "configuring the fuzzing build failed: ${rc}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${build} --target fuzzers -j2 RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "building the fuzzers failed: ${rc}")
endif()
execute_process(COMMAND bash ${SRC}/tests/fuzz/run.sh ${build} ${SECONDS} RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "a fuzzer found a fault (the log and the input are in ${build}/fuzz-artifacts)")
endif()
