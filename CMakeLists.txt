cmake_minimum_required(VERSION 3.25)
project(plumb VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
# RelWithDebInfo with line tables only (-g1): backtraces and profiles keep file:line, and the
# build is 8-18 % faster per file than with full -g (measured on mount/fit.cc, sim's
# designs_test.cc and cli/daq_cmd.cc); a debugging session that wants variables builds with
# -DCMAKE_BUILD_TYPE=Debug.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")
  set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")
endif()
add_compile_options(-Wall -Wextra -Werror)
# GCC 12 (Debian 12's compiler) reports some std::string concatenations that it inlines at -O2
# as out-of-bounds copies (-Warray-bounds, -Wstringop-overflow, -Wstringop-overread,
# -Wrestrict), depending on the lengths of the strings: a test that joins PLUMB_BINARY_DIR and a
# literal built in /work/main and failed in a fresh clone at /tmp/busyclone. Those four stay
# warnings, printed but not errors, so that the build does not depend on the clone's path.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_GREATER_EQUAL 12)
  add_compile_options(-Wno-error=array-bounds -Wno-error=stringop-overflow
                      -Wno-error=stringop-overread -Wno-error=restrict)
endif()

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
foreach(module core io protocol firmware sensor astro fits mount rig sim fil bus daq simnode live interlock campaign selfcal plot indi alpaca)
  if(EXISTS ${CMAKE_SOURCE_DIR}/src/${module}/CMakeLists.txt)
    add_subdirectory(src/${module})
  endif()
endforeach()
add_subdirectory(src/cli)
