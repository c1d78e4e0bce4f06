# The libFuzzer harnesses (DEN_BUILD_FUZZERS; cmake/sanitizers.cmake instruments den itself). One executable per
# input format; tests/fuzz/run.sh runs them on corpora seeded from ../shared/data.
set(DEN_FUZZERS png exr hdr mat tensor_file scene gltf diligent checkpoint saved_model observation_file)
foreach(name ${DEN_FUZZERS})
  add_executable(fuzz_${name} ${CMAKE_CURRENT_LIST_DIR}/fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE den)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(fuzz_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endforeach()
list(TRANSFORM DEN_FUZZERS PREPEND fuzz_)
add_custom_target(fuzzers DEPENDS ${DEN_FUZZERS})
