# Bus transports: serial (termios, mark/space parity, RS485) and the simulated bus of `plumb sim`
# (its nodes, the firmware on the sensor physics, are src/simnode's).
plumb_module(NAME bus DEPS plumb_core plumb_protocol Threads::Threads)
