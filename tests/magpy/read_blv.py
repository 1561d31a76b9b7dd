"""Reads an IBFV2.00 file with MagPy and prints what MagPy keeps as JSON.

Usage: python read_blv.py FILE.BLV

Prints {"components": ..., "station": ..., "observed": [[time, a, b, z, s], ...],
"adopted": [[time, a, b, z, s, delta_f, flag], ...]}, times ISO 8601, D in degrees as MagPy
converts it, NaN as null.
"""
import json
import math
import sys

from magpy.stream import read


def number(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(v) else v


def rows(stream, keys):
    times = stream.ndarray[0]
    columns = [stream.ndarray[stream.KEYLIST.index(k)] for k in keys]
    out = []
    for i, t in enumerate(times):
        row = [t.isoformat() if hasattr(t, "isoformat") else str(t)]
        for k, c in zip(keys, columns):
            if len(c) <= i:
                row.append(None)
            elif k == "str1":
                row.append(str(c[i]))
            else:
                row.append(number(c[i]))
        out.append(row)
    return out


def main():
    path = sys.argv[1]
    observed = read(path)
    adopted = read(path, mode="adopted")
    print(json.dumps({
        "components": observed.header.get("DataComponents"),
        "station": observed.header.get("StationID"),
        "observed": rows(observed, ["dx", "dy", "dz", "df"]),
        "adopted": rows(adopted, ["dx", "dy", "dz", "df", "f", "str1"]),
    }))


if __name__ == "__main__":
    main()
