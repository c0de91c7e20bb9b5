"""Simulator of the Ember motor controller for checking tray-swap command streams.

It reads the bytes smith writes to the motor controller (I2C slave 0x10), frames
them the way the AVR firmware does, integrates the relative moves and checks the
two-tray invariants at every command and exposure.  Standard library only.
Part of the LayerCode two-tray patch (GPL-2.0-or-later).
"""

from .protocol import Command, frame_commands, parse_trace
from .machine import MotorController, Limits, Report, Violation, replay

__all__ = ["Command", "frame_commands", "parse_trace", "MotorController", "Limits",
           "Report", "Violation", "replay"]
