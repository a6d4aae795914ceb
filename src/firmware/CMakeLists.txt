# The sensor-node firmware. The host library holds the application (app/), the host HAL with
# its register-level virtual devices (hal/host/) and HostNode; the AVR images are built from
# app/, hal/avr/ and boot/ by mk/firmware.mk (`make firmware`).
# queue_share_bench runs the node through the whole acquisition chain (bus, bridge, DAQ).
plumb_module(NAME firmware DEPS plumb_core plumb_protocol TEST_DEPS plumb_bus plumb_daq)
target_sources(plumb_firmware PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/app/binning.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/app/bin_queue.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/app/eeprom_layout.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/app/interlock.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/app/node.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/hal/host/host_hal.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/hal/host/virtual_devices.cc)
