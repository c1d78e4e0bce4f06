cmake_minimum_required(VERSION 3.18)
project(den VERSION 0.1.0 LANGUAGES CXX)

# den: SVBRDF estimation with the Deep Embedding Network (Kim & Lee 2022) on LibTorch.

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DEN_BUILD_TESTS "Build the GoogleTest suite" ON)
option(DEN_BUILD_CLI "Build the den command-line program" ON)
# libFuzzer harnesses for every file den reads (tests/fuzz): a separate clang build with AddressSanitizer and
# UndefinedBehaviorSanitizer, e.g. cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DDEN_BUILD_FUZZERS=ON
option(DEN_BUILD_FUZZERS "Build the libFuzzer harnesses, den instrumented with ASan and UBSan (clang)" OFF)

set(CMAKE_POSITION_INDEPENDENT_CODE ON)
include(GNUInstallDirs)
find_package(Torch REQUIRED)
find_package(OpenMP)
find_package(nlohmann_json REQUIRED)
# Image and capture I/O (den/io, den/data/diligent.cpp), all Debian packages: libpng-dev, libopenexr-dev,
# libmatio-dev. Private: no den header includes them.
find_package(PNG REQUIRED)
find_package(OpenEXR 3 CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MATIO REQUIRED IMPORTED_TARGET matio)
# Meshes and visibility (den/scene): Debian's libtinygltf-dev (glTF 2.0, its implementation in libtinygltf.so)
# and libembree-dev (Embree 3 ray queries). Private as well.
find_package(TinyGLTF CONFIG REQUIRED)
find_package(embree 3 CONFIG REQUIRED)
# Data-parallel fits (train/distributed) use LibTorch's c10d Gloo process group, whose header includes Gloo's:
# Debian's libgloo-dev (libtorch links libgloo itself).
find_path(GLOO_INCLUDE_DIR gloo/context.h)
if(NOT GLOO_INCLUDE_DIR)
  message(FATAL_ERROR "den: Gloo's headers (gloo/context.h) are missing: apt install libgloo-dev")
endif()
if(DEN_BUILD_FUZZERS)
  include(${PROJECT_SOURCE_DIR}/cmake/sanitizers.cmake)  # before any target: den itself is instrumented
endif()

file(GLOB DEN_SOURCES CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/den/*.cpp ${PROJECT_SOURCE_DIR}/den/*/*.cpp
  ${PROJECT_SOURCE_DIR}/modules/*.cpp ${PROJECT_SOURCE_DIR}/train/*.cpp ${PROJECT_SOURCE_DIR}/train/*/*.cpp)

# One include prefix for every public header, whatever its folder: <den/brdf/...> from den/, <den/modules/...>
# from modules/ and <den/train/...> from train/. In the build tree the last two are symbolic links under
# include/den; installed, they are plain folders under <prefix>/include/den.
file(MAKE_DIRECTORY ${PROJECT_BINARY_DIR}/include/den)
foreach(dir modules train)
  if(NOT EXISTS ${PROJECT_BINARY_DIR}/include/den/${dir})
    file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${dir} ${PROJECT_BINARY_DIR}/include/den/${dir} SYMBOLIC)
  endif()
endforeach()

# Shared, so that the private I/O dependencies below stay private for consumers of den::den.
add_library(den SHARED ${DEN_SOURCES})
add_library(den::den ALIAS den)
target_compile_features(den PUBLIC cxx_std_17)
set_target_properties(den PROPERTIES CXX_EXTENSIONS OFF POSITION_INDEPENDENT_CODE ON)
target_include_directories(den PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# The imported target, not ${TORCH_LIBRARIES}: no absolute library path leaks into the exported targets.
target_link_libraries(den PUBLIC torch nlohmann_json::nlohmann_json)
target_include_directories(den PRIVATE ${GLOO_INCLUDE_DIR})
target_link_libraries(den PRIVATE PNG::PNG OpenEXR::OpenEXR PkgConfig::MATIO TinyGLTF::TinyGLTF embree
                      ${CMAKE_DL_LIBS})
if(OpenMP_CXX_FOUND)
  target_link_libraries(den PRIVATE OpenMP::OpenMP_CXX)
endif()
target_compile_options(den PRIVATE -Wall -Wextra -Wno-unused-parameter)
# Precompiled headers: LibTorch's are most of every translation unit's compile time.
target_precompile_headers(den PRIVATE <torch/torch.h> <vector> <string> <cmath>)
# Unity build: 8 sources per translation unit, so LibTorch's headers and inline code are compiled once per 8
# sources instead of once per source (CI builds from a clean checkout). Helpers in anonymous namespaces must
# then have names unique within the library (the compiler says which when two meet). The communicator defines
# USE_C10D_GLOO before its includes, so it stays a translation unit of its own.
set_target_properties(den PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
set_source_files_properties(${PROJECT_SOURCE_DIR}/train/distributed/communicator.cpp PROPERTIES
                            SKIP_UNITY_BUILD_INCLUSION ON)
# Three plain kernels take a floating-point flag of their own, so each is its own translation unit, without the
# precompiled header (clang refuses a PCH built with other FP flags; they include no LibTorch header). None of the
# flags changes a value: the Adam update's square roots vectorise only without errno (their argument is never
# negative); the encoder's tanh loop only with FP traps assumed off (den enables none); and tanh's backward rounds
# each product as ATen does only without FMA contraction.
set_source_files_properties(${PROJECT_SOURCE_DIR}/train/adam_kernel.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON
                            SKIP_PRECOMPILE_HEADERS ON COMPILE_OPTIONS -fno-math-errno)
set_source_files_properties(${PROJECT_SOURCE_DIR}/modules/tanh_kernel.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON
                            SKIP_PRECOMPILE_HEADERS ON COMPILE_OPTIONS -fno-trapping-math)
set_source_files_properties(${PROJECT_SOURCE_DIR}/modules/tanh_backward_kernel.cpp PROPERTIES
                            SKIP_UNITY_BUILD_INCLUSION ON SKIP_PRECOMPILE_HEADERS ON COMPILE_OPTIONS -ffp-contract=off)

if(DEN_BUILD_CLI)
  find_package(CLI11 REQUIRED)
  file(GLOB DEN_CLI_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/examples/cli/*.cpp)
  add_executable(den_cli ${DEN_CLI_SOURCES})
  set_target_properties(den_cli PROPERTIES OUTPUT_NAME den-core RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}
                                           INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
  target_link_libraries(den_cli PRIVATE den CLI11::CLI11 nlohmann_json::nlohmann_json)
  # ATen's at::parallel_for is inline: compiled without OpenMP it runs serially (the bench's machine figures).
  if(OpenMP_CXX_FOUND)
    target_link_libraries(den_cli PRIVATE OpenMP::OpenMP_CXX)
  endif()
  # Own header precompiled: an executable is built -fPIE, the shared library -fPIC, so one PCH cannot serve both.
  target_precompile_headers(den_cli PRIVATE <torch/torch.h> <CLI/CLI.hpp> <nlohmann/json.hpp>)
  set_target_properties(den_cli PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
  install(TARGETS den_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  # `den`: sets OpenMP's wait policy before LibTorch loads, then runs den-core beside it
  # (examples/launcher/den_launcher.cpp).
  add_executable(den_launcher ${PROJECT_SOURCE_DIR}/examples/launcher/den_launcher.cpp)
  set_target_properties(den_launcher PROPERTIES OUTPUT_NAME den RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
  add_dependencies(den_launcher den_cli)
  install(TARGETS den_launcher RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

if(DEN_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  file(GLOB DEN_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/*.cpp)
  add_executable(den_tests ${DEN_TEST_SOURCES})
  target_link_libraries(den_tests PRIVATE den GTest::gtest GTest::gtest_main)
  if(OpenMP_CXX_FOUND)
    target_link_libraries(den_tests PRIVATE OpenMP::OpenMP_CXX)  # at::parallel_for in a test runs in parallel
  endif()
  target_precompile_headers(den_tests PRIVATE <torch/torch.h> <gtest/gtest.h> <vector> <string>)
  # Unity build as the library's: the tests' helpers, in anonymous namespaces, need names unique across tests/.
  # GCC flags each TEST_F whose fixture sits in an anonymous namespace of an included (not the main) file.
  set_target_properties(den_tests PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
  target_compile_options(den_tests PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wno-subobject-linkage>)
  target_compile_definitions(den_tests PRIVATE DEN_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  if(DEN_BUILD_CLI)
    # The resume test kills a real den process mid-run.
    target_compile_definitions(den_tests PRIVATE DEN_CLI_PATH="$<TARGET_FILE:den_cli>")
    add_dependencies(den_tests den_cli)
  endif()
  include(GoogleTest)
  gtest_discover_tests(den_tests DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 600)
  # den as a package: install, then build examples/consumer with find_package(den).
  add_test(NAME ConsumerFindPackage
           COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DBIN=${PROJECT_BINARY_DIR} -P
                   ${PROJECT_SOURCE_DIR}/cmake/test_consumer.cmake)
  set_tests_properties(ConsumerFindPackage PROPERTIES TIMEOUT 900 COST 1000)
  # The style rule that a function has at most 80 lines, over the library's and the program's sources.
  add_test(NAME FunctionLengths COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check_function_length.py
                                        ${PROJECT_SOURCE_DIR} den modules train examples/cli)
  # Every loader fuzzed for a short smoke time (tests/fuzz; clang with ASan and UBSan, its own build folder).
  add_test(NAME FuzzSmoke COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DBIN=${PROJECT_BINARY_DIR}
                                  -DSECONDS=10 -P ${PROJECT_SOURCE_DIR}/cmake/test_fuzz.cmake)
  # The longest test (its own clang build, then 11 harnesses): a clean checkout has no timings yet, so the cost
  # makes CTest start it first, beside the rest, instead of last and alone (which adds its whole time to the
  # suite's).
  set_tests_properties(FuzzSmoke PROPERTIES TIMEOUT 2700 COST 100000)
  # The program's checks, run as a user would.
  if(DEN_BUILD_CLI)
    add_test(NAME CliGradcheckJson COMMAND den_cli gradcheck --json)
    set_tests_properties(CliGradcheckJson PROPERTIES PASS_REGULAR_EXPRESSION "\"passed\":true")
    # docs/cli.md is the program's --help, regenerated here and compared (scripts/make_cli_doc.sh writes it).
    add_test(NAME CliDocMatchesHelp COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/make_cli_doc.sh --check
                                            $<TARGET_FILE:den_cli> ${PROJECT_SOURCE_DIR}/docs/cli.md
                                            ${PROJECT_BINARY_DIR}/cli.md)
    # bench epoch on the built-in capture: its loops ran on every thread (OpenMP) and the bound counts the
    # kernels' divisions (a measured division time above zero, as nlohmann prints it: 0.00032 or 3.3e-05).
    add_test(NAME CliBenchEpochCountsTheDivisions COMMAND den_cli --threads 2 bench epoch --epochs 2)
    set_tests_properties(CliBenchEpochCountsTheDivisions PROPERTIES PASS_REGULAR_EXPRESSION
                         "\"kernel_division_s\":(0\\.[0-9]*[1-9]|[1-9])[^,]*,.*\"machine_loops_parallel\":true")
    # den fit's default starts DEN from IO's validated tables where it has a budget; --io-start takes a count or auto.
    add_test(NAME CliFitValidatesTheIoStartByDefault COMMAND den_cli fit --epochs 2 --seconds 20 --no-progress)
    set_tests_properties(CliFitValidatesTheIoStartByDefault PROPERTIES PASS_REGULAR_EXPRESSION
                         "\"io_start\": \\{[^}]*\"asked\": \"auto\"[^}]*\"validated\": true")
    add_test(NAME CliFitRefusesABadIoStart COMMAND den_cli fit --io-start often --epochs 1)
    set_tests_properties(CliFitRefusesABadIoStart PROPERTIES PASS_REGULAR_EXPRESSION "--io-start: a count >= 0 or auto")
    # metrics.json records the kernels OpenBLAS runs (asked for here through OPENBLAS_CORETYPE, which OpenBLAS
    # reads as it loads: a name that is not this CPU's own choice shows that the record is OpenBLAS's answer).
    add_test(NAME CliFitRecordsTheBlasCore COMMAND den_cli fit --epochs 1 --seconds 0 --no-progress)
    set_tests_properties(CliFitRecordsTheBlasCore PROPERTIES PASS_REGULAR_EXPRESSION "\"blas_core\": \"Sandybridge\""
                         ENVIRONMENT "OPENBLAS_CORETYPE=Sandybridge")
    # A core OpenBLAS does not know leaves it to choose for the CPU: the record is then that choice, never the
    # variable's value (and never "none": den's BLAS is OpenBLAS).
    add_test(NAME CliFitRecordsOpenblasOwnChoice COMMAND den_cli fit --epochs 1 --seconds 0 --no-progress)
    set_tests_properties(CliFitRecordsOpenblasOwnChoice PROPERTIES PASS_REGULAR_EXPRESSION "\"blas_core\": \"[A-Za-z0-9]+\""
                         FAIL_REGULAR_EXPRESSION "\"blas_core\": \"(NoSuchCore|none)\""
                         ENVIRONMENT "OPENBLAS_CORETYPE=NoSuchCore")
    # The den command sets OpenMP's wait policy for den-core (examples/launcher), which metrics.json records.
    add_test(NAME CliLauncherSetsTheWaitPolicy COMMAND den_launcher fit --epochs 1 --seconds 0 --no-progress)
    set_tests_properties(CliLauncherSetsTheWaitPolicy PROPERTIES PASS_REGULAR_EXPRESSION
                         "\"openmp_wait\": \"GOMP_SPINCOUNT=1000\"" ENVIRONMENT "GOMP_SPINCOUNT=;OMP_WAIT_POLICY=")
  endif()
endif()

if(DEN_BUILD_FUZZERS)
  include(${PROJECT_SOURCE_DIR}/tests/fuzz/fuzzers.cmake)
endif()

# Install and export den::den so that another project's find_package(den) works.
install(TARGETS den EXPORT denTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# Public headers only: the kernels' internals (modules/detail) stay in the source tree.
install(DIRECTORY den DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} FILES_MATCHING PATTERN "*.h")
install(DIRECTORY modules/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/den/modules FILES_MATCHING PATTERN "*.h"
        PATTERN detail EXCLUDE)
install(DIRECTORY train/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/den/train FILES_MATCHING PATTERN "*.h")
install(EXPORT denTargets NAMESPACE den:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/den)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/denConfig.cmake.in ${PROJECT_BINARY_DIR}/denConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/den)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/denConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/denConfig.cmake ${PROJECT_BINARY_DIR}/denConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/den)
