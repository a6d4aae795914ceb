# Bus transports: serial (termios, mark/space parity, RS485) and the simulated bus of `plumb sim`.
plumb_module(NAME bus DEPS plumb_core Threads::Threads TEST_DEPS plumb_core)
