"""An absolute encoder as a Modbus TCP server (pymodbus), written from docs/devices.md
("Mapping a new device", the typed-register encoder example): unit 11, input registers only,
the position an i32 in low-word-first order at 0x0010-0x0011, the status word at 0x0018
(bit 0 valid), nothing else mapped. Every other address, the hole 0x0012-0x0017 included,
answers exception 0x02 (illegal data address).

Usage: python typed_encoder.py COUNTS. Prints "listening PORT" once it accepts connections,
then serves until killed.
"""

import asyncio
import sys

from pymodbus.datastore import (
    ModbusDeviceContext,
    ModbusServerContext,
    ModbusSparseDataBlock,
)

from serve import serve


async def main():
    counts = int(sys.argv[1])
    low, high = counts & 0xFFFF, (counts >> 16) & 0xFFFF
    # Addresses are the zero-based ones on the wire.
    inputs = ModbusSparseDataBlock({0x10: [low, high], 0x18: [0x0001]})
    device = ModbusDeviceContext(ir=inputs)
    context = ModbusServerContext(devices={11: device}, single=False)
    await serve(context)


asyncio.run(main())
