cmake_minimum_required(VERSION 3.25)
project(plumb VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
add_compile_options(-Wall -Wextra -Werror)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_package(Threads REQUIRED)
find_package(Ceres REQUIRED)

enable_testing()
include(GoogleTest)
include(cmake/Plumb.cmake)

# Each subsystem lives in src/<name>/ with its own CMakeLists.txt calling plumb_module().
# The command line comes last: it links every module that exists.
foreach(module core io protocol firmware sensor astro fits mount rig sim fil bus daq simnode live campaign plot indi alpaca)
  if(EXISTS ${CMAKE_SOURCE_DIR}/src/${module}/CMakeLists.txt)
    add_subdirectory(src/${module})
  endif()
endforeach()
add_subdirectory(src/cli)
