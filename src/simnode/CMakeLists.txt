# Simulated sensor nodes for the simulated bus: the node firmware (the host build, or the AVR
# images under simavr) fed by the sensor physics. The one adapter between firmware, fil, sim
# and bus::SimNode; `plumb sim`, the campaign's scenes and the daq tests use it.
plumb_module(NAME simnode
  DEPS plumb_core plumb_protocol plumb_bus plumb_firmware plumb_fil plumb_sim Eigen3::Eigen)

