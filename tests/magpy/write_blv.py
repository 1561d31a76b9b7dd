"""Writes an IBFV2.00 file with MagPy from its own DI analysis of two DI files.

Usage: python write_blv.py DI_FILE_1 DI_FILE_2 VARIOMETER_FILE STATION OUT_DIR

MagPy reduces both DI files with the variometer file (also its scalar source) and writes
the basevalues as OUT_DIR/<STATION>2018.blv; prints the path as JSON.
"""
import json
import os
import sys

import magpy.absolutes as di


def main():
    first, second, vario, station, out = sys.argv[1:6]
    res = di.absolute_analysis([first, second], vario, vario)
    res.header["StationID"] = station
    res.header["StationIAGAcode"] = station
    res.write(out, filenamebegins=station + "2018", filenameends=".blv", format_type="BLV",
              year=2018, meanh=21000, meanf=48600, deltaF=0.0)
    print(json.dumps(os.path.join(out, station + "2018.blv")))


if __name__ == "__main__":
    main()
