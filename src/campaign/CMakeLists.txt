# Calibration and pointing campaigns: motor nodes, scenes (the world behind `plumb sim`), the
# campaign runner, and the in-process simulated observatory used by `plumb campaign --sim`,
# `plumb demo` and the end-to-end test.
# The planner (plans.cc) needs only the rig geometry (src/rig); the scenes are the simulated
# world (src/sim) on simulated nodes (src/simnode).
plumb_module(NAME campaign
  DEPS plumb_core plumb_io plumb_protocol plumb_bus plumb_daq plumb_rig plumb_sim plumb_simnode
       plumb_sensor plumb_mount Eigen3::Eigen Threads::Threads
  TEST_DEPS plumb_sim)
