"""Reduces one MagPy DI file with MagPy and prints its results as JSON.

Usage: python di_analysis.py DI_FILE VARIOMETER_FILE

The variometer file is also the scalar source (as MagPy's own example does). Prints
{"D_deg", "I_deg", "F_nT", "H_base_nT", "D_base_deg", "Z_base_nT", "scale_value",
"S0_D_nT", "dH_nT", "eZ_D_nT", "S0_I_nT", "eZ_I_nT"}.
"""
import json
import sys

import magpy.absolutes as di


def main():
    res = di.absolute_analysis(sys.argv[1], sys.argv[2], sys.argv[2])

    def first(key):
        return float(res._get_column(key)[0])

    print(json.dumps({
        "I_deg": first("x"), "D_deg": first("y"), "F_nT": first("f"),
        "H_base_nT": first("dx"), "D_base_deg": first("dy"), "Z_base_nT": first("dz"),
        "scale_value": first("t2"),
        "S0_D_nT": first("var1"), "dH_nT": first("var2"), "eZ_D_nT": first("var3"),
        "S0_I_nT": first("var4"), "eZ_I_nT": first("var5"),
    }))


if __name__ == "__main__":
    main()
