"""A one-line progress bar on stderr: done / total, percent, rate and ETA (stdlib only)."""

from __future__ import annotations

import sys
import time


def format_eta(seconds: float | None) -> str:
    """``h:mm:ss`` or ``m:ss``; ``--:--`` when unknown."""
    if seconds is None or seconds != seconds or seconds < 0:
        return "--:--"
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def format_progress(done: int, total: int, elapsed_s: float, width: int = 30, unit: str = "lines") -> str:
    """``[#####.....] 120/400 lines  30.0%  ETA 1:10``; ETA from the mean rate so far."""
    fraction = 1.0 if total <= 0 else min(1.0, max(0.0, done / total))
    filled = int(fraction * width)
    eta = None if done <= 0 or elapsed_s <= 0 else elapsed_s / done * (total - done)
    bar = "#" * filled + "." * (width - filled)
    return f"[{bar}] {done}/{total} {unit} {100 * fraction:5.1f}%  ETA {format_eta(eta)}"


class ProgressBar:
    """Redraws at most every ``min_interval_s`` on a terminal (``\\r``); on anything
    else (a log file) prints one line per ``log_step`` percent."""

    def __init__(self, total: int, stream=None, unit: str = "lines", min_interval_s: float = 0.2,
                 log_step: float = 10.0, clock=time.monotonic):
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.unit = unit
        self.min_interval_s = min_interval_s
        self.log_step = log_step
        self.clock = clock
        self.started = clock()
        self._last_draw = -1e9
        self._last_logged = float("-inf")
        self._paused_at = None
        self._paused_total = 0.0
        self.is_tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def pause(self) -> None:
        if self._paused_at is None:
            self._paused_at = self.clock()

    def resume(self) -> None:
        if self._paused_at is not None:
            self._paused_total += self.clock() - self._paused_at
            self._paused_at = None

    def elapsed(self) -> float:
        now = self._paused_at if self._paused_at is not None else self.clock()
        return now - self.started - self._paused_total

    def update(self, done: int, total: int | None = None) -> None:
        total = self.total if total is None else total
        text = format_progress(done, total, self.elapsed(), unit=self.unit)
        if self.is_tty:
            now = self.clock()
            if done >= total or now - self._last_draw >= self.min_interval_s:
                self._last_draw = now
                self.stream.write("\r" + text)
                self.stream.flush()
            return
        percent = 100.0 * done / total if total else 100.0
        if percent >= self._last_logged + self.log_step or (done >= total and self._last_logged < 100.0):
            self._last_logged = 100.0 if done >= total else percent - percent % self.log_step
            self.stream.write(text + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.is_tty:
            self.stream.write("\n")
            self.stream.flush()
