#!/usr/bin/env python3
"""A Modbus RTU server that misbehaves on purpose, written from the Modbus serial line
specification and docs/devices.md ("Modbus framing", "The late-reply guard (RTU)") only, as
an independent peer for the drivers' RTU link.

It opens a pseudo-terminal pair, prints "PTY <path of the device end>" on stdout and serves
the other end. It answers reads of input registers (function 0x04) for the units it is given;
a frame with a bad CRC or for another unit gets no reply, as the serial line rules say.
Register `a` of unit `u` holds (u * 0x1000 + a) & 0xFFFF unless the unit is an encoder
(--encoder), which holds the encoder map of docs/devices.md.

Options:
  --unit U              serve unit U with the formula above (repeatable)
  --encoder U:COUNTS    serve unit U as an absolute encoder at COUNTS, 2^24 counts per rev
  --stale-unit U        before anyone opens the device end, put on the line a reply of unit U
                        to a read of 2 input registers at 0x0000 holding 0xDEAD 0xBEEF
  --script SPEC         what to do with each request, by its number (1 is the first request
                        addressed to a served unit), comma-separated N=ACTION or N-M=ACTION:
                          ok            answer correctly (every request not in the script)
                          late:MS       answer correctly, MS milliseconds late
                          silent        no answer
                          badcrc        answer with the CRC's bytes inverted
                          unit:V        answer as unit V
                          function:F    answer with function code F
                          bytecount     answer with two more data bytes than asked for
                          exception:C   answer with exception code C (e.g. 0x0a, 0x0b, 0x06)

Every request received is written to stderr as "REQUEST n unit function address count ACTION".
"""

import argparse
import os
import select
import struct
import sys
import termios
import time
import tty


def crc16_modbus(data):
    """CRC-16/MODBUS: reflected polynomial 0xA001, initial value 0xFFFF."""
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def frame(body):
    """An RTU frame: the body (unit and PDU), then its CRC, low byte first."""
    return body + struct.pack("<H", crc16_modbus(body))


def parse_script(spec):
    actions = {}
    if not spec:
        return actions
    for item in spec.split(","):
        numbers, action = item.split("=", 1)
        if "-" in numbers:
            first, last = (int(n) for n in numbers.split("-"))
        else:
            first = last = int(numbers)
        for n in range(first, last + 1):
            actions[n] = action
    return actions


class Units:
    def __init__(self, plain, encoders):
        self.plain = set(plain)
        self.encoders = dict(encoders)

    def serves(self, unit):
        return unit in self.plain or unit in self.encoders

    def register(self, unit, address):
        """The value of an input register, or None when it is not mapped."""
        if unit in self.encoders:
            counts = self.encoders[unit]
            encoder = {
                0x0000: counts >> 16,
                0x0001: counts & 0xFFFF,
                0x0002: 0x0001,
                0x0003: (1 << 24) >> 16,
                0x0004: 0x0000,
                0x0100: 0x0E18,
                0x0101: 0x0200,
            }
            return encoder.get(address)
        return (unit * 0x1000 + address) & 0xFFFF


def answer(units, unit, function, address, count, action):
    """The bytes to send for one request, or None for no reply."""
    if action == "silent":
        return None
    if action.startswith("exception:"):
        code = int(action.split(":", 1)[1], 0)
        return frame(bytes([unit, function | 0x80, code]))
    if function != 0x04:
        return frame(bytes([unit, function | 0x80, 0x01]))
    values = [units.register(unit, a) for a in range(address, address + count)]
    if count < 1 or count > 125 or address + count > 0x10000 or None in values:
        return frame(bytes([unit, 0x84, 0x02]))
    data = b"".join(struct.pack(">H", v) for v in values)
    reply_unit, reply_function = unit, function
    if action.startswith("unit:"):
        reply_unit = int(action.split(":", 1)[1], 0)
    elif action.startswith("function:"):
        reply_function = int(action.split(":", 1)[1], 0)
    elif action == "bytecount":
        data += b"\x00\x00"
    out = frame(bytes([reply_unit, reply_function, len(data)]) + data)
    if action == "badcrc":
        out = out[:-2] + bytes(b ^ 0xFF for b in out[-2:])
    return out


def request_len(buf):
    """Length of the request frame at the start of buf, 0 when more bytes are needed, or -1
    when the function is unknown (the buffer is then resynchronised byte by byte)."""
    if len(buf) < 2:
        return 0
    function = buf[1]
    if function in (0x03, 0x04, 0x06):
        return 8
    if function == 0x10:
        return 9 + buf[6] if len(buf) >= 7 else 0
    return -1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--unit", type=lambda s: int(s, 0), action="append", default=[])
    ap.add_argument("--encoder", action="append", default=[])
    ap.add_argument("--stale-unit", type=lambda s: int(s, 0))
    ap.add_argument("--script", default="")
    args = ap.parse_args()
    encoders = []
    for e in args.encoder:
        unit, counts = e.split(":")
        encoders.append((int(unit, 0), int(counts, 0)))
    units = Units(args.unit, encoders)
    script = parse_script(args.script)

    master, slave = os.openpty()
    tty.setraw(slave, termios.TCSANOW)
    tty.setraw(master, termios.TCSANOW)
    if args.stale_unit is not None:
        # A reply left over from another program's request, waiting in the line.
        os.write(master, frame(bytes([args.stale_unit, 0x04, 4, 0xDE, 0xAD, 0xBE, 0xEF])))
    print("PTY %s" % os.ttyname(slave), flush=True)

    buf = b""
    number = 0
    while True:
        readable, _, _ = select.select([master], [], [], 1.0)
        if not readable:
            continue
        try:
            data = os.read(master, 1024)
        except OSError:
            time.sleep(0.01)
            continue
        if not data:
            continue
        buf += data
        while True:
            n = request_len(buf)
            if n == 0 or len(buf) < n:
                break
            if n < 0:
                buf = buf[1:]
                continue
            req, rest = buf[:n], buf[n:]
            body, crc = req[:-2], struct.unpack("<H", req[-2:])[0]
            if crc != crc16_modbus(body):
                # Not a frame after all: resynchronise on the next byte.
                buf = buf[1:]
                continue
            buf = rest
            unit, function = body[0], body[1]
            if not units.serves(unit):
                continue
            address, count = struct.unpack(">HH", body[2:6])
            number += 1
            action = script.get(number, "ok")
            sys.stderr.write(
                "REQUEST %d %d 0x%02x 0x%04x %d %s\n" % (number, unit, function, address, count, action)
            )
            sys.stderr.flush()
            if action.startswith("late:"):
                time.sleep(int(action.split(":", 1)[1]) / 1000.0)
            out = answer(units, unit, function, address, count, action)
            if out is not None:
                os.write(master, out)


if __name__ == "__main__":
    main()
