"""Pause / resume / cancel requests for a running print (standard library only).

Requests come from a signal handler (Ctrl-C), from the printer (Marlin's
``//action:pause`` etc.), from a control file, or from a prompt. The streamer calls
``checkpoint()`` between lines: it returns at once while running, waits while paused,
and answers ``"cancel"`` once a cancel was asked for.

Control file: a text file whose first word is ``pause``, ``resume`` or ``cancel``;
it is read again whenever its modification time changes, e.g.
``echo pause > job.ctl`` from another terminal.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable

RUNNING, PAUSED, CANCEL = "running", "paused", "cancel"
_REQUESTS = {"pause": PAUSED, "resume": RUNNING, "cancel": CANCEL, "abort": CANCEL}


class StreamControl:
    """The requested state of a print: ``running``, ``paused`` or ``cancel``.

    ``wait_paused(control, idle)`` is called while paused (default: poll every
    ``poll_s`` seconds); it must return once ``control.state`` is no longer paused.
    ``idle()`` reads what the printer sent meanwhile and should be called often.
    """

    def __init__(self, control_file: str | os.PathLike | None = None,
                 wait_paused: Callable[["StreamControl", Callable[[], None]], None] | None = None,
                 on_change: Callable[[str, str], None] | None = None, poll_s: float = 0.2):
        self.state = RUNNING
        self.control_file = Path(control_file) if control_file else None
        self.wait_paused = wait_paused or _poll_while_paused
        self.on_change = on_change or (lambda state, source: None)
        self.poll_s = poll_s
        self._file_stamp = self._stamp()

    def request(self, word: str, source: str = "user") -> None:
        """Ask for ``pause``, ``resume`` or ``cancel``; a cancel is final."""
        state = _REQUESTS.get(word.strip().lower())
        if state is None or self.state == CANCEL or state == self.state:
            return
        self.state = state
        self.on_change(state, source)

    def printer_action(self, action: str) -> None:
        """A ``//action:…`` line from the printer (its own menu or buttons)."""
        self.request(action.split()[0] if action else "", source="printer")

    def poll_file(self) -> None:
        stamp = self._stamp()
        if stamp is None or stamp == self._file_stamp:
            return
        self._file_stamp = stamp
        try:
            words = self.control_file.read_text(errors="replace").split()
        except OSError:
            return
        if words:
            self.request(words[0], source=str(self.control_file))

    def checkpoint(self, idle: Callable[[], None] = lambda: None) -> str:
        """``"go"`` or ``"cancel"``; blocks while paused."""
        self.poll_file()
        if self.state == PAUSED:
            self.wait_paused(self, idle)
        return "cancel" if self.state == CANCEL else "go"

    def _stamp(self):
        if self.control_file is None:
            return None
        try:
            info = self.control_file.stat()
        except OSError:
            return None
        return (info.st_mtime_ns, info.st_size)


def _poll_while_paused(control: StreamControl, idle: Callable[[], None]) -> None:
    while control.state == PAUSED:
        idle()
        control.poll_file()
        time.sleep(control.poll_s)
