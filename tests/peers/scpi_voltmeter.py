#!/usr/bin/env python3
"""A small SCPI digital voltmeter on a raw TCP socket, written from docs/devices.md
("SCPI voltmeter") only, as an independent peer for the SCPI fluxgate driver.

It listens on 127.0.0.1 (port 0 unless --port), prints "PORT <n>" on stdout once it
listens, and answers one client at a time. Headers are matched in the SCPI way: each
node in its short form (the upper-case part) or its long form, in any case.

Options:
  --volts V        the voltage it measures (default 0.5)
  --noise V        standard deviation of the samples' noise (default 0)
  --delay-first S  answer the first READ?/FETC? S seconds late (a slow reply)
  --garble N       the first N readings (READ?/FETC?) come with a letter in a number
  --garble-idn N   the first N identities (*IDN?) come without their commas
  --overload       every reading is the overload value 9.9E+37
"""

import argparse
import math
import random
import socket
import sys
import time

RANGES = [0.1, 1.0, 10.0, 100.0, 1000.0]
NPLCS = [0.02, 0.2, 1.0, 10.0, 100.0]
MAX_COUNT = 1000


def node_matches(node, pattern):
    """pattern is like 'VOLTage': short form is the upper-case part."""
    short = "".join(c for c in pattern if c.isupper() or c == "*" or c == "?")
    node = node.upper()
    return node in (short.upper(), pattern.upper())


def header_matches(header, pattern):
    # Optional leading colon; the query mark belongs to the last node.
    h = header.lstrip(":").split(":")
    p = pattern.split(":")
    return len(h) == len(p) and all(node_matches(a, b) for a, b in zip(h, p))


class Voltmeter:
    def __init__(self, args):
        self.args = args
        self.errors = []
        self.reset()
        self.reads = 0
        self.identities = 0
        self.last = []

    def reset(self):
        self.range = 10.0
        self.nplc = 10.0
        self.count = 1
        self.stats = False
        self.stats_values = []

    def error(self, code, text):
        self.errors.append((code, text))

    def sample(self):
        if self.args.overload:
            return 9.9e37
        v = self.args.volts + random.gauss(0.0, self.args.noise)
        if abs(v) > self.range * 1.2:
            return 9.9e37
        return v

    def measure(self):
        # One sample takes its integration time (at 50 Hz mains).
        time.sleep(min(self.count * self.nplc / 50.0, 5.0) / 20.0)
        values = [self.sample() for _ in range(self.count)]
        self.last = values
        if self.stats:
            self.stats_values.extend(values)
        return values

    def maybe_garble(self, reply):
        # A digit changed into a letter on the way: the reply no longer reads as numbers.
        if self.reads <= self.args.garble:
            return reply[:3] + "x" + reply[4:]
        return reply

    def maybe_delay(self):
        self.reads += 1
        if self.reads == 1 and self.args.delay_first > 0:
            time.sleep(self.args.delay_first)

    def handle(self, line):
        """Returns the reply text or None."""
        line = line.strip()
        if not line:
            return None
        header, _, arg = line.partition(" ")
        arg = arg.strip()
        if header_matches(header, "*IDN?"):
            self.identities += 1
            if self.identities <= self.args.garble_idn:
                return "Example Instruments DVM-5025 SN000123 1.0.4"
            return "Example Instruments,DVM-5025,SN000123,1.0.4"
        if header_matches(header, "*RST"):
            self.reset()
            return None
        if header_matches(header, "*CLS"):
            self.errors = []
            return None
        if header_matches(header, "*OPC?"):
            return "1"
        if header_matches(header, "CONFigure:VOLTage:DC"):
            try:
                r = float(arg)
            except ValueError:
                self.error(-224, "Illegal parameter value")
                return None
            if r not in RANGES:
                self.error(-222, "Data out of range")
                return None
            self.range = r
            self.count = 1
            return None
        if header_matches(header, "VOLTage:DC:NPLCycles"):
            try:
                n = float(arg)
            except ValueError:
                self.error(-224, "Illegal parameter value")
                return None
            if n not in NPLCS:
                self.error(-222, "Data out of range")
                return None
            self.nplc = n
            return None
        if header_matches(header, "SAMPle:COUNt"):
            try:
                n = int(arg)
            except ValueError:
                self.error(-224, "Illegal parameter value")
                return None
            if not 1 <= n <= MAX_COUNT:
                self.error(-222, "Data out of range")
                return None
            self.count = n
            return None
        if header_matches(header, "CALCulate:AVERage:STATe"):
            self.stats = arg.upper() in ("ON", "1")
            self.stats_values = []
            return None
        if header_matches(header, "CALCulate:AVERage:CLEar"):
            self.stats_values = []
            return None
        if header_matches(header, "INITiate"):
            self.measure()
            return None
        if header_matches(header, "READ?"):
            self.maybe_delay()
            return self.maybe_garble(",".join("%+.8E" % v for v in self.measure()))
        if header_matches(header, "FETCh?"):
            self.maybe_delay()
            return self.maybe_garble(",".join("%+.8E" % v for v in self.last))
        if header_matches(header, "CALCulate:AVERage:AVERage?"):
            v = self.stats_values
            return "%+.8E" % (sum(v) / len(v) if v else 0.0)
        if header_matches(header, "CALCulate:AVERage:SDEViation?"):
            v = self.stats_values
            if len(v) < 2:
                return "%+.8E" % 0.0
            m = sum(v) / len(v)
            return "%+.8E" % math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))
        if header_matches(header, "CALCulate:AVERage:COUNt?"):
            return "%+.8E" % len(self.stats_values)
        if header_matches(header, "SYSTem:ERRor?") or header_matches(header, "SYSTem:ERRor:NEXT?"):
            if self.errors:
                code, text = self.errors.pop(0)
                return '%+d,"%s"' % (code, text)
            return '+0,"No error"'
        self.error(-113, "Undefined header")
        return None


def serve(conn, dvm):
    buf = b""
    while True:
        data = conn.recv(4096)
        if not data:
            return
        buf += data
        while b"\n" in buf:
            raw, buf = buf.split(b"\n", 1)
            reply = dvm.handle(raw.decode("ascii", "replace"))
            if reply is not None:
                try:
                    conn.sendall(reply.encode("ascii") + b"\n")
                except OSError:
                    return


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--volts", type=float, default=0.5)
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--delay-first", type=float, default=0.0)
    ap.add_argument("--overload", action="store_true")
    ap.add_argument("--garble", type=int, default=0)
    ap.add_argument("--garble-idn", type=int, default=0)
    args = ap.parse_args()
    random.seed(17)
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", args.port))
    srv.listen(4)
    print("PORT %d" % srv.getsockname()[1], flush=True)
    dvm = Voltmeter(args)
    while True:
        conn, _ = srv.accept()
        with conn:
            try:
                serve(conn, dvm)
            except (ConnectionResetError, BrokenPipeError):
                pass


if __name__ == "__main__":
    sys.exit(main())
