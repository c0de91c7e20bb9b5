"""`layercode ember find|upload|start|status|swap` end to end (subprocess) against
FakeEmber on 127.0.0.1, and the SSH fallback with the fake ssh on PATH."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from test_links_ember_ssh import fake_printer  # noqa: F401  (fixture)
from test_links_fakes import FakeEmber, fake_ember  # noqa: F401  (fixture)

ROOT = Path(__file__).resolve().parents[1]


def ember(*args, env=None):
    return subprocess.run([sys.executable, "-m", "layercode", "ember", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60, env=env)


def closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(autouse=True)
def _needs_link_commands():
    done = ember("--help")
    if "swap" not in done.stdout:
        pytest.skip("layercode ember does not register the link commands (commands/ember.py absent)")


def test_status_text_and_json(fake_ember):
    done = ember("status", "--host", fake_ember.host, "--via", "http")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "Home / NoPrintData"
    done = ember("status", "--host", fake_ember.host, "--json")
    assert json.loads(done.stdout) == fake_ember.read_status()


def test_upload_start_and_watch(tmp_path):
    job = tmp_path / "part.tar.gz"
    job.write_bytes(b"\x1f\x8b" + os.urandom(50_000))
    with FakeEmber(tray_index=0, layers=3) as fake:
        done = ember("upload", str(job), "--host", fake.host, "--start", "--poll", "0.02")
        assert done.returncode == 0, done.stderr
        assert fake.uploads == [("part.tar.gz", job.read_bytes())]
        assert fake.pipe == ["STARTPRINTDATALOAD", "PROCESSPRINTDATA", "START"]
        assert "loaded: Home / LoadedPrintData" in done.stdout and "printing:" in done.stdout
        done = ember("swap", "--host", fake.host, "--wait", "5", "--poll", "0.02")
        assert done.returncode == 0, done.stderr
        assert fake.pipe[-1] == "SWAPTRAY" and "tray 1" in done.stdout
        fake.status.update(state="PrintingLayer", layer=0, total_layers=3)  # each status read: one layer on
        done = ember("status", "--host", fake.host, "--watch", "0.01")
        assert done.returncode == 0
        lines = done.stdout.splitlines()
        assert lines[0].startswith("PrintingLayer / NoUISubState, layer 1 of 3")
        assert len(lines) == 3 and lines[-1].startswith("Home / PrintCompleted, layer 3 of 3")


def test_errors_are_messages_not_tracebacks(fake_ember, tmp_path):
    done = ember("swap", "--host", fake_ember.host)
    assert done.returncode == 2 and "stock firmware" in done.stderr and "hint:" in done.stderr
    done = ember("start", "--host", fake_ember.host)
    assert done.returncode == 2 and "cannot start now" in done.stderr
    done = ember("upload", str(tmp_path / "x.stl"), "--host", fake_ember.host)
    assert done.returncode == 2 and ".tar.gz or .zip" in done.stderr
    for done in (ember("swap"), ember("start"), ember("upload", "x.zip")):
        assert "Traceback" not in done.stderr


def test_find_reports_http_and_missing_printer(fake_ember):
    done = ember("find", "--host", fake_ember.host)
    assert done.returncode == 0, done.stderr
    assert f"HTTP at {fake_ember.host}: smith-server answers, firmware 3.2" in done.stdout
    done = ember("find", "--host", f"127.0.0.1:{closed_port()}", "--timeout", "2")
    assert done.returncode == 2 and "no Ember found" in done.stderr and "hint:" in done.stderr


def test_auto_falls_back_to_ssh(fake_printer):
    env = dict(os.environ)  # the fixture put the fake ssh on PATH
    done = ember("status", "--host", f"127.0.0.1:{closed_port()}", "--timeout", "2", env=env)
    assert done.returncode == 0, done.stderr
    assert "trying SSH" in done.stderr and done.stdout.strip() == "Home / NoPrintData"
    done = ember("status", "--via", "http", "--host", f"127.0.0.1:{closed_port()}", "--timeout", "2", env=env)
    assert done.returncode == 2 and "no answer from the Ember" in done.stderr
