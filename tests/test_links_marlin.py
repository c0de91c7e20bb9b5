"""Marlin link: pure protocol functions, and the streamer against FakeMarlin on a pty."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from layercode.errors import LayerCodeError
from layercode.links.control import CANCEL, PAUSED, RUNNING, StreamControl
from layercode.links.marlin import (
    CANCEL_SEQUENCE, MarlinError, MarlinStreamer, checksum, clean_line, format_line, open_port,
    parse_response, prepare_job,
)
from layercode.links.progress import ProgressBar, format_eta, format_progress
from test_links_fakes import fake_marlin_factory  # noqa: F401  (fixture)

ROOT = Path(__file__).resolve().parents[1]


def job(n: int) -> list[str]:
    """n distinct commands, so order and duplicates are visible."""
    return [f"G1 X{i % 200}.{i % 10} Y{(7 * i) % 180} E{i}" for i in range(n)]


# --- pure functions ---------------------------------------------------------------

def test_checksum_and_line_format():
    assert checksum("N1 G28") == 18  # XOR of the bytes, as Marlin's gcode_line check
    assert format_line(0, "M110 N0") == b"N0 M110 N0*125\n"
    line = format_line(4711, "G1 X10 Y-2.5 F3000")
    body, cs = line.decode().rstrip("\n").split("*")
    value = 0
    for char in body:
        value ^= ord(char)
    assert int(cs) == value and body == "N4711 G1 X10 Y-2.5 F3000"


def test_clean_line_strips_comments_numbers_and_blank_lines():
    assert clean_line("G1 X1 Y2 ; move") == "G1 X1 Y2"
    assert clean_line("   ;only comment") == ""
    assert clean_line("N12 G28*33") == "G28"
    assert clean_line("\tM104 S200\r") == "M104 S200"
    assert prepare_job(["; header", "", "G28", "M110 N5", "G1 X1 ;c", "  "]) == ["G28", "G1 X1"]
    with pytest.raises(LayerCodeError, match="too long"):
        prepare_job(["M117 " + "x" * 120])


@pytest.mark.parametrize("line, kind, number", [
    ("ok", "ok", None), ("ok T:210.0 /210.0 B:60.0", "ok", None), ("Resend: 42", "resend", 42),
    ("Resend:7", "resend", 7), ("rs N13", "resend", 13), ("rs 9", "resend", 9),
    ("echo:busy: processing", "busy", None), ("Error:checksum mismatch, Last Line: 41", "error", None),
    ("Error:Printer halted. kill() called!", "fatal", None), ("!! emergency", "fatal", None),
    ("start", "start", None), ('echo:Unknown command: "90"', "unknown", None),
    ("//action:pause", "action", None), ("echo:SD card ok", "other", None),
])
def test_parse_response(line, kind, number):
    response = parse_response(line)
    assert response.kind == kind and response.number == number


def test_progress_format():
    assert format_eta(3725) == "1:02:05" and format_eta(65) == "1:05" and format_eta(None) == "--:--"
    text = format_progress(50, 200, 10.0, width=10)
    assert text.startswith("[##........] 50/200 lines  25.0%") and text.endswith("ETA 0:30")
    stream = io.StringIO()
    bar = ProgressBar(100, stream=stream, log_step=25)
    for done in range(1, 101):
        bar.update(done)
    logged = stream.getvalue().splitlines()
    assert [line.split()[1] for line in logged] == ["1/100", "25/100", "50/100", "75/100", "100/100"]


def test_control_file_and_requests(tmp_path):
    ctl = tmp_path / "job.ctl"
    ctl.write_text("cancel\n")  # present before the start: not a request
    control = StreamControl(ctl)
    assert control.checkpoint() == "go"
    time.sleep(0.01)
    ctl.write_text("pause\n")
    seen = []

    def wait(c, idle):
        seen.append(c.state)
        ctl.write_text("resume now\n")
        c.poll_file()

    control.wait_paused = wait
    assert control.checkpoint() == "go" and seen == [PAUSED] and control.state == RUNNING
    control.request("cancel")
    control.request("resume")  # a cancel is final
    assert control.state == CANCEL and control.checkpoint() == "cancel"


# --- streamer against the simulated printer --------------------------------------

def stream_to(sim, commands, **kwargs):
    port = open_port(sim.path, 115200)
    try:
        streamer = MarlinStreamer(port, **{"timeout": 0.25, **kwargs})
        streamer.connect()
        return streamer.stream(commands)
    finally:
        port.close()


def test_stream_survives_corrupted_and_dropped_lines(fake_marlin_factory):
    sim = fake_marlin_factory(seed=7, drop=0.01, corrupt=0.01)
    commands = job(1200)
    result = stream_to(sim, commands)
    assert sim.dropped >= 5 and sim.corrupted >= 5  # the faults really happened
    assert sim.executed == commands                 # none lost, none twice, in order
    assert result.acked == result.total == len(commands) and not result.cancelled
    assert result.resends >= sim.corrupted - 1 and result.timeouts >= 1
    assert result.sent <= len(commands) + 4 * (sim.dropped + sim.corrupted) + 4


def test_slow_command_without_keepalive_is_not_executed_twice(fake_marlin_factory):
    # The first copy of G28 arrives but is answered after the timeout: the copy sent
    # again is refused as a duplicate, and the stream must not fall into sending every
    # later line twice.
    sim = fake_marlin_factory(slow={"G28": 0.6})
    commands = ["G28"] + job(200)
    result = stream_to(sim, commands)
    assert sim.executed == commands
    assert result.timeouts >= 1
    assert result.sent <= len(commands) + 4


def test_busy_keepalive_prevents_timeouts(fake_marlin_factory):
    sim = fake_marlin_factory(busy={"G29": 1.0}, busy_every=0.08)
    commands = ["G28", "G29", "G1 Z5"]
    result = stream_to(sim, commands)
    assert sim.executed == commands and result.timeouts == 0 and result.sent == 3


def test_fatal_printer_error_stops_the_stream(fake_marlin_factory):
    sim = fake_marlin_factory(halt_at="M109 S215")
    with pytest.raises(MarlinError, match="halted"):
        stream_to(sim, ["G28", "M109 S215", "G1 X1", "G1 X2"])
    assert sim.executed == ["G28", "M109 S215"]


def test_silent_printer_gives_clear_error(tmp_path):
    master, slave = os.openpty()
    try:
        port = open_port(os.ttyname(slave))
        streamer = MarlinStreamer(port, timeout=0.1)
        with pytest.raises(MarlinError, match="no answer to M110"):
            streamer.connect(attempts=2)
        port.close()
    finally:
        os.close(master)
        os.close(slave)
    with pytest.raises(LayerCodeError, match="cannot open serial port"):
        open_port(str(tmp_path / "ttyUSB9"))


def test_cancel_sends_stop_sequence_and_pause_resumes(fake_marlin_factory):
    sim = fake_marlin_factory(seed=3, corrupt=0.02)
    commands = job(300)
    control = StreamControl()
    pauses = []

    def wait_paused(c, idle):
        pauses.append(len(sim.executed))
        idle()
        c.request("resume")

    control.wait_paused = wait_paused

    def on_progress(done, total):
        if done == 100:
            control.request("pause")
        if done == 200:
            control.request("cancel")

    result = stream_to(sim, commands, control=control, on_progress=on_progress)
    assert pauses == [100]
    assert result.cancelled and result.acked == 200
    assert sim.executed == commands[:200] + list(CANCEL_SEQUENCE)


def test_printer_menu_action_pauses(fake_marlin_factory):
    sim = fake_marlin_factory()
    control = StreamControl()
    states = []

    def wait_paused(c, idle):
        states.append(c.state)
        c.request("resume")

    control.wait_paused = wait_paused

    def on_progress(done, total):
        if done == 3:
            sim.send("//action:pause\n")
            time.sleep(0.05)

    commands = job(10)
    result = stream_to(sim, commands, control=control, on_progress=on_progress)
    assert states == [PAUSED] and sim.executed == commands and result.acked == 10


# --- CLI ----------------------------------------------------------------------------

def run_cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "layercode", *args], cwd=ROOT, capture_output=True,
                          text=True, stdin=subprocess.DEVNULL, timeout=60, **kwargs)


def test_cli_print_streams_file(fake_marlin_factory, tmp_path):
    sim = fake_marlin_factory(seed=11, drop=0.01, corrupt=0.01)
    lines = ["; LayerCode test job", "G28 ; home", "", "M104 S200"] + job(400) + ["M84"]
    gcode = tmp_path / "job.gcode"
    gcode.write_text("\n".join(lines) + "\n")
    done = run_cli("print", str(gcode), "--port", sim.path, "--timeout", "0.25")
    assert done.returncode == 0, done.stderr
    assert sim.executed == prepare_job(lines)
    assert "100.0%" in done.stderr and "403/403 lines 100.0%" in done.stderr  # progress on stderr
    assert done.stdout == ""


def test_cli_sigint_without_terminal_cancels_cleanly(fake_marlin_factory, tmp_path):
    sim = fake_marlin_factory(line_delay=0.01)
    gcode = tmp_path / "job.gcode"
    gcode.write_text("\n".join(job(2000)) + "\n")
    proc = subprocess.Popen([sys.executable, "-m", "layercode", "print", str(gcode), "--port", sim.path,
                             "--timeout", "1"], cwd=ROOT, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while len(sim.executed) < 50 and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2, err
    assert "print cancelled after" in err and "Traceback" not in err
    stop = len(CANCEL_SEQUENCE)
    assert sim.executed[-stop:] == list(CANCEL_SEQUENCE)
    assert sim.executed[:-stop] == job(2000)[:len(sim.executed) - stop]
    assert 50 <= len(sim.executed) - stop < 2000


def test_cli_print_bad_input(tmp_path):
    missing = run_cli("print", str(tmp_path / "none.gcode"), "--port", "/dev/null")
    assert missing.returncode == 2 and "not found" in missing.stderr
    empty = tmp_path / "empty.gcode"
    empty.write_text("; nothing\n\n")
    done = run_cli("print", str(empty), "--port", "/dev/null")
    assert done.returncode == 2 and "no G-code commands" in done.stderr
    gcode = tmp_path / "a.gcode"
    gcode.write_text("G28\n")
    done = run_cli("print", str(gcode), "--port", str(tmp_path / "ttyUSB7"))
    assert done.returncode == 2 and "cannot open serial port" in done.stderr and "hint:" in done.stderr


@pytest.mark.parametrize("answer", ["r", "c"])
def test_cli_sigint_on_a_terminal_pauses_then_resumes_or_cancels(fake_marlin_factory, tmp_path, answer):
    sim = fake_marlin_factory(line_delay=0.005)
    commands = job(300)
    gcode = tmp_path / "job.gcode"
    gcode.write_text("\n".join(commands) + "\n")
    master, slave = os.openpty()  # the user's terminal
    try:
        proc = subprocess.Popen([sys.executable, "-m", "layercode", "print", str(gcode), "--port", sim.path,
                                 "--timeout", "1"], cwd=ROOT, stdin=slave, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 20
        while len(sim.executed) < 40 and time.monotonic() < deadline:
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        seen = []
        while not any("paused: type r" in line for line in seen):
            line = proc.stderr.readline()
            assert line, "".join(seen)  # the prompt must come before the job ends
            seen.append(line)
        paused_at = len(sim.executed)
        time.sleep(0.3)
        assert len(sim.executed) == paused_at < 300  # nothing is sent while paused
        os.write(master, f"{answer}\n".encode())
        out, err = proc.communicate(timeout=30)
        err = "".join(seen) + err
    finally:
        os.close(master)
        os.close(slave)
    assert "Traceback" not in err
    if answer == "r":
        assert proc.returncode == 0, err
        assert sim.executed == commands
    else:
        assert proc.returncode == 2 and "print cancelled after" in err
        assert sim.executed == commands[:paused_at] + list(CANCEL_SEQUENCE)


class ScriptedPort:
    """A serial port whose printer answers each written line with ``reply(line)``."""

    def __init__(self, reply):
        self.reply, self.written, self.pending = reply, [], b""
        self.in_waiting = 0

    def write(self, data):
        line = data.decode().strip()
        self.written.append(line)
        self.pending += self.reply(line).encode()

    def read(self, size=1):
        data, self.pending = self.pending, b""
        if not data:
            time.sleep(0.001)
        return data


def test_resend_of_a_line_from_an_earlier_batch():
    refused_once = []

    def reply(line):
        if line.startswith("N2 ") and not refused_once:  # Marlin says line 1 never arrived
            refused_once.append(line)
            return "Error:Line Number is not Last Line Number+1, Last Line: 0\nResend: 1\nok\n"
        return "ok\n"

    port = ScriptedPort(reply)
    streamer = MarlinStreamer(port, timeout=0.2)
    streamer.connect()
    streamer.send(["G28"])
    result = streamer.send(["G1 X1", "G1 X2"])
    assert [line.split("*")[0] for line in port.written] == [
        "N0 M110 N0", "N1 G28", "N2 G1 X1", "N1 G28", "N2 G1 X1", "N3 G1 X2"]
    assert result.acked == 2 and result.resends == 1


def test_endless_refusal_ends_with_clear_error():
    port = ScriptedPort(lambda line: "ok\n" if "M110" in line else
                        "Error:checksum mismatch, Last Line: 0\nResend: 1\nok\n")
    streamer = MarlinStreamer(port, timeout=0.2)
    streamer.connect()
    with pytest.raises(MarlinError, match="keeps refusing line 1.*checksum mismatch"):
        streamer.send(["G28"])
    assert 20 < len(port.written) < 40


def test_cli_control_file_pauses_and_cancels(fake_marlin_factory, tmp_path):
    sim = fake_marlin_factory(line_delay=0.005)
    commands = job(1000)
    gcode = tmp_path / "job.gcode"
    gcode.write_text("\n".join(commands) + "\n")
    ctl = tmp_path / "job.ctl"
    proc = subprocess.Popen([sys.executable, "-m", "layercode", "print", str(gcode), "--port", sim.path,
                             "--timeout", "1", "--control", str(ctl)], cwd=ROOT, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while len(sim.executed) < 30 and time.monotonic() < deadline:
        time.sleep(0.01)
    ctl.write_text("pause\n")
    while True:  # wait until sending stops
        before = len(sim.executed)
        time.sleep(0.4)
        if len(sim.executed) == before:
            break
    paused_at = len(sim.executed)
    ctl.write_text("cancel\n")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "asked by" in err and "print cancelled after" in err
    assert 30 <= paused_at < 1000
    assert sim.executed == commands[:paused_at] + list(CANCEL_SEQUENCE)
