#!/usr/bin/env python3
"""An inclinometer speaking the "TILT-9" line protocol of docs/devices.md ("Mapping a new
device: an inclinometer with its own protocol"), written from that description only, as an
independent peer for the described-protocol inclinometer driver.

It opens a pseudo-terminal pair, prints "PTY <path of the device end>" on stdout and serves
the pair's other end: every line is `<body>;<CRC-16/MODBUS of the body, 4 hex>\\n`.

Options:
  --x-urad N, --y-urad N   the tilt it reports, microradians (integers)
  --temp C                 the temperature it reports
"""

import argparse
import os
import sys
import termios
import tty


def crc16_modbus(data):
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def frame(body):
    b = body.encode("ascii")
    return b + b";%04X\n" % crc16_modbus(b)


def unframe(line):
    """Returns the body, or None when the checksum is wrong or missing."""
    if len(line) < 5 or line[-5:-4] != b";":
        return None
    body, cs = line[:-5], line[-4:]
    try:
        if int(cs, 16) != crc16_modbus(body):
            return None
    except ValueError:
        return None
    return body.decode("ascii", "replace")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--x-urad", type=int, default=123)
    ap.add_argument("--y-urad", type=int, default=-45)
    ap.add_argument("--temp", type=float, default=21.5)
    args = ap.parse_args()
    master, slave = os.openpty()
    tty.setraw(slave, termios.TCSANOW)
    print("PTY %s" % os.ttyname(slave), flush=True)
    buf = b""
    while True:
        try:
            data = os.read(master, 1024)
        except OSError:
            return 0
        if not data:
            return 0
        buf += data
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            body = unframe(line)
            if body is None:
                reply = "E 5"
            elif body == "ID":
                reply = "ID TILT-9 2.1 SN0042"
            elif body == "GA":
                reply = "A X=%+07d Y=%+07d T=%+06.2f" % (args.x_urad, args.y_urad, args.temp)
            else:
                reply = "E 1"
            os.write(master, frame(reply))


if __name__ == "__main__":
    sys.exit(main())
