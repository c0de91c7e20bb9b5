"""Ember two-tray patch: the I2C command bytes that the patch's C++ planner produces
for whole prints with tray swaps, replayed through the Python motor controller
simulator, which checks the invariants."""

from pathlib import Path
import struct
import subprocess
import sys

import pytest

PATCH = Path(__file__).resolve().parents[1] / "ember_firmware_patch"
sys.path.insert(0, str(PATCH))
sys.path.insert(0, str(PATCH / "tests"))
import build_standalone  # noqa: E402
from sim import protocol as P  # noqa: E402
from sim import parse_trace, replay, frame_commands  # noqa: E402


@pytest.fixture(scope="module")
def exe(tmp_path_factory):
    if build_standalone.compiler() is None:
        pytest.skip("g++ absent")
    try:
        return build_standalone.build(tmp_path_factory.mktemp("trayplanner_sim"))
    except subprocess.CalledProcessError as e:
        pytest.fail(f"compiling TrayPlanner failed:\n{e.stderr}")


def run(text):
    return replay(parse_trace(text))


def rules(report):
    return {v.rule for v in report.violations}


PRINTS = [
    # schedule, options, expected swaps
    ("0011001100", (), 4),
    ("1100", (), 1),                                  # layer 1 on tray 1
    ("0-------", ("--swap-cmd", "2,3,6"), 3),         # SWAPTRAY only
    ("0---0---", ("--swap-cmd", "2,3,4"), 2),         # explicit 0 wins at layer 5
    ("00110-0-1", ("--swap-cmd", "5,7", "--jam", "4", "--jam-resume", "2,6"), 5),
    ("0101010101", ("--home-on-approach", "--jam", "2,3"), 9),
    ("0011", ("--thickness", "100", "--rotation", "0"), 1),
]


@pytest.mark.parametrize("schedule,options,swaps", PRINTS)
def test_prints_keep_invariants(exe, schedule, options, swaps):
    report = run(build_standalone.trace(exe, schedule, *options))
    assert report.ok, report.violations
    assert report.exposures == len(schedule)
    assert report.swaps == swaps
    assert report.max_batch <= P.BUFFER_COMMANDS


def test_long_print_swaps_near_the_top(exe):
    # 1400 layers of 100 um: the last swaps have less headroom than the full lift
    schedule = ("0" * 50 + "1" * 50) * 14
    text = build_standalone.trace(exe, schedule, "--thickness", "100")
    report = run(text)
    assert report.ok, report.violations[:3]
    assert report.swaps == 27
    clamped = " ".join(f"{b:02x}" for b in struct.pack("<i", 160000 - (1349 * 100 + 2000)))
    assert f"W a5 01 {clamped}" in text


def test_too_little_headroom_is_refused(exe):
    schedule = "0" * 1449 + "1"
    res = subprocess.run([str(exe), "--trace", schedule, "--thickness", "100"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "headroom" in res.stderr


def swap_lines(text):
    lines = text.splitlines()
    start = lines.index(next(l for l in lines if l.startswith("# SwappingTray")))
    end = lines.index("W 01", start)
    return lines, start, end


def test_sim_catches_lowering_off_tray(exe):
    lines, start, end = swap_lines(build_standalone.trace(exe, "0011"))
    # drop the rotation back over the tray before the lift: the lowering after the
    # half turn then happens 60 degrees off the tray position
    del lines[start + 3]
    assert "lower-off-tray" in rules(run("\n".join(lines)))


def test_sim_catches_low_turn(exe):
    text = build_standalone.trace(exe, "0011")
    lift = " ".join(f"{b:02x}" for b in struct.pack("<i", 60000))
    low = " ".join(f"{b:02x}" for b in struct.pack("<i", 5000))
    drop = " ".join(f"{b:02x}" for b in struct.pack("<i", -60000))
    up = " ".join(f"{b:02x}" for b in struct.pack("<i", -5000))
    text = text.replace(f"a5 01 {lift}", f"a5 01 {low}").replace(f"a5 01 {drop}",
                                                                  f"a5 01 {up}")
    assert rules(run(text)) == {"low-turn"}


def test_sim_catches_wrong_height(exe):
    lines, start, end = swap_lines(build_standalone.trace(exe, "0011"))
    del lines[end - 2]          # the descent back to the separation height
    assert "expose-height" in rules(run("\n".join(lines)))


def test_sim_catches_wrong_tray_and_winding(exe):
    text = build_standalone.trace(exe, "0110")
    # both swaps turned the same way: tray right at layer 4 but plate wound up
    same_way = text.replace("a3 01 f8 f8 ff ff", "a3 01 08 07 00 00")
    assert "winding" in rules(run(same_way))
    lines = text.splitlines()
    wrong = [l.replace("E 2 1", "E 2 0") for l in lines]
    assert "expose-tray" in rules(run("\n".join(wrong)))


def test_sim_catches_buffer_overflow():
    lines = ["W 06", "W a2 05 50 46 00 00"]
    lines += ["W a3 01 0a 00 00 00"] * 20 + ["W 01"]
    report = run("\n".join(lines))
    assert report.max_batch == 23 and "buffer" in rules(report)
    assert run("\n".join(lines[:1] + lines[1:20] + ["W 01"])).ok


def test_sim_catches_protocol_errors():
    assert "protocol" in rules(run("W a3 01 0a 00 00 00"))          # no speed set
    assert "protocol" in rules(run("W a2 05 00 00 00 00"))          # zero value
    with pytest.raises(P.ProtocolError):
        parse_trace("W a3 01 0a")


def test_framing_like_the_avr():
    raw = bytes([0x30, 0x06, 0xA3, 0x01]) + struct.pack("<i", -600) + bytes([0x01])
    cmds = frame_commands(raw)
    assert cmds == [P.Command(0xA1, 6), P.Command(0xA3, 1, -600), P.Command(0xA1, 1)]
    with pytest.raises(P.ProtocolError):
        frame_commands(bytes([0x42]))


def test_cli_exit_codes(exe, tmp_path):
    good = tmp_path / "good.trace"
    good.write_text(build_standalone.trace(exe, "01"))
    bad = tmp_path / "bad.trace"
    bad.write_text(good.read_text().replace("E 2 1", "E 2 0"))
    py = sys.executable
    ok = subprocess.run([py, "-m", "sim", str(good)], cwd=PATCH, capture_output=True,
                        text=True)
    assert ok.returncode == 0 and '"ok": true' in ok.stdout
    ko = subprocess.run([py, "-m", "sim", str(bad)], cwd=PATCH, capture_output=True,
                        text=True)
    assert ko.returncode == 1 and "expose-tray" in ko.stdout


def test_real_motor_trace_keeps_invariants():
    # bytes sent by the patched upstream Motor (C++/tests/TwoTrayUT.cpp, built with
    # upstream's CMake): start turn to tray 1, swaps before layers 3, 5 and 8, a jam
    # on tray 1 at layer 6 resumed with ApproachAfterJam
    path = PATCH / "tests" / "data" / "real_motor_8layers.trace"
    report = run(path.read_text())
    assert report.ok, report.violations
    assert (report.exposures, report.swaps) == (8, 3)
    assert report.max_batch <= P.BUFFER_COMMANDS
    assert report.turn_signs.count(1) >= 2 and report.turn_signs.count(-1) >= 2


def test_real_state_machine_trace_keeps_invariants():
    # bytes sent through the patched upstream PrintEngine and state machine
    # (TwoTrayUT StateMachineTest): TrayIndex 0,1,-,- and a SWAPTRAY in layer 2
    path = PATCH / "tests" / "data" / "real_statemachine_4layers.trace"
    report = run(path.read_text())
    assert report.ok, report.violations
    assert (report.exposures, report.swaps) == (4, 2)
    assert report.turn_signs == [1, -1]
