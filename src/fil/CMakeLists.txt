# Firmware-in-the-loop: real AVR images under simavr (Debian libsimavr-dev).
# (Not through pkg-config: simavr.pc names libelf as a private requirement, whose .pc file
# only libelf-dev installs; the shared libsimavr already links libelf.)
find_path(SIMAVR_INCLUDE_DIR simavr/sim_avr.h REQUIRED)
find_library(SIMAVR_LIBRARY NAMES simavr REQUIRED)
add_library(fil_simavr INTERFACE)
target_include_directories(fil_simavr INTERFACE ${SIMAVR_INCLUDE_DIR}/simavr)
target_link_libraries(fil_simavr INTERFACE ${SIMAVR_LIBRARY})

plumb_module(NAME fil DEPS plumb_core plumb_protocol plumb_firmware fil_simavr TEST_DEPS plumb_sim)

# The harness's own test program (testfw/echo.c), built for the atmega8 twice: as an
# application at 0 and linked into a 1024-word boot section at 0x1800.
find_program(AVR_GCC avr-gcc REQUIRED)
set(fil_testfw_dir ${CMAKE_CURRENT_BINARY_DIR}/testfw)
set(fil_avr_flags -mmcu=atmega8 -Os -std=gnu99 -Wall -Wextra -Werror)
add_custom_command(
  OUTPUT ${fil_testfw_dir}/echo-app-atmega8.elf ${fil_testfw_dir}/echo-boot-atmega8.elf
  COMMAND ${CMAKE_COMMAND} -E make_directory ${fil_testfw_dir}
  COMMAND ${AVR_GCC} ${fil_avr_flags} -DIMAGE_ID='A'
          -o ${fil_testfw_dir}/echo-app-atmega8.elf ${CMAKE_CURRENT_SOURCE_DIR}/testfw/echo.c
  COMMAND ${AVR_GCC} ${fil_avr_flags} -DIMAGE_ID='B' -Wl,--section-start=.text=0x1800
          -o ${fil_testfw_dir}/echo-boot-atmega8.elf ${CMAKE_CURRENT_SOURCE_DIR}/testfw/echo.c
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/testfw/echo.c
  COMMENT "avr-gcc: fil test program (atmega8)"
  VERBATIM)
add_custom_target(fil_testfw DEPENDS ${fil_testfw_dir}/echo-app-atmega8.elf
                                     ${fil_testfw_dir}/echo-boot-atmega8.elf)
if(TARGET plumb_fil_test)
  add_dependencies(plumb_fil_test fil_testfw)
  target_compile_definitions(plumb_fil_test PRIVATE FIL_TESTFW_DIR="${fil_testfw_dir}")
endif()
