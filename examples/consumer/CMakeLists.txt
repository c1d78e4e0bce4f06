# An out-of-tree project that uses an installed den through find_package(den).
cmake_minimum_required(VERSION 3.18)
project(den_consumer LANGUAGES CXX)
find_package(den REQUIRED)
add_executable(den_consumer main.cpp)
target_link_libraries(den_consumer PRIVATE den::den)
target_compile_features(den_consumer PRIVATE cxx_std_17)
