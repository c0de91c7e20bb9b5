"""The motor controller's I2C command format.

A command is 6 bytes: register, action, int32 little-endian.  General commands
(interrupt, reset, clear, pause, resume, enable, disable) travel as one byte and
the AVR stores them as a 6-byte command of register 0xA1.  A lone 0x30 at a
command boundary is a status register read, not a command.
"""

from dataclasses import dataclass
import struct

GENERAL_REG = 0xA1
ROT_SETTINGS_REG = 0xA2
ROT_ACTION_REG = 0xA3
Z_SETTINGS_REG = 0xA4
Z_ACTION_REG = 0xA5
STATUS_REG = 0x30

INTERRUPT, RESET, CLEAR, PAUSE, RESUME, ENABLE, DISABLE = range(1, 8)
STEP_ANGLE, UNITS_PER_REV, MICROSTEPPING, JERK, SPEED = range(1, 6)
MOVE, HOME = 1, 2

COMMAND_SIZE = 6
BUFFER_BYTES = 128
BUFFER_COMMANDS = BUFFER_BYTES // COMMAND_SIZE  # 21

COMMAND_REGS = (GENERAL_REG, ROT_SETTINGS_REG, ROT_ACTION_REG, Z_SETTINGS_REG,
                Z_ACTION_REG)


class ProtocolError(ValueError):
    """A byte stream that the motor controller would misread."""


@dataclass(frozen=True)
class Command:
    reg: int
    action: int
    value: int = 0

    @property
    def is_general(self) -> bool:
        return self.reg == GENERAL_REG


def frame_commands(data: bytes) -> list:
    """Split a byte stream into commands exactly as the AVR's CommandBuffer does."""
    out = []
    i = 0
    while i < len(data):
        b = data[i]
        if b == STATUS_REG:
            i += 1
            continue
        if 0 < b < 8:
            out.append(Command(GENERAL_REG, b))
            i += 1
            continue
        if b not in COMMAND_REGS or b == GENERAL_REG:
            raise ProtocolError(f"byte 0x{b:02x} at offset {i} starts no command")
        if i + COMMAND_SIZE > len(data):
            raise ProtocolError(f"truncated command at offset {i}")
        reg, action = data[i], data[i + 1]
        (value,) = struct.unpack("<i", data[i + 2:i + 6])
        out.append(Command(reg, action, value))
        i += COMMAND_SIZE
    return out


def parse_trace(text: str) -> list:
    """Parse a trace: 'W <hex bytes>' per I2C write, 'E <layer> <tray> <thickness_um>'
    per exposure, '#' comments.  Returns a list of ('cmd', Command) and
    ('expose', layer, tray, thickness_um) events in order."""
    events = []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        kind, *rest = line.split()
        if kind == "W":
            data = bytes(int(x, 16) for x in rest)
            if len(data) not in (1, COMMAND_SIZE):
                raise ProtocolError(f"line {lineno}: an I2C write is 1 or 6 bytes, "
                                    f"not {len(data)}")
            for cmd in frame_commands(data):
                events.append(("cmd", cmd))
        elif kind == "E":
            layer, tray, thickness = (int(x) for x in rest)
            events.append(("expose", layer, tray, thickness))
        else:
            raise ProtocolError(f"line {lineno}: unknown record {kind!r}")
    return events
