"""A CiA 402 profile-position drive as a Modbus TCP server (pymodbus), written from
docs/devices.md ("The CiA 402 base profile"): unit 1, holding registers at the objects'
index numbers (0x603F error code, 0x6040 controlword, 0x6041 statusword, 0x6060 modes of
operation, 0x6064 position actual value i32, 0x607A target position i32, 0x6081 profile
velocity u32, 0x6083 profile acceleration u32; 32-bit values high word first), nothing else
mapped.

State machine (statusword): switch on disabled 0x0040; shutdown (controlword 0x0006) to
ready to switch on 0x0021; switch on (0x0007) to switched on 0x0023; enable operation
(0x000F) to operation enabled 0x0027. In operation enabled with mode 1, a rising edge of
controlword bit 4 takes the target: statusword bit 12 (set-point acknowledge) is set until
bit 4 falls, bit 10 (target reached) clears, and the axis arrives MOVE_S seconds later.
Halt (bit 8) stops the axis where it is. A target of FAULT_AT counts or more is a drive
fault: statusword 0x0008 (fault), error code 0x8611 (following error); a rising edge of
controlword bit 7 clears it to switch on disabled.

Usage: python cia402_drive.py. Prints "listening PORT", then serves until killed.
"""

import asyncio
import time

from pymodbus.constants import ExcCodes
from pymodbus.simulator import DataType, SimData, SimDevice

from serve import serve

MOVE_S = 0.3
FAULT_AT = 4_000_000

CONTROLWORD, STATUSWORD, ERROR_CODE, MODE = 0x6040, 0x6041, 0x603F, 0x6060
POSITION, TARGET, VELOCITY, ACCELERATION = 0x6064, 0x607A, 0x6081, 0x6083


class Drive:
    def __init__(self):
        self.state = 0x0040
        self.fault = False
        self.error_code = 0
        self.control = 0
        self.mode = 0
        self.position = 0
        self.target = 0
        self.start = 0
        self.started = 0.0
        self.moving = False
        self.ack = False
        self.regs = {}

    def actual(self):
        if self.moving and time.monotonic() - self.started >= MOVE_S:
            self.moving = False
            self.position = self.goal
        return self.position

    def statusword(self):
        self.actual()
        if self.fault:
            return 0x0008
        word = self.state
        if self.state == 0x0027:
            if not self.moving:
                word |= 1 << 10
            if self.ack:
                word |= 1 << 12
        return word

    def control_written(self, value):
        rising = value & ~self.control
        falling = self.control & ~value
        self.control = value
        if self.fault:
            if rising & 0x80:
                self.fault, self.error_code, self.state = False, 0, 0x0040
            return
        low = value & 0x008F
        if low & 0x0F == 0x06:
            self.state = 0x0021
        elif low & 0x0F == 0x07 and self.state in (0x0021, 0x0023, 0x0027):
            self.state = 0x0023
        elif low & 0x0F == 0x0F and self.state in (0x0023, 0x0027):
            self.state = 0x0027
        else:
            self.state = 0x0040
        if self.state != 0x0027:
            return
        if value & 0x0100:
            self.position, self.moving = self.actual(), False
            return
        if rising & 0x10 and self.mode == 1:
            target = join(self.regs.get(TARGET, 0), self.regs.get(TARGET + 1, 0))
            self.ack = True
            if target >= FAULT_AT:
                self.fault, self.error_code = True, 0x8611
                return
            self.position = self.actual()
            self.goal, self.moving, self.started = target, True, time.monotonic()
        if falling & 0x10:
            self.ack = False

    def value(self, address):
        if address == STATUSWORD:
            return self.statusword()
        if address == ERROR_CODE:
            return self.error_code
        if address in (POSITION, POSITION + 1):
            hi, lo = split(self.actual())
            return hi if address == POSITION else lo
        if address == CONTROLWORD:
            return self.control
        if address == MODE:
            return self.mode
        return self.regs.get(address, 0)


def join(hi, lo):
    v = (hi << 16) | lo
    return v - (1 << 32) if v & 0x8000_0000 else v


def split(v):
    v &= 0xFFFF_FFFF
    return v >> 16, v & 0xFFFF


drive = Drive()


async def action(function_code, start_address, address, count, current_registers, set_values):
    if set_values is None:
        for i in range(count):
            current_registers[address - start_address + i] = drive.value(address + i)
        return None
    for i, v in enumerate(set_values):
        a = address + i
        if a in (STATUSWORD, ERROR_CODE, POSITION, POSITION + 1):
            return ExcCodes.ILLEGAL_ADDRESS
        drive.regs[a] = int(v)
        if a == MODE:
            drive.mode = int(v)
        elif a == CONTROLWORD:
            drive.control_written(int(v))
    return None


async def main():
    blocks = [
        SimData(ERROR_CODE, values=[0, 0, 0], datatype=DataType.REGISTERS),
        SimData(MODE, values=[0], datatype=DataType.REGISTERS),
        SimData(POSITION, values=[0, 0], datatype=DataType.REGISTERS),
        SimData(TARGET, values=[0, 0], datatype=DataType.REGISTERS),
        SimData(VELOCITY, values=[0, 0, 0, 0], datatype=DataType.REGISTERS),
    ]
    device = SimDevice(id=1, simdata=blocks, action=action)
    await serve(device)


asyncio.run(main())
