"""Autodesk Ember over SSH/scp: the fallback when smith-server does not answer.

Runs the system ``ssh`` and ``scp`` (``BatchMode=yes``: never a password prompt;
the development image lets ``root`` in with an empty password, otherwise install a
key). It does on the printer what smith-server would: status from
``/run/printer_status``, commands into ``/tmp/CommandPipe``, and an upload as
purge ``/var/smith/download`` → ``STARTPRINTDATALOAD`` → copy → ``PROCESSPRINTDATA``.
Standard library only.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess

from layercode.errors import LayerCodeError
from layercode.links.ember_http import DEFAULT_HOST, EmberStatus, read_job

STATUS_FILE = "/run/printer_status"
COMMAND_PIPE = "/tmp/CommandPipe"
PRINT_DATA_DIR = "/var/smith/download"
_COMMAND = re.compile(r"^[A-Z][A-Z0-9]*$")
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def ssh_options(connect_timeout_s: int) -> list[str]:
    """Options for both ssh and scp: no prompts, bounded connect time, dead links noticed."""
    return ["-o", "BatchMode=yes", "-o", f"ConnectTimeout={connect_timeout_s}",
               "-o", "StrictHostKeyChecking=accept-new", "-o", "ServerAliveInterval=5",
               "-o", "ServerAliveCountMax=2"]


def ssh_argv(target: str, remote_command: str, connect_timeout_s: int = 10, port: int | None = None) -> list[str]:
    """``ssh`` argv running one shell command on the printer."""
    argv = ["ssh", *ssh_options(connect_timeout_s)]
    if port:
        argv += ["-p", str(port)]
    return argv + [target, remote_command]


def scp_argv(local: str, target: str, remote_path: str, connect_timeout_s: int = 10, port: int | None = None,
             legacy_protocol: bool = True) -> list[str]:
    """``scp`` argv copying one file to the printer (``-O``: the classic scp protocol,
    for servers without SFTP)."""
    argv = ["scp", *(["-O"] if legacy_protocol else []), *ssh_options(connect_timeout_s)]
    if port:
        argv += ["-P", str(port)]
    return argv + ["--", local, f"{target}:{remote_path}"]


def command_line(command: str) -> str:
    """The remote shell line that hands one command to smith."""
    if not _COMMAND.match(command):
        raise LayerCodeError(f"not a printer command: {command!r}", "commands are words like START, PAUSE, SWAPTRAY")
    pipe = shlex.quote(COMMAND_PIPE)
    return f"test -p {pipe} || {{ echo 'smith is not running: no {COMMAND_PIPE}' >&2; exit 3; }}; echo {command} > {pipe}"


class EmberSSH:
    """The same calls as ``EmberHTTP`` (status, send, upload), over ssh/scp."""

    via = "ssh"

    def __init__(self, host: str = DEFAULT_HOST, user: str = "root", timeout: float = 10.0,
                 port: int | None = None, upload_timeout: float = 300.0):
        self.host = host.rsplit(":", 1)[0] if host.count(":") == 1 else host
        self.user = user
        self.target = f"{user}@{self.host}"
        self.timeout = timeout
        self.port = port
        self.upload_timeout = upload_timeout

    def _run(self, argv: list[str], what: str, timeout: float | None = None) -> str:
        program = shutil.which(argv[0])
        if program is None:
            raise LayerCodeError(f"`{argv[0]}` is not installed", "install OpenSSH's client (Debian: openssh-client)")
        limit = (timeout or self.timeout) + 5
        try:
            done = subprocess.run([program, *argv[1:]], capture_output=True, text=True, timeout=limit,
                                  stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            raise LayerCodeError(f"{argv[0]} to {self.target} took longer than {limit:g} s ({what})",
                                 "check the USB link (`layercode ember find`)") from None
        if done.returncode == 0:
            return done.stdout
        detail = (done.stderr.strip().splitlines() or ["no message"])[-1]
        if done.returncode == 255 or "lost connection" in done.stderr:
            raise LayerCodeError(
                f"cannot reach {self.target} over SSH ({what}): {detail}",
                "BatchMode needs a key or root's empty password (development image); if the printer was "
                "reflashed, remove its old key: ssh-keygen -R " + self.host,
            )
        raise LayerCodeError(f"on {self.target}, {what} failed (exit {done.returncode}): {detail}",
                             "is smith running? see the printer's front panel")

    def run_remote(self, shell_line: str, what: str) -> str:
        return self._run(ssh_argv(self.target, shell_line, int(self.timeout), self.port), what)

    def status(self) -> EmberStatus:
        text = self.run_remote(f"cat {STATUS_FILE}", "reading the status")
        try:
            return EmberStatus.from_json(json.loads(text))
        except ValueError:
            raise LayerCodeError(f"{STATUS_FILE} on {self.target} is not JSON: {text[:80]!r}",
                                 "is smith running?") from None

    def firmware_version(self) -> str:
        return ""

    def send(self, command: str) -> None:
        self.run_remote(command_line(command.strip().upper()), f"sending {command}")

    def upload(self, path: str | os.PathLike) -> str:
        path, _ = read_job(path)
        if not _SAFE_NAME.match(path.name):
            raise LayerCodeError(f"job name {path.name!r} has characters unsafe on the remote shell",
                                 "rename it to letters, digits, '.', '-' and '_' only")
        if not self.status().can_load_print_data:
            raise LayerCodeError("Printer not ready to load print data",
                                 "it takes a job only at its home screen with no print running")
        self.run_remote(f"rm -f {PRINT_DATA_DIR}/*.tar.gz {PRINT_DATA_DIR}/*.zip", "clearing old jobs")
        self.send("STARTPRINTDATALOAD")
        remote = f"{PRINT_DATA_DIR}/{path.name}"
        try:
            self._run(scp_argv(str(path), self.target, remote, int(self.timeout), self.port),
                      "copying the job", timeout=self.upload_timeout)
        except LayerCodeError as exc:
            if "unknown option" not in exc.message and "illegal option" not in exc.message:
                raise
            # scp older than OpenSSH 8.7 has no -O and speaks the classic protocol anyway
            self._run(scp_argv(str(path), self.target, remote, int(self.timeout), self.port, legacy_protocol=False),
                      "copying the job", timeout=self.upload_timeout)
        self.send("PROCESSPRINTDATA")
        return f"copied to {self.target}:{remote}"
