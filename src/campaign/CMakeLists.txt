# Calibration and pointing campaigns: motor nodes, scenes (the world behind `plumb sim`), the
# campaign runner, and the in-process simulated observatory used by `plumb campaign --sim`,
# `plumb demo` and the end-to-end test.
plumb_module(NAME campaign
  DEPS plumb_core plumb_io plumb_protocol plumb_firmware plumb_bus plumb_daq plumb_sim
       plumb_sensor plumb_mount Eigen3::Eigen Threads::Threads
  TEST_DEPS plumb_sim)
