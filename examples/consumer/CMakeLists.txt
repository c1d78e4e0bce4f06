# An out-of-tree project that uses an installed den through find_package(den): two torch programs embedding
# den's layers (reprojection_fit: RP with the consumer's loss and optimiser; upstream_module: a consumer module
# upstream of z in a larger torch::nn graph).
cmake_minimum_required(VERSION 3.18)
project(den_consumer LANGUAGES CXX)
find_package(den REQUIRED)
foreach(example reprojection_fit upstream_module)
  add_executable(${example} ${example}.cpp)
  target_link_libraries(${example} PRIVATE den::den)
  target_compile_features(${example} PRIVATE cxx_std_17)
endforeach()
