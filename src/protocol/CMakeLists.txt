# The wire protocol. crc16.cc, wire.cc and frame.cc are freestanding and also compiled into the
# AVR firmware (mk/firmware.mk); master.cc is the host's side (requests and replies).
plumb_module(NAME protocol DEPS plumb_core)
