"""Reads an IAGA-2002 file with MagPy and prints its samples as JSON.

Usage: python read_iaga.py FILE

Prints {"components": ..., "station": ..., "samples": [[time, x, y, z, f], ...]}, the four
columns as MagPy keys them (x, y, z, f), NaN as null.
"""
import json
import math
import sys

from magpy.stream import read


def number(v):
    v = float(v)
    return None if math.isnan(v) else v


def main():
    s = read(sys.argv[1])
    cols = [s.ndarray[s.KEYLIST.index(k)] for k in ("x", "y", "z", "f")]
    samples = [[t.isoformat()] + [number(c[i]) for c in cols] for i, t in enumerate(s.ndarray[0])]
    print(json.dumps({
        "components": s.header.get("DataComponents"),
        "station": s.header.get("StationID"),
        "samples": samples,
    }))


if __name__ == "__main__":
    main()
