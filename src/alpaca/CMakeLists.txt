# The ASCOM Alpaca server of `plumb alpaca`: an HTTP/1.1 parser, the Alpaca device and
# management API (a read-only Telescope and a SafetyMonitor), the sockets (standalone Asio:
# HTTP and UDP discovery), and the devices' values from the live pipeline through
# indi::DriverCore (plumb_indi's library, which does not link INDI itself).
plumb_module(NAME alpaca
  DEPS plumb_core plumb_indi plumb_daq nlohmann_json::nlohmann_json Threads::Threads
  TEST_DEPS plumb_indi plumb_sim plumb_bus plumb_simnode plumb_daq)
target_compile_definitions(plumb_alpaca PUBLIC ASIO_STANDALONE
                           PRIVATE PLUMB_VERSION="${PROJECT_VERSION}")
if(TARGET plumb_alpaca_test)
  # The tests compute sidereal time with libnova: a second method beside ERFA's.
  find_library(NOVA_LIBRARY nova REQUIRED)
  target_link_libraries(plumb_alpaca_test PRIVATE ${NOVA_LIBRARY})
endif()
