"""A Modbus TCP gateway as a pymodbus server, answering as docs/devices.md ("Errors") says a
gateway does: unit 11 behind it is the typed-register encoder of typed_encoder.py (position
i32 low word first at input 0x0010, status at 0x0018); for unit 2 the gateway has no route
(exception 0x0A, gateway path unavailable); every other unit id gets no answer behind the
gateway (exception 0x0B, gateway target device failed to respond).

Usage: python gateway.py COUNTS. Prints "listening PORT", then serves until killed.
"""

import asyncio
import sys

from pymodbus.constants import ExcCodes
from pymodbus.simulator import DataType, SimData, SimDevice

from serve import serve


def refuse(code):
    async def action(*_args):
        return code

    return action


async def main():
    counts = int(sys.argv[1])
    # One register space shared by all tables (pymodbus's shared mode): the encoder's inputs.
    registers = [
        SimData(0x10, values=[counts & 0xFFFF, counts >> 16], datatype=DataType.REGISTERS),
        SimData(0x18, values=[0x0001], datatype=DataType.REGISTERS),
    ]
    anything = [SimData(0, count=0x100, values=0, datatype=DataType.REGISTERS)]
    devices = [
        SimDevice(id=11, simdata=registers),
        SimDevice(id=2, simdata=anything, action=refuse(ExcCodes.GATEWAY_PATH_UNAVIABLE)),
        SimDevice(id=0, simdata=anything, action=refuse(ExcCodes.GATEWAY_NO_RESPONSE)),
    ]
    await serve(devices)


asyncio.run(main())
