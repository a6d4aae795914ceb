# The INDI driver: plumb_indi (the testable glue, no INDI) and the indi_plumb executable
# (INDI::Telescope over it, linked with Debian's libindidriver and libindiclient 1.9).
find_library(ERFA_LIBRARY erfa REQUIRED)
plumb_module(NAME indi DEPS plumb_core plumb_io plumb_protocol plumb_daq plumb_live plumb_mount plumb_sensor plumb_sim
             ${ERFA_LIBRARY})

find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBINDI REQUIRED libindi)
find_library(INDIDRIVER_LIBRARY indidriver REQUIRED)
# The client connection that aborts the snooped mount (INDI::BaseClient), as indi_watchdog's.
find_library(INDICLIENT_LIBRARY indiclient REQUIRED)
find_library(NOVA_LIBRARY nova REQUIRED)

add_executable(indi_plumb indi_plumb_main.cc)
# libindi's headers are third-party: included as SYSTEM so -Werror applies to our code only.
target_include_directories(indi_plumb SYSTEM PRIVATE ${LIBINDI_INCLUDE_DIRS})
target_link_libraries(indi_plumb PRIVATE plumb_indi ${INDIDRIVER_LIBRARY} ${INDICLIENT_LIBRARY}
                      ${NOVA_LIBRARY} Threads::Threads)
# Beside build/plumb, where indiserver and the docs expect it.
set_target_properties(indi_plumb PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

if(TARGET plumb_indi_test)
  add_dependencies(plumb_indi_test indi_plumb)
  target_compile_definitions(plumb_indi_test PRIVATE
    INDI_PLUMB_EXE="$<TARGET_FILE:indi_plumb>")
endif()
if(TARGET plumb_indi_test)
  # The server test computes sidereal time with libnova, a second method beside ERFA.
  target_link_libraries(plumb_indi_test PRIVATE ${NOVA_LIBRARY})
endif()
