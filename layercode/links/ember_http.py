"""Autodesk Ember over HTTP: smith-server's local API (standard library only).

Routes (smith-server, firmware 3.2; no authentication):
- ``POST /print_file_uploads`` with header ``Accept: application/json`` and a
  multipart field ``print_file`` (a ``.tar.gz`` or ``.zip``): 200 ``{"success": …}``;
  400 ``{"error": "Please select a print file"}`` or ``"… .tar.gz or .zip file"``;
  500 ``{"error": "Printer not ready to load print data"}`` (or a pipe error).
  On success the server has sent ``STARTPRINTDATALOAD`` and ``PROCESSPRINTDATA``; the
  printer then unpacks the job (``ui_sub_state`` ``LoadingPrintData`` →
  ``LoadedPrintData`` or ``PrintDataLoadFailed``).
- ``POST /command`` with form field ``command``: ``GETSTATUS`` answers
  ``{"command": …, "response": {<PrinterStatus>}}``, ``GETFWVERSION`` and
  ``GETBOARDNUM`` a string; every other command goes to smith's command pipe and
  answers ``{"command": …}`` (500 ``{"error": …}`` when the pipe is unusable).
"""

from __future__ import annotations

import errno as errno_codes
import http.client
import json
import os
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from layercode.errors import LayerCodeError

DEFAULT_HOST = "192.168.7.2"  # the Ember's address on its USB network link
PRINTING_STATES = frozenset({
    "MovingToStartPosition", "InitializingLayer", "Pressing", "PressDelay", "Unpressing",
    "PreExposureDelay", "Exposing", "Printing", "PrintingLayer", "Separating", "Approaching",
    "MovingToPause", "Paused", "MovingToResume", "SwappingTray", "ConfirmCancel",
})
PRINT_DATA_SUBSTATES = frozenset({"LoadedPrintData", "HavePrintData", "PrintCompleted", "PrintCanceled"})
# The printer sits on a local link: never send its requests through an HTTP proxy.
_OPENER = urllib.request.build_opener(urllib.request.ProxyHandler({}))
# Connection failures where the request certainly did not reach the server.
_NOT_DELIVERED = (ConnectionRefusedError,)


class EmberUnreachable(LayerCodeError):
    """No HTTP connection to the printer at all (the SSH link may still work)."""


@dataclass(frozen=True)
class EmberStatus:
    """The printer's status (``PrinterStatus`` JSON). ``tray_index`` is None on stock
    firmware (the two-tray patch adds the key)."""

    state: str
    ui_sub_state: str
    layer: int = 0
    total_layers: int = 0
    seconds_left: int = 0
    is_error: bool = False
    error_code: int = 0
    error_message: str = ""
    job_name: str = ""
    temperature: float = 0.0
    can_load_print_data: bool = False
    tray_index: int | None = None
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_json(cls, data: dict) -> "EmberStatus":
        if not isinstance(data, dict) or "state" not in data:
            raise LayerCodeError(f"the printer sent a status without 'state': {str(data)[:200]}",
                                 "is this an Ember (smith-server)?")
        return cls(
            state=str(data.get("state", "")), ui_sub_state=str(data.get("ui_sub_state", "")),
            layer=int(data.get("layer") or 0), total_layers=int(data.get("total_layers") or 0),
            seconds_left=int(data.get("seconds_left") or 0), is_error=bool(data.get("is_error")),
            error_code=int(data.get("error_code") or 0), error_message=str(data.get("error_message") or ""),
            job_name=str(data.get("job_name") or ""), temperature=float(data.get("temperature") or 0.0),
            can_load_print_data=data.get("can_load_print_data") is True,
            tray_index=int(data["tray_index"]) if data.get("tray_index") is not None else None,
            raw=dict(data),
        )

    @property
    def printing(self) -> bool:
        return self.state in PRINTING_STATES

    def summary(self) -> str:
        """One line for people."""
        text = f"{self.state} / {self.ui_sub_state}"
        if self.total_layers:
            text += f", layer {self.layer} of {self.total_layers}"
            if self.seconds_left:
                text += f", {self.seconds_left // 60} min {self.seconds_left % 60} s left"
        if self.job_name:
            text += f", job {self.job_name!r}"
        if self.tray_index is not None:
            text += f", tray {self.tray_index}"
        if self.is_error or self.error_code:
            text += f", error {self.error_code}: {self.error_message}"
        return text


def encode_multipart(field_name: str, filename: str, data: bytes, content_type: str = "application/octet-stream",
                     boundary: str | None = None) -> tuple[bytes, str]:
    """A ``multipart/form-data`` body with one file field; returns (body, Content-Type)."""
    boundary = boundary or f"layercode-{uuid.uuid4().hex}"
    if boundary.encode() in data:
        raise ValueError("boundary occurs in the data")
    safe_name = filename.replace("\\", "_").replace('"', "_").replace("\r", "").replace("\n", "")
    head = (f"--{boundary}\r\n"
            f'Content-Disposition: form-data; name="{field_name}"; filename="{safe_name}"\r\n'
            f"Content-Type: {content_type}\r\n\r\n").encode("utf-8")
    tail = f"\r\n--{boundary}--\r\n".encode()
    return head + data + tail, f"multipart/form-data; boundary={boundary}"


class EmberHTTP:
    """smith-server client. ``host`` may carry a port (``127.0.0.1:8080``).

    ``timeout`` (s) per request; ``retries`` extra attempts when a request surely
    did not arrive (connection refused/reset) — and, for status reads, also after a
    timeout. Commands that move the printer are never sent twice on a timeout.
    """

    via = "http"

    def __init__(self, host: str = DEFAULT_HOST, timeout: float = 10.0, retries: int = 2,
                 retry_delay: float = 1.0, upload_timeout: float = 300.0):
        self.host = host
        self.base = f"http://{host}"
        self.timeout = timeout
        self.retries = retries
        self.retry_delay = retry_delay
        self.upload_timeout = upload_timeout

    # transport
    def _request(self, path: str, body: bytes, content_type: str, *, idempotent: bool,
                 timeout: float | None = None) -> dict:
        request = urllib.request.Request(self.base + path, data=body, method="POST", headers={
            "Content-Type": content_type, "Accept": "application/json"})
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                time.sleep(self.retry_delay)
            try:
                with _OPENER.open(request, timeout=timeout or self.timeout) as response:
                    return _json_body(response.read(), self.host, path)
            except urllib.error.HTTPError as exc:
                payload = exc.read()
                try:
                    message = json.loads(payload).get("error")
                except (ValueError, AttributeError):
                    message = None
                if not message:
                    raise LayerCodeError(
                        f"{self.host} answered {path} with HTTP {exc.code} {exc.reason}, not like an Ember's "
                        "smith-server", "check --host; the Ember's USB link address is 192.168.7.2") from None
                raise EmberRefused(exc.code, str(message), self.host, path) from None
            except (urllib.error.URLError, OSError, http.client.HTTPException) as exc:
                reason = getattr(exc, "reason", exc)
                last = reason if isinstance(reason, Exception) else exc
                delivered_maybe = not isinstance(last, _NOT_DELIVERED) and not _is_connect_failure(last)
                if delivered_maybe and not idempotent:
                    raise LayerCodeError(
                        f"no answer from the Ember at {self.host} to {path}: {last}; it may or may not have "
                        "arrived, so it is not sent again",
                        "check with `layercode ember status` before repeating it",
                    ) from None
        raise EmberUnreachable(
            f"no answer from the Ember at {self.host} ({path}): {last}",
            "check the USB cable and `layercode ember find`; on the USB link the printer is 192.168.7.2 "
            "and this computer needs 192.168.7.1 on the USB network interface; or use --via ssh",
        )

    def command(self, command: str, *, idempotent: bool = False) -> dict:
        """``POST /command``; returns the JSON answer."""
        if not command or not command.strip():
            raise LayerCodeError("empty printer command", "e.g. START, PAUSE, RESUME, CANCEL, SWAPTRAY")
        body = urllib.parse.urlencode({"command": command}).encode()
        return self._request("/command", body, "application/x-www-form-urlencoded", idempotent=idempotent)

    # API
    def status(self) -> EmberStatus:
        answer = self.command("GETSTATUS", idempotent=True)
        return EmberStatus.from_json(answer.get("response"))

    def firmware_version(self) -> str:
        return str(self.command("GETFWVERSION", idempotent=True).get("response", ""))

    def send(self, command: str) -> None:
        """A command for smith's pipe (START, PAUSE, RESUME, CANCEL, SWAPTRAY, …)."""
        self.command(command.strip().upper())

    def upload(self, path: str | os.PathLike) -> str:
        """Upload a print job; returns the server's success message."""
        path, data = read_job(path)
        body, content_type = encode_multipart("print_file", path.name, data, "application/gzip"
                                              if path.name.lower().endswith(".gz") else "application/zip")
        try:
            answer = self._request("/print_file_uploads", body, content_type, idempotent=False,
                                   timeout=self.upload_timeout)
        except EmberRefused as exc:
            if "not ready" in exc.server_message.lower():
                hint = _not_ready_hint(self)
                raise LayerCodeError(f"the Ember at {self.host} refused the job: {exc.server_message}", hint) from None
            raise
        return str(answer.get("success", "uploaded"))


class EmberRefused(LayerCodeError):
    """smith-server answered with an HTTP error and ``{"error": …}``."""

    def __init__(self, code: int, message: str, host: str, path: str):
        super().__init__(f"the Ember at {host} refused {path} (HTTP {code}): {message}",
                         "see the printer's front panel; `layercode ember status` shows its state")
        self.code = code
        self.server_message = message


def read_job(path: str | os.PathLike) -> tuple[Path, bytes]:
    """Check a print job's name as smith-server does (``*.tar.gz`` / ``*.zip``) and read it."""
    path = Path(path)
    name = path.name.lower()
    if not (name.endswith(".tar.gz") or name.endswith(".zip")) or name in (".tar.gz", ".zip"):
        raise LayerCodeError(f"{path.name}: an Ember job must be a .tar.gz or .zip file",
                             "build one with `layercode ember build …`")
    if path.is_dir():
        raise LayerCodeError(f"print job {path} is a folder, not a file", "give the .tar.gz or .zip job file")
    if not path.is_file():
        raise LayerCodeError(f"print job {path} not found", "check the path")
    return path, path.read_bytes()


def wait_for(link, condition: Callable[[EmberStatus], bool], timeout_s: float, poll_s: float = 1.0,
             on_status: Callable[[EmberStatus], None] | None = None, what: str = "the printer") -> EmberStatus:
    """Poll ``link.status()`` until ``condition`` holds; LayerCodeError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        status = link.status()
        if on_status:
            on_status(status)
        if condition(status):
            return status
        if time.monotonic() >= deadline:
            raise LayerCodeError(f"timed out after {timeout_s:g} s waiting for {what}; now {status.summary()}",
                                 "look at the printer's front panel; raise the wait time if it is just slow")
        time.sleep(poll_s)


def wait_until_loaded(link, timeout_s: float = 120.0, poll_s: float = 1.0, on_status=None) -> EmberStatus:
    """After an upload: wait until the printer has unpacked the job."""
    status = wait_for(link, lambda s: s.ui_sub_state in ("LoadedPrintData", "PrintDataLoadFailed") or s.is_error,
                      timeout_s, poll_s, on_status, what="the job to load")
    if status.ui_sub_state != "LoadedPrintData":
        raise LayerCodeError(f"the printer could not load the job: {status.summary()}",
                             "the job's printsettings or slices are invalid; check them with the job builder")
    return status


def start_print(link, timeout_s: float = 30.0, poll_s: float = 0.5) -> EmberStatus:
    """Send START when a job is loaded and the printer is at Home; wait until it prints."""
    status = link.status()
    if status.printing:
        raise LayerCodeError(f"the printer is already printing ({status.summary()})",
                             "wait for it, or send CANCEL first")
    if status.state != "Home" or status.ui_sub_state not in PRINT_DATA_SUBSTATES:
        raise LayerCodeError(f"the printer cannot start now: {status.summary()}",
                             "upload a job first (`layercode ember upload JOB.tar.gz`) and close the door")
    link.send("START")
    return wait_for(link, lambda s: s.printing or s.is_error, timeout_s, poll_s, what="the print to start")


def swap_tray(link, timeout_s: float = 0.0, poll_s: float = 0.5) -> EmberStatus:
    """Send SWAPTRAY (two-tray firmware). With ``timeout_s`` > 0, wait until the
    reported tray changes."""
    status = link.status()
    if status.tray_index is None:
        raise LayerCodeError("the printer reports no tray_index: it runs stock firmware, which ignores SWAPTRAY",
                             "install the two-tray firmware patch (ember_firmware_patch/)")
    if not status.printing:
        raise LayerCodeError(f"SWAPTRAY only acts during a print; the printer is {status.summary()}",
                             "start a print first")
    before = status.tray_index
    link.send("SWAPTRAY")
    if timeout_s <= 0:
        return status
    return wait_for(link, lambda s: s.tray_index is not None and s.tray_index != before, timeout_s, poll_s,
                    what="the tray swap")


def _json_body(payload: bytes, host: str, path: str) -> dict:
    try:
        data = json.loads(payload)
    except ValueError:
        raise LayerCodeError(f"the server at {host} answered {path} with something that is not JSON: "
                             f"{payload[:80]!r}", "is this an Ember (smith-server)?") from None
    if not isinstance(data, dict):
        raise LayerCodeError(f"unexpected answer from {host}{path}: {str(data)[:200]}", "is this an Ember?")
    return data


def _is_connect_failure(exc: BaseException) -> bool:
    """Errors raised before a request could leave (no route, unknown host, …)."""
    if isinstance(exc, socket.gaierror):
        return True
    return getattr(exc, "errno", None) in (errno_codes.EHOSTUNREACH, errno_codes.ENETUNREACH,
                                           errno_codes.ECONNREFUSED, errno_codes.EADDRNOTAVAIL)


def _not_ready_hint(link) -> str:
    try:
        status = link.status()
    except LayerCodeError:
        return "the printer must be at its home screen with no print running"
    return (f"the printer is {status.summary()}; it takes a job only at its home screen "
            "with no print running (cancel or finish the print, close the door)")
