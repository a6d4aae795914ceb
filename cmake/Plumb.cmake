# plumb_module(NAME <name> [DEPS <targets>...] [TEST_DEPS <targets>...])
#
# One folder, one module. In src/<name>/:
#   *.cc            (not *_test.cc, *_bench.cc, *_main.cc) -> static library plumb_<name>
#   *_test.cc       -> one GoogleTest executable plumb_<name>_test, registered with CTest
#   *_bench.cc      -> one executable per file in build/bench/, built and run by `make bench`;
#                      each defines its own main (Google Benchmark or a figures report)
# Headers are included as "<name>/<file>.h" (src/ is the include root).
# Precompiled headers: the heavy third-party headers (the standard library, Eigen, GoogleTest,
# CLI11, nlohmann-json) are parsed once per kind of target, in plumb_pch_lib and plumb_pch_test,
# and every module's library, tests and benches reuse them (REUSE_FROM). The firmware and the
# protocol libraries, which also build for the AVR, keep to their own includes (their tests
# use the test set). -DPLUMB_PCH=OFF builds without them, which checks that every file
# includes what it uses.
option(PLUMB_PCH "Precompile the heavy third-party headers" ON)
if(PLUMB_PCH)
  add_library(plumb_pch_lib OBJECT ${CMAKE_SOURCE_DIR}/cmake/pch/pch.cc)
  target_link_libraries(plumb_pch_lib PRIVATE Eigen3::Eigen)
  target_precompile_headers(plumb_pch_lib PRIVATE ${CMAKE_SOURCE_DIR}/cmake/pch/lib.h)
  add_library(plumb_pch_test OBJECT ${CMAKE_SOURCE_DIR}/cmake/pch/pch.cc)
  target_link_libraries(plumb_pch_test PRIVATE Eigen3::Eigen GTest::gtest GTest::gmock)
  target_precompile_headers(plumb_pch_test PRIVATE ${CMAKE_SOURCE_DIR}/cmake/pch/test.h)
endif()
set(PLUMB_NO_PCH_MODULES firmware protocol)

# The benchmarks are not part of the default build (`make`, `make test`): `make bench` builds
# them through this target.
add_custom_target(plumb_benches)

function(plumb_module)
  cmake_parse_arguments(ARG "" "NAME" "DEPS;TEST_DEPS" ${ARGN})
  set(lib plumb_${ARG_NAME})
  set(pch OFF)
  if(PLUMB_PCH AND NOT ARG_NAME IN_LIST PLUMB_NO_PCH_MODULES)
    set(pch ON)
  endif()
  file(GLOB all_cc CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
  set(lib_cc)
  set(test_cc)
  set(bench_cc)
  foreach(f ${all_cc})
    if(f MATCHES "_test\\.cc$")
      list(APPEND test_cc ${f})
    elseif(f MATCHES "_bench\\.cc$")
      list(APPEND bench_cc ${f})
    elseif(NOT f MATCHES "_main\\.cc$")
      list(APPEND lib_cc ${f})
    endif()
  endforeach()

  if(lib_cc)
    add_library(${lib} STATIC ${lib_cc})
    target_include_directories(${lib} PUBLIC ${CMAKE_SOURCE_DIR}/src)
    target_link_libraries(${lib} PUBLIC ${ARG_DEPS})
    if(pch)
      target_precompile_headers(${lib} REUSE_FROM plumb_pch_lib)
    endif()
  else()
    add_library(${lib} INTERFACE)
    target_include_directories(${lib} INTERFACE ${CMAKE_SOURCE_DIR}/src)
    target_link_libraries(${lib} INTERFACE ${ARG_DEPS})
  endif()

  if(test_cc)
    add_executable(${lib}_test ${test_cc})
    target_link_libraries(${lib}_test PRIVATE ${lib} ${ARG_TEST_DEPS} GTest::gtest GTest::gmock
                          GTest::gtest_main)
    if(PLUMB_PCH)
      target_precompile_headers(${lib}_test REUSE_FROM plumb_pch_test)
    endif()
    target_compile_definitions(${lib}_test PRIVATE
      PLUMB_SOURCE_DIR="${CMAKE_SOURCE_DIR}" PLUMB_BINARY_DIR="${CMAKE_BINARY_DIR}")
    gtest_discover_tests(${lib}_test DISCOVERY_TIMEOUT 60
                         WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  endif()

  foreach(f ${bench_cc})
    get_filename_component(stem ${f} NAME_WE)
    add_executable(${stem} ${f})
    target_link_libraries(${stem} PRIVATE ${lib} ${ARG_TEST_DEPS} benchmark::benchmark)
    if(PLUMB_PCH)
      target_precompile_headers(${stem} REUSE_FROM plumb_pch_lib)
    endif()
    target_compile_definitions(${stem} PRIVATE
      PLUMB_SOURCE_DIR="${CMAKE_SOURCE_DIR}" PLUMB_BINARY_DIR="${CMAKE_BINARY_DIR}")
    set_target_properties(${stem} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench
                                             EXCLUDE_FROM_ALL TRUE)
    add_dependencies(plumb_benches ${stem})
  endforeach()
endfunction()
