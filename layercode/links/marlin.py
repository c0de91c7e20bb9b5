"""Marlin serial protocol: line numbers, checksums, responses, and a G-code streamer.

All protocol details live here. The pure functions (``clean_line``, ``checksum``,
``format_line``, ``parse_response``) say what goes on the wire; ``MarlinStreamer``
uses them to send a job one line at a time ("ping-pong", like Printrun): a numbered,
checksummed line goes out, the next one only after Marlin's ``ok``.

Marlin's rules, which the streamer relies on: a line ``N<n> <cmd>*<xor>`` is executed
only when ``n`` is the last accepted number + 1 and the checksum matches; otherwise
Marlin answers ``Error:…``, ``Resend: <last+1>`` and ``ok``. So every ``ok`` not
preceded by a ``Resend`` accepts exactly the next line, and ``Resend: m`` says that
lines up to m−1 are accepted. A line lost on the way gets no answer at all: after
``timeout`` seconds of silence the line is sent again (a copy that did arrive is
refused by Marlin as a duplicate, so nothing runs twice). Standard library only;
the port is any pyserial-like object with ``write``, ``read``, ``in_waiting``.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

from layercode.errors import LayerCodeError

# Marlin's MAX_CMD_SIZE is 96 bytes including "N<n> " and "*<cs>"; keep clear of it.
MAX_LINE_BYTES = 96
# Sent on cancel: heaters and fan off, platform 5 mm up (relative), motors off.
CANCEL_SEQUENCE = ("M104 S0", "M140 S0", "M107", "G91", "G1 Z5 F600", "G90", "M84")
_FATAL_WORDS = ("halted", "kill", "stopped", "thermal runaway", "mintemp", "maxtemp", "heating failed")
_RESEND = re.compile(r"^(?:resend|rs)\s*[: ]\s*N?(\d+)", re.IGNORECASE)
_STOPPED_HINT = "the printer stopped; fix the cause and restart the print"
_OWN_NUMBER = re.compile(r"^N\d+\s*")
_UNKNOWN = re.compile(r'^echo:\s*unknown command:\s*"(.*)"', re.IGNORECASE)


class MarlinError(LayerCodeError):
    """The printer reported a fatal error, restarted, or stopped answering."""


# --- pure protocol functions -------------------------------------------------------

def clean_line(raw: str) -> str:
    """One G-code line as Marlin should get it: no ``;`` comment, no own ``N``/checksum,
    surrounding whitespace removed. Returns ``""`` for a blank or comment-only line."""
    text = raw.split(";", 1)[0].strip()
    if "*" in text:
        text = text.split("*", 1)[0].rstrip()
    return _OWN_NUMBER.sub("", text).strip()


def checksum(text: str) -> int:
    """Marlin's checksum: XOR of every byte before the ``*`` (0–255)."""
    value = 0
    for byte in text.encode("ascii", "replace"):
        value ^= byte
    return value


def format_line(number: int, command: str) -> bytes:
    """The wire form ``N<number> <command>*<checksum>\\n``."""
    body = f"N{number} {command}"
    return f"{body}*{checksum(body)}\n".encode("ascii", "replace")


def reset_line_numbers() -> bytes:
    """``M110 N0`` sent as line 0: afterwards Marlin expects line 1."""
    return format_line(0, "M110 N0")


@dataclass(frozen=True)
class Response:
    """One line from the printer. ``kind`` is ``ok``, ``resend`` (``number`` = the
    line wanted), ``busy``, ``error``, ``fatal``, ``start`` (firmware restarted),
    ``action`` (``text`` = pause/resume/cancel/…), ``unknown`` (``text`` = the command
    Marlin did not know) or ``other``."""

    kind: str
    text: str
    number: int | None = None


def parse_response(line: str) -> Response:
    """Classify one line Marlin sent (without its line ending)."""
    text = line.strip()
    low = text.lower()
    if low == "ok" or low.startswith("ok "):
        return Response("ok", text)
    match = _RESEND.match(text)
    if match:
        return Response("resend", text, int(match.group(1)))
    if low.startswith("echo:busy") or low.startswith("busy:"):
        return Response("busy", text)
    if low.startswith("!!"):
        return Response("fatal", text)
    if low.startswith("error:"):
        kind = "fatal" if any(word in low for word in _FATAL_WORDS) else "error"
        return Response(kind, text)
    if low == "start":
        return Response("start", text)
    match = _UNKNOWN.match(text)
    if match:
        return Response("unknown", match.group(1))
    if low.startswith("//action:"):
        return Response("action", low[len("//action:"):].strip())
    return Response("other", text)


def prepare_job(lines: Iterable[str]) -> list[str]:
    """The commands of a G-code file in order: comments, blank lines, the file's own
    line numbers and any ``M110`` (the streamer numbers lines itself) removed.
    Raises ``LayerCodeError`` for a line Marlin could not take in one piece."""
    commands = []
    for index, raw in enumerate(lines, 1):
        command = clean_line(raw)
        if not command or command.upper().split()[0] == "M110":
            continue
        if len(format_line(999999, command)) > MAX_LINE_BYTES:
            raise LayerCodeError(
                f"G-code line {index} is too long for Marlin ({len(command)} characters): {command[:40]}…",
                f"Marlin takes at most {MAX_LINE_BYTES} bytes per line; shorten or split the command",
            )
        commands.append(command)
    return commands


# --- the streamer -----------------------------------------------------------------

@dataclass
class StreamResult:
    """What happened: ``acked`` commands of ``total`` accepted by the printer."""

    total: int
    acked: int = 0
    sent: int = 0
    resends: int = 0
    timeouts: int = 0
    errors: list[str] = field(default_factory=list)
    cancelled: bool = False
    seconds: float = 0.0


class MarlinStreamer:
    """Streams commands to Marlin over ``port`` with line numbers, checksums and resends.

    ``timeout`` (s) is how long silence may last before the line is sent again
    (any line from the printer, e.g. ``echo:busy: processing``, restarts the clock);
    ``max_timeouts`` silences in a row end with ``MarlinError``. ``control`` (a
    ``StreamControl``) can pause or cancel between lines; ``on_progress(done, total)``
    is called after each accepted line; ``log(text)`` gets errors and notes.
    """

    def __init__(self, port, *, timeout: float = 10.0, max_timeouts: int = 5,
                 control=None, on_progress: Callable[[int, int], None] | None = None,
                 log: Callable[[str], None] | None = None, clock: Callable[[], float] = time.monotonic):
        self.port = port
        self.timeout = timeout
        self.max_timeouts = max_timeouts
        self.control = control
        self.on_progress = on_progress
        self.log = log or (lambda text: None)
        self.clock = clock
        self.next_number = 1
        self._buffer = b""
        self._stale = 0
        self._history: dict[int, str] = {}  # line number -> command, for resends
        self._oldest = 1
        self._highest_sent = 0

    # low level
    def _readline(self, deadline: float) -> str | None:
        """One line from the printer, or None if none came before ``deadline``."""
        while True:
            if b"\n" in self._buffer:
                line, self._buffer = self._buffer.split(b"\n", 1)
                return line.decode("ascii", "replace").strip("\r\x00 ")
            chunk = self.port.read(max(1, getattr(self.port, "in_waiting", 0) or 0))
            if chunk:
                self._buffer += chunk
            elif self.clock() >= deadline:
                return None

    def _write(self, data: bytes) -> None:
        try:
            self.port.write(data)
        except OSError as exc:
            raise MarlinError(f"writing to the printer failed: {exc}",
                              "check the USB cable and that the printer is on") from exc

    def _drain(self) -> None:
        """Handle whatever the printer sent while nothing was waiting (e.g. paused)."""
        while True:
            line = self._readline(self.clock())
            if line is None:
                return
            response = parse_response(line)
            if response.kind in ("fatal", "start"):
                raise MarlinError(f"printer reports: {response.text}", _STOPPED_HINT)
            if response.kind == "action" and self.control is not None:
                self.control.printer_action(response.text)

    def connect(self, attempts: int = 5) -> None:
        """Reset Marlin's line numbers (``M110 N0``), retrying while it boots."""
        for _ in range(attempts):
            self._write(reset_line_numbers())
            deadline = self.clock() + self.timeout
            rejected = False
            while True:
                line = self._readline(deadline)
                if line is None:
                    break
                response = parse_response(line)
                deadline = self.clock() + self.timeout
                if response.kind == "fatal":
                    raise MarlinError(f"printer reports: {response.text}", "fix the printer's error and restart it")
                if response.kind == "resend":
                    rejected = True
                elif response.kind == "ok":
                    if not rejected:
                        self.next_number = self._oldest = 1
                        self._history.clear()
                        self._highest_sent = 0
                        return
                    break
        raise MarlinError(
            f"no answer to M110 from the printer after {attempts} tries",
            "check --port and --baud (Marlin usually 115200 or 250000) and that the printer is on",
        )

    def stream(self, commands: list[str]) -> StreamResult:
        """Send ``commands`` (already cleaned, see ``prepare_job``); returns when all are
        accepted or the job is cancelled (then ``CANCEL_SEQUENCE`` is sent)."""
        result = StreamResult(total=len(commands))
        started = self.clock()
        self._run(commands, result, allow_control=True)
        if result.cancelled:
            self._run(list(CANCEL_SEQUENCE), StreamResult(total=len(CANCEL_SEQUENCE)), allow_control=False)
        result.seconds = self.clock() - started
        return result

    def send(self, commands: list[str]) -> StreamResult:
        """Send a few commands with no pause/cancel handling (e.g. a stop sequence)."""
        result = StreamResult(total=len(commands))
        self._run(commands, result, allow_control=False)
        return result

    def _run(self, commands: list[str], result: StreamResult, allow_control: bool) -> None:
        base = self.next_number  # line number of commands[0]
        end = base + len(commands)
        for offset, command in enumerate(commands):
            self._history[base + offset] = command
        current = base           # the line to send next
        silences = refusals = 0
        while current < end:
            if allow_control and self.control is not None:
                if self.control.checkpoint(self._drain) == "cancel":
                    result.cancelled = True
                    break
            command = self._history[current]
            self._write(format_line(current, command))
            self._highest_sent = max(self._highest_sent, current)
            result.sent += 1
            outcome = self._await_answer(current, command, result)
            if outcome is None:
                self._stale = 0
                silences += 1
                result.timeouts += 1
                self.log(f"no answer for line {current} in {self.timeout:g} s, sending it again")
                if silences >= self.max_timeouts:
                    raise MarlinError(
                        f"the printer stopped answering (line {current}, {silences} timeouts in a row)",
                        "check the connection; the print may have stopped",
                    )
                continue
            accepted = min(outcome, self._highest_sent)  # Marlin accepts only what it was sent
            # Copies sent after a timeout may have arrived too; Marlin refuses each
            # one as a duplicate, and those refusals come in while the next line waits.
            self._stale = silences if accepted >= current else 0
            silences = 0
            advanced = accepted >= current
            if advanced:
                refusals = 0
                self._forget_before(accepted - 64)
            else:
                result.resends += 1
                refusals += 1
                if refusals > 25 or accepted + 1 not in self._history:
                    raise MarlinError(
                        f"the printer keeps refusing line {accepted + 1}"
                        + (f" ({result.errors[-1]})" if result.errors else ""),
                        "check the baud rate and cable; restart the printer and the print",
                    )
            current = accepted + 1
            result.acked = max(0, min(len(commands), current - base))
            if advanced and self.on_progress:
                self.on_progress(result.acked, len(commands))
        self.next_number = current

    def _forget_before(self, number: int) -> None:
        while self._oldest < number:
            self._history.pop(self._oldest, None)
            self._oldest += 1

    def _await_answer(self, number: int, command: str, result: StreamResult) -> int | None:
        """Wait for the ``ok`` that answers one line. Returns the highest accepted line
        number (``number`` if accepted, less if Marlin asked for a resend), or None
        after ``timeout`` seconds of silence.

        A bit flipped into a newline splits a line; Marlin answers the orphaned tail
        with ``echo:Unknown command: "<tail>"`` and an ``ok`` that answers no line of
        ours, so that ``ok`` is skipped."""
        deadline = self.clock() + self.timeout
        resend_wanted = None
        foreign = False
        while True:
            line = self._readline(deadline)
            if line is None:
                return None
            deadline = self.clock() + self.timeout
            response = parse_response(line)
            if response.kind == "ok":
                if foreign:
                    foreign = False
                    continue
                if resend_wanted is None:
                    return number
                if resend_wanted == number and self._stale > 0:
                    self._stale -= 1
                    resend_wanted = None
                    continue
                return resend_wanted - 1
            if response.kind == "resend":
                resend_wanted = response.number
            elif response.kind == "unknown":
                foreign = clean_line(response.text) != command
                if not foreign:
                    self.log(f"the printer does not know {command!r} (skipped by the firmware)")
            elif response.kind == "error":
                result.errors.append(response.text)
                self.log(response.text)
            elif response.kind == "fatal":
                raise MarlinError(f"printer reports: {response.text}", _STOPPED_HINT)
            elif response.kind == "start":
                raise MarlinError("the printer restarted during the print",
                                  "check the power supply and USB cable; restart the print")
            elif response.kind == "action" and self.control is not None:
                self.control.printer_action(response.text)


def open_port(port: str, baud: int = 115200, read_timeout_s: float = 0.05):
    """Open a serial port (a device path or a pyserial URL such as ``socket://host:23``)
    with an exclusive lock. DTR/RTS are left alone, which is also what a pty needs."""
    import serial  # pyserial

    try:
        return serial.serial_for_url(port, baudrate=baud, timeout=read_timeout_s, write_timeout=10, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise LayerCodeError(
            f"cannot open serial port {port}: {exc}",
            "check the cable and the name (ls /dev/ttyUSB* /dev/ttyACM*), that no other program "
            "(OctoPrint, Cura) holds the port, and that you may use it (group dialout)",
        ) from exc
