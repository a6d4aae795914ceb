# The host side of the node's horizon interlock (docs/interlock.md): a calibration and a limit
# into the node's configuration record, and the accuracy the node's integer subset costs
# (interlock_bench, against the simulator's truth). Pure computation.
plumb_module(NAME interlock DEPS plumb_core plumb_protocol plumb_firmware plumb_sensor plumb_mount
             TEST_DEPS plumb_sim)
