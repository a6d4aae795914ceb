# Bus transports: serial (termios, mark/space parity, RS485) and the simulated bus of `plumb sim`
# (whose nodes run the host build of the firmware on the sensor physics simulator).
plumb_module(NAME bus DEPS plumb_core plumb_protocol plumb_firmware plumb_sim Threads::Threads
             TEST_DEPS plumb_core)
