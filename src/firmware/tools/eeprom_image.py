#!/usr/bin/env python3
"""The EEPROM image a sensor node is programmed with at manufacture, as Intel HEX for avrdude.

Usage: eeprom_image.py --uid 0x504C0011 --address 11 [--odr 0] [--range 0] [--bin-samples 80]
                       [--app build/firmware/node-atmega328p.hex] --out ee.hex

The layout is src/firmware/app/eeprom_layout.h (firmware::ee_make_image writes the same bytes):
identity (uid u32, CRC-16) at 0x00, settings (address, ODR code, range code, bin samples u16,
CRC-16) at 0x08, the reset counter 0 at 0x18, everything else erased (0xFF). With --app, also
the boot record at 0x10 (application length u16, CRC-16 of the application's flash bytes
[0, length), CRC-16 of the record): the bootloader then starts that application at reset;
without it the node stays in its bootloader until a bus upgrade ends with boot-start-app.
Multi-byte fields little-endian; CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), low byte first.
"""
import argparse
import sys


def crc16(data):
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def u16(v):
    return [v & 0xFF, (v >> 8) & 0xFF]


def read_hex(path):
    """The flash bytes of an Intel HEX file from address 0 to its last byte, gaps 0xFF."""
    mem, base = {}, 0
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            if not line.startswith(":"):
                sys.exit("%s:%d: not an Intel HEX record" % (path, n))
            rec = bytes.fromhex(line[1:])
            if sum(rec) & 0xFF:
                sys.exit("%s:%d: checksum error" % (path, n))
            count, addr, kind = rec[0], rec[1] << 8 | rec[2], rec[3]
            data = rec[4:4 + count]
            if kind == 0:
                for i, b in enumerate(data):
                    mem[base + addr + i] = b
            elif kind == 2:
                base = (data[0] << 8 | data[1]) << 4
            elif kind == 4:
                base = (data[0] << 8 | data[1]) << 16
            elif kind == 1:
                break
    if not mem:
        sys.exit("%s: no data records" % path)
    if min(mem) != 0:
        sys.exit("%s: the application must start at address 0, not 0x%x" % (path, min(mem)))
    return bytes(mem.get(a, 0xFF) for a in range(max(mem) + 1))


def to_hex(image):
    out = []
    for at in range(0, len(image), 16):
        chunk = image[at:at + 16]
        rec = [len(chunk), at >> 8, at & 0xFF, 0] + list(chunk)
        out.append(":" + "".join("%02X" % b for b in rec) + "%02X" % (-sum(rec) & 0xFF))
    out.append(":00000001FF")
    return "\n".join(out) + "\n"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uid", required=True, type=lambda s: int(s, 0))
    p.add_argument("--address", required=True, type=lambda s: int(s, 0))
    p.add_argument("--odr", type=int, default=0, help="ODR code, 0 = 800 Hz")
    p.add_argument("--range", type=int, default=0, help="range code, 0 = +-2 g")
    p.add_argument("--bin-samples", type=int, default=80)
    p.add_argument("--app", help="the application's .hex (writes the boot record)")
    p.add_argument("--size", type=int, default=512, help="bytes of the image (512 or 1024)")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    if not 1 <= a.address <= 0xEF:
        sys.exit("--address %d: a node address is 1..239" % a.address)
    if not 0 <= a.odr <= 7 or not 0 <= a.range <= 2 or not 1 <= a.bin_samples <= 16383:
        sys.exit("--odr 0..7, --range 0..2, --bin-samples 1..16383")
    img = [0xFF] * a.size
    ident = [(a.uid >> (8 * i)) & 0xFF for i in range(4)]
    img[0x00:0x06] = ident + u16(crc16(ident))
    settings = [a.address, a.odr, a.range] + u16(a.bin_samples)
    img[0x08:0x0F] = settings + u16(crc16(settings))
    if a.app:
        app = read_hex(a.app)
        record = u16(len(app)) + u16(crc16(app))
        img[0x10:0x16] = record + u16(crc16(record))
    img[0x18:0x1A] = [0, 0]
    with open(a.out, "w") as f:
        f.write(to_hex(bytes(img)))


if __name__ == "__main__":
    main()
