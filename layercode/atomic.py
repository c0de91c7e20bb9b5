"""Atomic output files: write to a temporary file beside the target, then rename.

A failed or interrupted write (an exception, Ctrl-C, or SIGTERM) leaves no partial file
behind and leaves an existing target as it was; an input is never overwritten by accident
(standard library only).
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from pathlib import Path

from layercode.errors import LayerCodeError


def check_not_input(output: str | os.PathLike, *inputs: str | os.PathLike) -> None:
    """Refuse an output path that names one of the inputs."""
    out = Path(output)
    for item in inputs:
        if item is None:
            continue
        src = Path(item)
        if out.exists() and src.exists() and os.path.samefile(out, src):
            raise LayerCodeError(
                f"output {out} is the same file as input {src}",
                "choose another output path; inputs are never overwritten",
            )


def check_writable(path: str | os.PathLike) -> Path:
    """Refuse an output path that is a folder or lies in a folder that does not exist."""
    target = Path(path)
    if target.is_dir():
        raise LayerCodeError(f"cannot write {target}: it is a folder", "give the path of a file, not a folder")
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise LayerCodeError(f"cannot write {target}: folder {directory} does not exist", "create the folder first")
    return target


class _Terminated(SystemExit):
    """SIGTERM during a write: unwind (removing the temporary file) and exit 143."""


def _raise_terminated(signum, frame):
    raise _Terminated(128 + signum)


@contextlib.contextmanager
def _sigterm_unwinds():
    """While writing, turn a default (fatal) SIGTERM into an exception so cleanup runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        previous = signal.getsignal(signal.SIGTERM)
    except (AttributeError, ValueError):
        previous = None
    if previous is not signal.SIG_DFL:
        yield
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _os_error(target: Path, exc: OSError) -> LayerCodeError:
    return LayerCodeError(f"cannot write {target}: {exc.strerror or exc}",
                          "check the folder's permissions and free space")


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", encoding: str | None = "utf-8", newline: str | None = None):
    """Open a temporary file beside ``path``; on success rename it onto ``path``."""
    target = check_writable(path)
    directory = target.parent if str(target.parent) else Path(".")
    binary = "b" in mode
    with _sigterm_unwinds():
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=directory)
        except OSError as exc:
            raise _os_error(target, exc) from None
        try:
            with os.fdopen(fd, mode, encoding=None if binary else encoding,
                           newline=None if binary else newline) as handle:
                yield handle
                handle.flush()
                os.fsync(handle.fileno())
            os.chmod(tmp, 0o644)
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise _os_error(target, exc) from None
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_open(path, "wb") as handle:
        handle.write(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_open(path, "w") as handle:
        handle.write(text)
