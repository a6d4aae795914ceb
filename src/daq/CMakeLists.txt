# The bridge server, its TCP client, the acquisition client and SQLite storage.
find_package(SQLite3 REQUIRED)
plumb_module(NAME daq
  DEPS plumb_core plumb_protocol plumb_bus nlohmann_json::nlohmann_json SQLite::SQLite3
       Threads::Threads
  TEST_DEPS plumb_bus plumb_simnode)
target_compile_definitions(plumb_daq PUBLIC ASIO_STANDALONE)
