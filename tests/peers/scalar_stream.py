#!/usr/bin/env python3
"""A scalar magnetometer of another make, streaming the layout of docs/devices.md ("Scalar
magnetometer": `F=<nT> <date>T<time> Q=<quality>*<XOR>\\r\\n`), written from that description
only, as an independent peer for the described-stream driver.

It opens a pseudo-terminal pair, prints "PTY <path of the device end>" on stdout and writes
one line every --interval seconds on the pair's other end, the sample times starting at
--start and advancing by --step seconds (not the clock: the lines are the same on every run).

Options:
  --field NT       the field it reports, nT (three decimals)
  --quality Q      the quality it reports
  --start T        the first sample's time, UTC, e.g. 2026-12-12T08:15:30.50
  --step S         seconds between sample times (default 2)
  --interval S     real seconds between lines (default 0.05)
  --garble-every N every Nth line has a digit of its field changed (its checksum then
                   no longer matches)
"""

import argparse
import datetime
import os
import termios
import time
import tty


def xor(data):
    x = 0
    for b in data:
        x ^= b
    return x


def line(field, at, quality, garble):
    # Hundredths of a second: the layout's %2f.
    stamp = at.strftime("%Y-%m-%dT%H:%M:%S.") + "%02d" % (at.microsecond // 10000)
    body = "F=%.3f %s Q=%d" % (field, stamp, quality)
    checksum = xor(body.encode("ascii"))
    if garble:
        body = body[:4] + ("0" if body[4] != "0" else "1") + body[5:]
    return ("%s*%02X\r\n" % (body, checksum)).encode("ascii")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--field", type=float, default=48123.456)
    ap.add_argument("--quality", type=int, default=97)
    ap.add_argument("--start", default="2026-12-12T08:15:30.50")
    ap.add_argument("--step", type=float, default=2.0)
    ap.add_argument("--interval", type=float, default=0.05)
    ap.add_argument("--garble-every", type=int, default=0)
    args = ap.parse_args()
    start = datetime.datetime.strptime(args.start, "%Y-%m-%dT%H:%M:%S.%f")
    master, slave = os.openpty()
    tty.setraw(slave, termios.TCSANOW)
    print("PTY %s" % os.ttyname(slave), flush=True)
    n = 0
    while True:
        at = start + datetime.timedelta(seconds=n * args.step)
        garble = args.garble_every > 0 and (n + 1) % args.garble_every == 0
        try:
            os.write(master, line(args.field, at, args.quality, garble))
        except OSError:
            return 0
        n += 1
        time.sleep(args.interval)


if __name__ == "__main__":
    raise SystemExit(main())
