plumb_module(NAME core)
