"""Integrates motor controller commands and checks the two-tray invariants.

Units: rotation in deci-degrees of tray (1800 = half a turn), Z in microns above
the PDMS (the start position).  The rotation home flag sits at multiples of a full
turn (tray 0 in exposure position; tray 1 is half a turn away); the angle is kept
unwound, so that winding up the plate shows.  The Z home switch is at the top,
z_top_um above the PDMS.
Moves run one after another, as the AVR executes them.
"""

from dataclasses import dataclass, field

from . import protocol as P

HALF_TURN = 1800
FULL_TURN = 3600


@dataclass
class Limits:
    z_top_um: int = 165000          # Z home switch above the PDMS
    wall_clearance_um: int = 20000  # platform height needed to pass between trays
    initial_angle: int = 777        # unknown plate angle at power-up
    initial_z_um: int = 40000


@dataclass
class Violation:
    index: int
    rule: str
    detail: str


@dataclass
class Report:
    exposures: int = 0
    swaps: int = 0
    commands: int = 0
    max_batch: int = 0
    final_angle: int = 0
    final_z_um: int = 0
    turn_signs: list = field(default_factory=list)
    violations: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.violations


class MotorController:
    """State of both axes as the motor controller would move them."""

    def __init__(self, limits: Limits = Limits()):
        self.limits = limits
        self.angle = limits.initial_angle
        self.z = limits.initial_z_um
        self.reference = None   # unwound angle of tray 0 since the last homing
        self.settings = {}
        self.batch = 0
        self.report = Report()
        self._index = 0
        self._last_exposure = None

    def _fail(self, rule, detail):
        self.report.violations.append(Violation(self._index, rule, detail))

    def on_tray_position(self) -> bool:
        return self.angle % HALF_TURN == 0

    def _rotate(self, delta):
        start, end = sorted((self.angle, self.angle + delta))
        # the plate passes between the trays at odd multiples of 90 degrees
        first = -(-(start - HALF_TURN // 2) // HALF_TURN)
        crosses = first * HALF_TURN + HALF_TURN // 2 <= end if delta else False
        if crosses and self.z < self.limits.wall_clearance_um:
            self._fail("low-turn", f"turning {delta} at z={self.z} um passes a tray "
                       f"wall below {self.limits.wall_clearance_um} um")
        if abs(delta) == HALF_TURN:
            self.report.turn_signs.append(1 if delta > 0 else -1)
        self.angle += delta

    def command(self, cmd: P.Command):
        self._index += 1
        self.report.commands += 1
        self.batch += 1
        self.report.max_batch = max(self.report.max_batch, self.batch)
        if self.batch > P.BUFFER_COMMANDS:
            self._fail("buffer", f"{self.batch} commands queued, the AVR holds "
                       f"{P.BUFFER_COMMANDS}")
        if cmd.is_general:
            if cmd.action == P.INTERRUPT:
                self.batch = 0   # smith waits for the interrupt before sending more
            elif cmd.action in (P.RESET, P.CLEAR):
                self.batch = 0
            elif not 0 < cmd.action < 8:
                self._fail("protocol", f"unknown general command {cmd.action}")
            return
        if cmd.value == 0:
            self._fail("protocol", f"zero value in {cmd}")
        if cmd.reg in (P.ROT_SETTINGS_REG, P.Z_SETTINGS_REG):
            if cmd.value < 0:
                self._fail("protocol", f"negative setting in {cmd}")
            self.settings[(cmd.reg, cmd.action)] = cmd.value
            return
        if cmd.reg == P.ROT_ACTION_REG:
            self._rotation_action(cmd)
        elif cmd.reg == P.Z_ACTION_REG:
            self._z_action(cmd)
        else:
            self._fail("protocol", f"unknown register 0x{cmd.reg:02x}")

    def _rotation_action(self, cmd):
        if (P.ROT_SETTINGS_REG, P.SPEED) not in self.settings:
            self._fail("protocol", "rotation before any rotation speed setting")
        if cmd.action == P.MOVE:
            self._rotate(cmd.value)
        elif cmd.action == P.HOME:
            if cmd.value <= 0:
                self._fail("protocol", f"homing rotation needs a positive limit: {cmd}")
                return
            to_flag = (-self.angle) % FULL_TURN
            self._rotate(to_flag if to_flag <= cmd.value else cmd.value)
            if to_flag <= cmd.value and self.z == self.limits.z_top_um:
                # homed at the top (start of a print): new reference for tray 0
                self.reference = self.angle
        else:
            self._fail("protocol", f"unknown rotation action {cmd.action}")

    def _z_action(self, cmd):
        if (P.Z_SETTINGS_REG, P.SPEED) not in self.settings:
            self._fail("protocol", "Z move before any Z speed setting")
        if cmd.action == P.MOVE:
            delta = cmd.value
        elif cmd.action == P.HOME:
            delta = min(cmd.value, self.limits.z_top_um - self.z)
        else:
            self._fail("protocol", f"unknown Z action {cmd.action}")
            return
        if delta < 0 and not self.on_tray_position():
            self._fail("lower-off-tray", f"lowering {delta} um at angle {self.angle}")
        self.z += delta
        if self.z > self.limits.z_top_um:
            self._fail("z-range", f"z={self.z} um above the home switch")
        if self.z < 0:
            self._fail("z-range", f"z={self.z} um below the PDMS")

    def expose(self, layer, tray, thickness_um):
        self._index += 1
        self.report.exposures += 1
        if self.angle % HALF_TURN != 0:
            self._fail("expose-angle", f"layer {layer}: angle {self.angle} is not a "
                       "whole number of half turns")
        elif (self.angle // HALF_TURN) % 2 != tray:
            self._fail("expose-tray", f"layer {layer}: tray {(self.angle // HALF_TURN) % 2}"
                       f" under the platform, tray {tray} wanted")
        elif self.reference is None:
            self._fail("expose-unhomed", f"layer {layer}: the rotation was never "
                       "homed at the top")
        elif self.angle - self.reference not in (0, HALF_TURN):
            self._fail("winding", f"layer {layer}: the plate has turned "
                       f"{self.angle - self.reference} since homing; swaps must "
                       "alternate so that it stays at 0 or 1800")
        if self.batch:
            self._fail("expose-moving", f"layer {layer}: {self.batch} commands still "
                       "queued at exposure")
        last = self._last_exposure
        if last is None:
            if self.z != thickness_um:
                self._fail("expose-height", f"layer {layer}: z={self.z} um, "
                           f"{thickness_um} um wanted")
        else:
            want = last[1] + thickness_um
            if self.z != want:
                self._fail("expose-height", f"layer {layer}: z={self.z} um, {want} um "
                           "wanted (previous layer plus one layer)")
            if (last[2] != tray):
                self.report.swaps += 1
        self._last_exposure = (layer, self.z, tray)


def replay(events, limits: Limits = Limits()) -> Report:
    """Run parsed trace events through a MotorController and return its report."""
    mc = MotorController(limits)
    for ev in events:
        if ev[0] == "cmd":
            mc.command(ev[1])
        else:
            mc.expose(*ev[1:])
    mc.report.final_angle, mc.report.final_z_um = mc.angle, mc.z
    return mc.report
