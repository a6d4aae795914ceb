# The live pipeline: calibration, pairing by bin time, noise, solution, horizon switch and
# average of the tube and hour-axis bins, for `plumb daq --model` and indi_plumb. Pure
# computation. Its tests take their truth from rotations of their own and from src/sim.
plumb_module(NAME live DEPS plumb_core plumb_protocol plumb_sensor plumb_mount
             TEST_DEPS plumb_sim)
