# The `plumb` command: main.cc plus every *_cmd.cc, each registering its subcommand.
file(GLOB cmd_cc CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_cmd.cc)
add_executable(plumb main.cc command.cc bridge_token.cc ${cmd_cc})
target_include_directories(plumb PRIVATE ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(plumb PRIVATE CLI11::CLI11 Threads::Threads)
foreach(module core io protocol firmware sensor astro fits mount rig sim fil bus daq simnode live interlock campaign selfcal plot alpaca)
  if(TARGET plumb_${module})
    target_link_libraries(plumb PRIVATE plumb_${module})
  endif()
endforeach()
set_target_properties(plumb PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
if(PLUMB_PCH)
  target_link_libraries(plumb PRIVATE nlohmann_json::nlohmann_json)
  target_precompile_headers(plumb PRIVATE ${CMAKE_SOURCE_DIR}/cmake/pch/cli.h)
endif()
# Unity build: CLI11 is header-only, and every *_cmd.cc compiled its implementation again
# (10-18 s a file). In batches of 6 the command compiles in 4 translation units, which the
# two cores still share. Names in anonymous namespaces must differ between the files.
option(PLUMB_UNITY_CLI "Build the plumb command as a unity build" ON)
if(PLUMB_UNITY_CLI)
  set_target_properties(plumb PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 7)
endif()

file(GLOB cli_test_cc CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
if(cli_test_cc)
  add_executable(plumb_cli_test ${cli_test_cc})
  target_include_directories(plumb_cli_test PRIVATE ${CMAKE_SOURCE_DIR}/src)
  target_link_libraries(plumb_cli_test PRIVATE plumb_io GTest::gtest GTest::gtest_main)
  target_compile_definitions(plumb_cli_test PRIVATE
    PLUMB_SOURCE_DIR="${CMAKE_SOURCE_DIR}" PLUMB_BINARY_DIR="${CMAKE_BINARY_DIR}"
    PLUMB_EXE="$<TARGET_FILE:plumb>")
  add_dependencies(plumb_cli_test plumb)
  if(PLUMB_PCH)
    target_precompile_headers(plumb_cli_test REUSE_FROM plumb_pch_test)
  endif()
  gtest_discover_tests(plumb_cli_test DISCOVERY_TIMEOUT 60 WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
endif()
