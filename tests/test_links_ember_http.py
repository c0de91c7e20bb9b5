"""Ember HTTP link against FakeEmber (smith-server's routes and JSON) on 127.0.0.1."""

from __future__ import annotations

import socket
import time

import pytest

from layercode.errors import LayerCodeError
from layercode.links.ember import FallbackLink, open_link
from layercode.links.ember_http import (
    EmberHTTP, EmberRefused, EmberUnreachable, encode_multipart, start_print, swap_tray,
    wait_until_loaded,
)
from test_links_fakes import FakeEmber, fake_ember, printer_status  # noqa: F401  (fixture)


def job_file(tmp_path, name="layercode_job.tar.gz", size=300_000):
    path = tmp_path / name
    # bytes that look like multipart framing must survive the upload unchanged
    chunk = b"\x1f\x8b\x08\x00\r\n--\r\n\r\n--layercode-\x00\xff"
    path.write_bytes((chunk * (size // len(chunk) + 1))[:size])
    return path


def client(fake, **kwargs):
    return EmberHTTP(fake.host, **{"timeout": 3.0, "retry_delay": 0.05, **kwargs})


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_status_parses_printer_status_keys(fake_ember):
    status = client(fake_ember).status()
    assert status.state == "Home" and status.layer == 0 and status.error_code == 0
    assert status.ui_sub_state == "NoPrintData" and status.can_load_print_data is True
    assert status.tray_index is None and not status.printing
    assert set(status.raw) == set(printer_status())
    path, content_type, headers = fake_ember.requests[-1]
    assert path == "/command" and content_type == "application/x-www-form-urlencoded"
    assert headers["Accept"] == "application/json"


def test_upload_sends_real_multipart_and_loads(fake_ember, tmp_path):
    job = job_file(tmp_path)
    link = client(fake_ember)
    assert link.upload(job) == "Print file loaded successfully"
    assert fake_ember.uploads == [(job.name, job.read_bytes())]
    assert fake_ember.pipe == ["STARTPRINTDATALOAD", "PROCESSPRINTDATA"]
    assert fake_ember.requests[-1][1].startswith("multipart/form-data; boundary=")
    status = wait_until_loaded(link, timeout_s=5, poll_s=0.02)
    assert status.ui_sub_state == "LoadedPrintData"


def test_upload_errors_are_clear(fake_ember, tmp_path):
    link = client(fake_ember)
    with pytest.raises(LayerCodeError, match=r"\.tar\.gz or \.zip"):
        link.upload(tmp_path / "job.tar")
    with pytest.raises(LayerCodeError, match="not found"):
        link.upload(tmp_path / "missing.tar.gz")
    fake_ember.status.update(state="PrintingLayer", ui_sub_state="NoUISubState", can_load_print_data=False,
                             layer=5, total_layers=100)
    with pytest.raises(LayerCodeError, match="Printer not ready to load print data") as info:
        link.upload(job_file(tmp_path))
    assert "PrintingLayer" in info.value.hint
    assert fake_ember.uploads == []


def test_start_status_and_swap_on_patched_firmware(tmp_path):
    with FakeEmber(tray_index=0, layers=4) as fake:
        link = client(fake)
        with pytest.raises(LayerCodeError, match="cannot start"):
            start_print(link, poll_s=0.01)
        link.upload(job_file(tmp_path))
        wait_until_loaded(link, timeout_s=5, poll_s=0.02)
        status = start_print(link, poll_s=0.01)
        assert status.printing and fake.pipe[-1] == "START"
        swapped = swap_tray(link, timeout_s=5, poll_s=0.01)
        assert fake.pipe[-1] == "SWAPTRAY" and swapped.tray_index == 1


def test_swap_refused_on_stock_firmware_or_when_idle(fake_ember):
    link = client(fake_ember)
    with pytest.raises(LayerCodeError, match="stock firmware"):
        swap_tray(link)
    fake_ember.status["tray_index"] = 0
    with pytest.raises(LayerCodeError, match="only acts during a print"):
        swap_tray(link)
    assert "SWAPTRAY" not in fake_ember.pipe


def test_command_errors_from_the_server(fake_ember):
    link = client(fake_ember)
    fake_ember.pipe_ok = False
    with pytest.raises(EmberRefused, match="HTTP 500.*Unable to send command") as info:
        link.send("pause")
    assert info.value.code == 500
    with pytest.raises(LayerCodeError, match="empty printer command"):
        link.command("  ")


def test_retries_only_what_is_safe_to_repeat(fake_ember):
    link = client(fake_ember, retries=2)
    fake_ember.fail_next = 2  # the server drops two connections without an answer
    assert link.status().state == "Home"  # a status read is repeated
    fake_ember.fail_next = 1
    with pytest.raises(LayerCodeError, match="may or may not have arrived"):
        link.send("SWAPTRAY")  # a command is not: it may have arrived
    assert fake_ember.pipe == []


def test_unreachable_printer_and_fallback_to_ssh():
    port = free_port()
    link = EmberHTTP(f"127.0.0.1:{port}", timeout=1.0, retries=1, retry_delay=0.01)
    started = time.monotonic()
    with pytest.raises(EmberUnreachable, match="no answer from the Ember") as info:
        link.status()
    assert time.monotonic() - started < 5 and "192.168.7.1" in info.value.hint

    class RecordingSSH:
        via, host = "ssh", "127.0.0.1"

        def __init__(self):
            self.sent = []

        def send(self, command):
            self.sent.append(command)

    notes = []
    ssh = RecordingSSH()
    fallback = FallbackLink(link, ssh, notes.append)
    fallback.send("START")  # refused connection: surely not delivered, so SSH may send it
    assert ssh.sent == ["START"] and fallback.via == "ssh" and "trying SSH" in notes[0]
    assert isinstance(open_link("127.0.0.1", "auto"), FallbackLink)
    with pytest.raises(LayerCodeError, match="unknown link"):
        open_link("127.0.0.1", "usb")


def test_not_json_answer_is_clear():
    import http.server
    import threading

    class Plain(http.server.BaseHTTPRequestHandler):
        def do_POST(self):
            self.send_response(200)
            self.end_headers()
            self.wfile.write(b"<html>router login</html>")

        def log_message(self, *args):
            pass

    server = http.server.HTTPServer(("127.0.0.1", 0), Plain)
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()
    try:
        with pytest.raises(LayerCodeError, match="not JSON"):
            EmberHTTP(f"127.0.0.1:{server.server_address[1]}", timeout=2).status()
    finally:
        server.shutdown()
        server.server_close()


def test_encode_multipart_refuses_boundary_in_data():
    body, content_type = encode_multipart("print_file", "a.zip", b"PK\x03\x04", boundary="b0")
    assert content_type == "multipart/form-data; boundary=b0"
    assert body.startswith(b'--b0\r\nContent-Disposition: form-data; name="print_file"; filename="a.zip"\r\n')
    assert body.endswith(b"PK\x03\x04\r\n--b0--\r\n")
    with pytest.raises(ValueError):
        encode_multipart("print_file", "a.zip", b"xx--b0xx", boundary="--b0")


def test_http_error_from_something_else_is_clear(fake_ember):
    link = client(fake_ember)
    with pytest.raises(LayerCodeError, match="HTTP 404.*not like an Ember"):
        link._request("/nothing", b"", "text/plain", idempotent=True)
