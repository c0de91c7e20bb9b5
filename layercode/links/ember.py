"""One Ember link for the commands: HTTP (smith-server), falling back to SSH/scp.

``open_link(host, via="auto")`` gives an object with ``status()``, ``send(cmd)``,
``upload(path)`` and ``firmware_version()``. With ``auto``, a request that surely
did not reach smith-server (connection refused, no route, no answer to a status read)
is repeated over SSH, and SSH is used from then on. A command that may have arrived
is never repeated over the other link.
"""

from __future__ import annotations

from typing import Callable

from layercode.errors import LayerCodeError
from layercode.links.ember_http import DEFAULT_HOST, EmberHTTP, EmberUnreachable
from layercode.links.ember_ssh import EmberSSH

VIAS = ("auto", "http", "ssh")


class FallbackLink:
    """HTTP first; SSH after the first failure that is safe to repeat."""

    def __init__(self, http: EmberHTTP, ssh: EmberSSH, note: Callable[[str], None] = lambda text: None):
        self.http = http
        self.ssh = ssh
        self.note = note
        self.active = http

    @property
    def via(self) -> str:
        return self.active.via

    @property
    def host(self) -> str:
        return self.active.host

    def _call(self, name: str, *args):
        if self.active is self.http:
            try:
                return getattr(self.http, name)(*args)
            except EmberUnreachable as exc:
                self.note(f"HTTP failed ({exc.message.split(': ', 1)[-1]}); trying SSH")
                self.active = self.ssh
        return getattr(self.ssh, name)(*args)

    def status(self):
        return self._call("status")

    def send(self, command: str) -> None:
        return self._call("send", command)

    def upload(self, path):
        return self._call("upload", path)

    def firmware_version(self) -> str:
        return self._call("firmware_version")


def open_link(host: str = DEFAULT_HOST, via: str = "auto", timeout: float = 10.0, retries: int = 2,
              retry_delay: float = 1.0, note: Callable[[str], None] = lambda text: None):
    """An Ember link: ``via`` is ``http``, ``ssh`` or ``auto`` (HTTP, then SSH)."""
    if via not in VIAS:
        raise LayerCodeError(f"unknown link {via!r}", f"use one of {', '.join(VIAS)}")
    http = EmberHTTP(host, timeout=timeout, retries=retries, retry_delay=retry_delay)
    ssh = EmberSSH(host, timeout=timeout)
    if via == "http":
        return http
    if via == "ssh":
        return ssh
    return FallbackLink(http, ssh, note)
