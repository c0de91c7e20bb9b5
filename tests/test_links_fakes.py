"""Stand-ins for hardware that isn't here, speaking the real protocols, and tests that
they behave like the real thing. Imported by the other test_links_* modules.

- FakeMarlin: Marlin's serial line protocol on the master side of a pty (line
  numbers, XOR checksums, Error/Resend/ok, busy keep-alive), with seeded line
  corruption and loss.
- FakeEmber: smith-server's HTTP routes (POST /print_file_uploads multipart, POST
  /command with GETSTATUS and pipe commands) on 127.0.0.1, with PrinterStatus JSON.
- FakeUsbBackend: a pyusb IBackend that enumerates one Ember USB gadget.
"""

from __future__ import annotations

import array
import email.parser
import email.policy
import http.server
import json
import os
import random
import re
import select
import threading
import time
import tty
import urllib.parse

import pytest
import usb.backend

# ---------------------------------------------------------------------------------
# Marlin


class FakeMarlin(threading.Thread):
    """Reads the master side of a pty like Marlin reads its serial port.

    ``drop`` / ``corrupt``: probability that an incoming line is lost / has one bit
    flipped (seeded). ``slow``: {command word: seconds} executed without keep-alive;
    ``busy``: {command word: seconds} with ``echo:busy: processing`` every
    ``busy_every`` s. ``halt_at``: command after which it prints a kill error.
    """

    def __init__(self, seed=1, drop=0.0, corrupt=0.0, slow=None, busy=None, busy_every=0.1,
                 halt_at=None, line_delay=0.0):
        super().__init__(daemon=True)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.rng = random.Random(seed)
        self.drop, self.corrupt = drop, corrupt
        self.slow, self.busy = slow or {}, busy or {}
        self.busy_every, self.halt_at, self.line_delay = busy_every, halt_at, line_delay
        self.last_n = 0
        self.executed: list[str] = []
        self.unknown: list[str] = []
        self.received = 0
        self.dropped = 0
        self.corrupted = 0
        self.rejected = 0
        self.halted = False
        self._halt = threading.Event()

    def send(self, text: str) -> None:
        os.write(self.master, text.encode())

    def run(self) -> None:
        self.send("start\necho:Marlin 2.1.2.1\necho: Last Updated: 2023-07-01\n")
        buffer = b""
        while not self._halt.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if not ready:
                continue
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            buffer += chunk
            while b"\n" in buffer:
                raw, buffer = buffer.split(b"\n", 1)
                self.received += 1
                roll = self.rng.random()
                if roll < self.drop:
                    self.dropped += 1
                    continue
                if roll < self.drop + self.corrupt and raw:
                    self.corrupted += 1
                    data = bytearray(raw)
                    data[self.rng.randrange(len(data))] ^= 1 << self.rng.randrange(7)
                    pieces = bytes(data).split(b"\n")  # a flipped bit can make a newline
                else:
                    pieces = [raw]
                for piece in pieces:
                    self.process(piece.decode("ascii", "replace"))

    def stop(self) -> None:
        self._halt.set()
        self.join(2)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def _error(self, message: str) -> None:
        self.rejected += 1
        self.send(f"Error:{message}, Last Line: {self.last_n}\nResend: {self.last_n + 1}\nok\n")

    def process(self, line: str) -> None:
        line = line.split(";", 1)[0].strip()  # Marlin drops ';' comments while reading
        if not line or self.halted:
            return
        if line.startswith("N"):
            is_m110 = "M110" in line
            number = _leading_int(line[1:])
            if is_m110:
                second = line.find("N", line.find("M110") + 4)
                if second >= 0:
                    number = _leading_int(line[second + 1:])
            if number != self.last_n + 1 and not is_m110:
                return self._error("Line Number is not Last Line Number+1")
            star = line.rfind("*")
            if star < 0:
                return self._error("No Checksum with line number")
            check = 0
            for byte in line[:star].encode("ascii", "replace"):
                check ^= byte
            if check != _leading_int(line[star + 1:]):
                return self._error("checksum mismatch")
            self.last_n = number
            command = re.sub(r"^N\d*\s*", "", line[:star]).strip()
        elif "*" in line:
            return self._error("No Line Number with checksum")
        else:
            command = line
        self.execute(command)

    def execute(self, command: str) -> None:
        word = command.split()[0].upper() if command.split() else ""
        if word == "M110":
            self.send("ok\n")
            return
        if not re.match(r"[GMT]\d", command):
            self.unknown.append(command)
            self.send(f'echo:Unknown command: "{command}"\nok\n')
            return
        self.executed.append(command)
        if self.line_delay:
            time.sleep(self.line_delay)
        if word in self.slow:
            time.sleep(self.slow[word])
        if word in self.busy:
            end = time.monotonic() + self.busy[word]
            while time.monotonic() < end:
                time.sleep(self.busy_every)
                self.send("echo:busy: processing\n")
        if self.halt_at is not None and command == self.halt_at:
            self.halted = True
            self.send("Error:Printer halted. kill() called!\n")
            return
        if word == "M105":
            self.send("ok T:210.0 /210.0 B:60.0 /60.0 @:64 B@:0\n")
        else:
            self.send("ok\n")


def _leading_int(text: str) -> int:
    """strtol: the leading decimal digits, 0 if none."""
    text = text.lstrip()
    digits = ""
    for char in text:
        if not char.isdigit():
            break
        digits += char
    return int(digits) if digits else 0


@pytest.fixture
def fake_marlin_factory():
    made = []

    def make(**kwargs):
        sim = FakeMarlin(**kwargs)
        sim.start()
        made.append(sim)
        return sim

    yield make
    for sim in made:
        sim.stop()


def _exchange(sim: FakeMarlin, text: bytes, lines: int, timeout=2.0) -> list[str]:
    """Write to the slave side and read ``lines`` reply lines (skipping boot lines)."""
    fd = sim.slave
    os.write(fd, text)
    got, buffer, end = [], b"", time.monotonic() + timeout
    while len(got) < lines and time.monotonic() < end:
        ready, _, _ = select.select([fd], [], [], 0.05)
        if ready:
            buffer += os.read(fd, 4096)
            while b"\n" in buffer:
                raw, buffer = buffer.split(b"\n", 1)
                text_line = raw.decode()
                if text_line.startswith(("start", "echo:")):
                    continue
                got.append(text_line)
    return got


def test_fake_marlin_checks_numbers_and_checksums(fake_marlin_factory):
    sim = fake_marlin_factory()
    # "N0 M110 N0*125" and "N1 G28*18" are what Marlin's hosts send (XOR checksum).
    assert _exchange(sim, b"N0 M110 N0*125\n", 1) == ["ok"]
    assert _exchange(sim, b"N1 G28*18\n", 1) == ["ok"]
    assert _exchange(sim, b"N3 G1 X1*0\n", 3) == [
        "Error:Line Number is not Last Line Number+1, Last Line: 1", "Resend: 2", "ok"]
    assert _exchange(sim, b"N2 G1 X1*98\n", 3) == ["Error:checksum mismatch, Last Line: 1", "Resend: 2", "ok"]
    assert _exchange(sim, b"N2 G1 X1\n", 3)[0].startswith("Error:No Checksum")
    assert _exchange(sim, b"G1 X1*5\n", 3)[0].startswith("Error:No Line Number")
    assert sim.executed == ["G28"]


# ---------------------------------------------------------------------------------
# Ember HTTP (smith-server)

def printer_status(**changes) -> dict:
    """PrinterStatus::ToString()'s keys and types (Shared.h), at Home with no job."""
    status = {
        "state": "Home", "ui_sub_state": "NoPrintData", "change": "none", "is_error": False,
        "error_code": 0, "errno": 0, "error_message": "", "job_name": "", "job_id": "",
        "layer": 0, "total_layers": 0, "seconds_left": 0, "temperature": 0.0,
        "print_rating": "unknown", "spark_state": "ready", "spark_job_state": "",
        "spark_local_job_uuid": "", "can_load_print_data": True, "can_upgrade_projector": False,
    }
    status.update(changes)
    return status


class FakeEmber:
    """smith-server's routes on 127.0.0.1 with a scripted smith behind the command pipe.

    ``uploads``: (filename, bytes) received; ``pipe``: lines written to the command
    pipe. ``load_delay`` s after PROCESSPRINTDATA the job counts as loaded; START with
    loaded data starts a print that advances one layer per status read. ``pipe_ok``
    False makes commands fail like a missing pipe; ``tray_index`` adds the patched
    firmware's status key.
    """

    def __init__(self, tray_index=None, layers=3, load_delay=0.05):
        self.status = printer_status()
        if tray_index is not None:
            self.status["tray_index"] = tray_index
        self.layers = layers
        self.load_delay = load_delay
        self.uploads: list[tuple[str, bytes]] = []
        self.pipe: list[str] = []
        self.requests: list[tuple[str, str, dict]] = []
        self.pipe_ok = True
        self.fail_next = 0
        self._loaded_at = None
        self.lock = threading.Lock()
        fake = self

        class Handler(http.server.BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):
                pass

            def do_POST(self):
                fake.handle(self)

            def do_GET(self):
                fake.not_found(self)

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_address[1]
        self.host = f"127.0.0.1:{self.port}"
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.server.server_close()

    # smith behind the pipe
    def write_pipe(self, command: str) -> None:
        if not self.pipe_ok:
            raise OSError("Unable to send command '%s' to printer: No such file or directory" % command)
        self.pipe.append(command)
        word = command.strip().upper()
        status = self.status
        if word == "STARTPRINTDATALOAD":
            status.update(ui_sub_state="LoadingPrintData", can_load_print_data=False)
        elif word == "PROCESSPRINTDATA":
            self._loaded_at = time.monotonic() + self.load_delay
        elif word == "START" and status["state"] == "Home" and status["ui_sub_state"] in ("LoadedPrintData", "HavePrintData"):
            status.update(state="MovingToStartPosition", ui_sub_state="NoUISubState", layer=0,
                          total_layers=self.layers, can_load_print_data=False)
        elif word == "SWAPTRAY" and "tray_index" in status and status["state"] not in ("Home",):
            status["tray_index"] = 1 - status["tray_index"]

    def read_status(self) -> dict:
        status = self.status
        if self._loaded_at is not None and time.monotonic() >= self._loaded_at:
            status.update(ui_sub_state="LoadedPrintData", can_load_print_data=True, job_name="job")
            self._loaded_at = None
        elif status["state"] == "MovingToStartPosition":
            status["state"] = "PrintingLayer"
        elif status["state"] == "PrintingLayer":
            status["layer"] += 1
            if status["layer"] >= status["total_layers"]:
                status.update(state="Home", ui_sub_state="PrintCompleted", can_load_print_data=True)
        return dict(status)

    # HTTP
    def reply(self, handler, code: int, body: dict) -> None:
        data = json.dumps(body).encode()
        handler.send_response(code)
        handler.send_header("Content-Type", "application/json")
        handler.send_header("Content-Length", str(len(data)))
        handler.end_headers()
        handler.wfile.write(data)

    def not_found(self, handler) -> None:
        """Sinatra's answer to an unknown route: HTML, not JSON."""
        data = b"<!DOCTYPE html><html><body><h2>Sinatra doesn't know this ditty.</h2></body></html>"
        handler.send_response(404)
        handler.send_header("Content-Type", "text/html;charset=utf-8")
        handler.send_header("Content-Length", str(len(data)))
        handler.end_headers()
        handler.wfile.write(data)

    def handle(self, handler) -> None:
        length = int(handler.headers.get("Content-Length") or 0)
        body = handler.rfile.read(length)
        path = urllib.parse.urlsplit(handler.path).path
        with self.lock:
            self.requests.append((path, handler.headers.get("Content-Type", ""), dict(handler.headers)))
            if self.fail_next:
                self.fail_next -= 1
                handler.close_connection = True
                handler.connection.shutdown(2)  # drop the connection without an answer
                return
            if path == "/command":
                self.route_command(handler, body)
            elif path == "/print_file_uploads":
                self.route_upload(handler, body)
            else:
                self.not_found(handler)

    def route_command(self, handler, body: bytes) -> None:
        form = urllib.parse.parse_qs(body.decode(), keep_blank_values=True)
        command = (form.get("command") or [None])[0]
        if command is None or not command.strip():
            return self.reply(handler, 400, {"error": "Command parameter is required"})
        word = command.upper().strip()
        try:
            if word == "GETSTATUS":
                return self.reply(handler, 200, {"command": command, "response": self.read_status()})
            if word == "GETFWVERSION":
                return self.reply(handler, 200, {"command": command, "response": "3.2"})
            if word == "GETBOARDNUM":
                return self.reply(handler, 200, {"command": command, "response": "abc123"})
            self.write_pipe(command)
        except OSError as exc:
            return self.reply(handler, 500, {"error": str(exc)})
        self.reply(handler, 200, {"command": command})

    def route_upload(self, handler, body: bytes) -> None:
        ctype = handler.headers.get("Content-Type", "")
        wants_json = "application/json" in handler.headers.get("Accept", "")
        parts = {}
        if ctype.startswith("multipart/form-data"):
            message = email.parser.BytesParser(policy=email.policy.HTTP).parsebytes(
                b"Content-Type: " + ctype.encode() + b"\r\n\r\n" + body)
            for part in message.iter_parts():
                name = part.get_param("name", header="content-disposition")
                parts[name] = (part.get_filename(), part.get_payload(decode=True))
        upload = parts.get("print_file")
        if not wants_json:
            return self.reply(handler, 406, {"error": "this fake only speaks JSON"})
        if not upload or upload[0] is None:
            return self.reply(handler, 400, {"error": "Please select a print file"})
        filename, data = upload
        lowered = filename.lower()
        if not (lowered.endswith(".tar.gz") or lowered.endswith(".zip")) or len(filename) <= 7:
            return self.reply(handler, 400, {"error": "Please select a .tar.gz or .zip file"})
        if not self.read_status()["can_load_print_data"]:
            return self.reply(handler, 500, {"error": "Printer not ready to load print data"})
        try:
            self.write_pipe("STARTPRINTDATALOAD")
            self.uploads.append((filename, data))
            self.write_pipe("PROCESSPRINTDATA")
        except OSError as exc:
            return self.reply(handler, 500, {"error": str(exc)})
        self.reply(handler, 200, {"success": "Print file loaded successfully"})


@pytest.fixture
def fake_ember():
    with FakeEmber() as fake:
        yield fake


def test_fake_ember_parses_a_real_multipart_upload(fake_ember):
    import urllib.request

    boundary = "----x7"
    body = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"print_file\"; filename=\"a.tar.gz\"\r\n"
            f"Content-Type: application/gzip\r\n\r\n").encode() + b"\x1f\x8b\r\n--not-a-boundary\x00" + \
        f"\r\n--{boundary}--\r\n".encode()
    request = urllib.request.Request(f"http://{fake_ember.host}/print_file_uploads", data=body, headers={
        "Content-Type": f"multipart/form-data; boundary={boundary}", "Accept": "application/json"})
    with urllib.request.urlopen(request, timeout=5) as response:
        assert json.load(response) == {"success": "Print file loaded successfully"}
    assert fake_ember.uploads == [("a.tar.gz", b"\x1f\x8b\r\n--not-a-boundary\x00")]
    assert fake_ember.pipe == ["STARTPRINTDATALOAD", "PROCESSPRINTDATA"]


# ---------------------------------------------------------------------------------
# USB (pyusb backend)

EMBER_VID, EMBER_PID = 0x2A83, 0x0901


class _DeviceDescriptor:
    def __init__(self, **fields):
        self.__dict__.update(fields)


class FakeUsbBackend(usb.backend.IBackend):
    """Enumerates USB devices given as dicts; answers GET_DESCRIPTOR(STRING) control
    transfers with real USB string descriptors (UTF-16LE, langid 0x0409)."""

    def __init__(self, devices):
        super().__init__()
        self.devices = devices

    def enumerate_devices(self):
        yield from range(len(self.devices))

    def get_device_descriptor(self, dev):
        d = self.devices[dev]
        return _DeviceDescriptor(
            bLength=18, bDescriptorType=1, bcdUSB=0x0200, bDeviceClass=d.get("class", 2),
            bDeviceSubClass=0, bDeviceProtocol=0, bMaxPacketSize0=64, idVendor=d["vid"], idProduct=d["pid"],
            bcdDevice=0x0316, iManufacturer=1, iProduct=2, iSerialNumber=3, bNumConfigurations=1,
            address=d.get("address", 5), bus=d.get("bus", 1), port_number=d.get("port", 2),
            port_numbers=tuple(d.get("ports", (2,))), speed=3)

    def open_device(self, dev):
        if self.devices[dev].get("denied"):
            raise usb.core.USBError("Access denied (insufficient permissions)", errno=13)
        return dev

    def close_device(self, dev_handle):
        pass

    def ctrl_transfer(self, dev_handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        descriptor_type, index = wValue >> 8, wValue & 0xFF
        if bmRequestType != 0x80 or bRequest != 6 or descriptor_type != 3:
            raise usb.core.USBError("Pipe error", errno=32)
        if index == 0:
            payload = bytes([4, 3, 0x09, 0x04])
        else:
            text = self.devices[dev_handle]["strings"][index - 1]
            encoded = text.encode("utf-16-le")
            payload = bytes([2 + len(encoded), 3]) + encoded
        count = min(len(data), len(payload))
        data[:count] = array.array("B", payload[:count])
        return count


def ember_device(**extra) -> dict:
    device = {"vid": EMBER_VID, "pid": EMBER_PID, "strings": ["Autodesk", "Ember", "EMB1234567"]}
    device.update(extra)
    return device


def test_fake_backend_is_found_by_real_pyusb():
    import usb.core
    import usb.util

    backend = FakeUsbBackend([{"vid": 0x1D6B, "pid": 2, "strings": ["Linux", "hub", "0"]}, ember_device()])
    found = list(usb.core.find(find_all=True, idVendor=EMBER_VID, idProduct=EMBER_PID, backend=backend))
    assert len(found) == 1
    assert usb.util.get_string(found[0], found[0].iSerialNumber) == "EMB1234567"
