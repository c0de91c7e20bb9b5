"""Ember SSH/scp link: exact argv, and a fake `ssh`/`scp` on PATH that runs the remote
shell line with /bin/sh against a fake printer root (real FIFO command pipe)."""

from __future__ import annotations

import json
import os
import select
import stat
import sys
import threading
import time

import pytest

from layercode.errors import LayerCodeError
from layercode.links.ember_ssh import EmberSSH, command_line, scp_argv, ssh_argv
from test_links_fakes import printer_status

FAKE_SSH = r'''#!{python}
import json, os, re, subprocess, sys
root = os.environ["FAKE_EMBER_ROOT"]
with open(os.environ["FAKE_SSH_LOG"], "a") as log:
    log.write(json.dumps(sys.argv) + "\n")
if os.environ.get("FAKE_SSH_DOWN"):
    sys.stderr.write("ssh: connect to host 192.168.7.2 port 22: No route to host\n")
    sys.exit(255)
def local(text):  # absolute printer paths -> the fake root
    return re.sub(r"(?<![\w.])/(run|tmp|var)/", root + r"/\1/", text)
name = os.path.basename(sys.argv[0])
args = sys.argv[1:]
if name == "ssh":
    sys.exit(subprocess.run(["/bin/sh", "-c", local(args[-1])]).returncode)
source, target = args[-2], args[-1]
if os.environ.get("FAKE_SCP_NO_O") and "-O" in args:
    sys.stderr.write("scp: unknown option -- O\n")
    sys.exit(1)
with open(source, "rb") as src, open(local(target.split(":", 1)[1]), "wb") as dst:
    dst.write(src.read())
'''


@pytest.fixture
def fake_printer(tmp_path, monkeypatch):
    root = tmp_path / "printer"
    for folder in ("run", "tmp", "var/smith/download"):
        (root / folder).mkdir(parents=True)
    (root / "run" / "printer_status").write_text(json.dumps(printer_status()) + "\n")
    pipe = root / "tmp" / "CommandPipe"
    os.mkfifo(pipe)
    received = []
    stop = threading.Event()

    def read_pipe():  # smith holds the pipe open and reads lines from it
        fd = os.open(pipe, os.O_RDWR | os.O_NONBLOCK)
        buffer = b""
        while not stop.is_set():
            if select.select([fd], [], [], 0.05)[0]:
                buffer += os.read(fd, 4096)
                *lines, buffer = buffer.split(b"\n")
                received.extend(line.decode().strip() for line in lines)
        os.close(fd)

    reader = threading.Thread(target=read_pipe, daemon=True)
    reader.start()
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name in ("ssh", "scp"):
        script = bin_dir / name
        script.write_text(FAKE_SSH.replace("{python}", sys.executable))
        script.chmod(script.stat().st_mode | stat.S_IEXEC)
    log = tmp_path / "ssh.log"
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("FAKE_EMBER_ROOT", str(root))
    monkeypatch.setenv("FAKE_SSH_LOG", str(log))

    class Printer:
        pass

    printer = Printer()
    printer.root, printer.received, printer.log = root, received, log
    printer.calls = lambda: [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    yield printer
    stop.set()
    reader.join(2)


def test_argv_is_exact():
    opts = ["-o", "BatchMode=yes", "-o", "ConnectTimeout=7", "-o", "StrictHostKeyChecking=accept-new",
            "-o", "ServerAliveInterval=5", "-o", "ServerAliveCountMax=2"]
    assert ssh_argv("root@192.168.7.2", "cat /run/printer_status", 7) == [
        "ssh", *opts, "root@192.168.7.2", "cat /run/printer_status"]
    assert ssh_argv("root@h", "true", 7, port=2222) == ["ssh", *opts, "-p", "2222", "root@h", "true"]
    assert scp_argv("/tmp/j.tar.gz", "root@192.168.7.2", "/var/smith/download/j.tar.gz", 7) == [
        "scp", "-O", *opts, "--", "/tmp/j.tar.gz", "root@192.168.7.2:/var/smith/download/j.tar.gz"]
    assert command_line("SWAPTRAY").endswith("echo SWAPTRAY > /tmp/CommandPipe")
    with pytest.raises(LayerCodeError, match="not a printer command"):
        command_line("START; reboot")


def test_status_and_command_through_fake_ssh(fake_printer):
    link = EmberSSH("192.168.7.2", timeout=5)
    status = link.status()
    assert status.state == "Home" and status.can_load_print_data
    link.send("swaptray")
    calls = fake_printer.calls()
    assert calls[0][1:] == ssh_argv("root@192.168.7.2", "cat /run/printer_status", 5)[1:]
    assert calls[1][-1] == command_line("SWAPTRAY")
    deadline = time.monotonic() + 5
    while not fake_printer.received and time.monotonic() < deadline:
        time.sleep(0.01)
    assert fake_printer.received == ["SWAPTRAY"]


def test_upload_like_smith_server(fake_printer, tmp_path, monkeypatch):
    old = fake_printer.root / "var/smith/download/old_job.zip"
    old.write_bytes(b"old")
    job = tmp_path / "layercode_job.tar.gz"
    job.write_bytes(b"\x1f\x8b" + bytes(range(256)) * 10)
    monkeypatch.setenv("FAKE_SCP_NO_O", "1")  # an scp without -O: retried without it
    message = EmberSSH("192.168.7.2", timeout=5).upload(job)
    assert message == "copied to root@192.168.7.2:/var/smith/download/layercode_job.tar.gz"
    assert not old.exists()
    assert (fake_printer.root / "var/smith/download" / job.name).read_bytes() == job.read_bytes()
    scp_calls = [c for c in fake_printer.calls() if os.path.basename(c[0]) == "scp"]
    assert [("-O" in c) for c in scp_calls] == [True, False]
    deadline = time.monotonic() + 5
    while len(fake_printer.received) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert fake_printer.received == ["STARTPRINTDATALOAD", "PROCESSPRINTDATA"]


def test_ssh_errors_are_clear(fake_printer, tmp_path, monkeypatch):
    link = EmberSSH("192.168.7.2", timeout=5)
    (fake_printer.root / "run" / "printer_status").write_text(json.dumps(printer_status(can_load_print_data=False)))
    job = tmp_path / "j.tar.gz"
    job.write_bytes(b"x")
    with pytest.raises(LayerCodeError, match="not ready"):
        link.upload(job)
    bad = tmp_path / "my job.tar.gz"
    bad.write_bytes(b"x")
    with pytest.raises(LayerCodeError, match="unsafe"):
        link.upload(bad)
    os.unlink(fake_printer.root / "tmp" / "CommandPipe")
    with pytest.raises(LayerCodeError, match="smith is not running"):
        link.send("START")
    monkeypatch.setenv("FAKE_SSH_DOWN", "1")
    with pytest.raises(LayerCodeError, match="cannot reach root@192.168.7.2 over SSH.*No route") as info:
        link.status()
    assert "ssh-keygen -R 192.168.7.2" in info.value.hint
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    with pytest.raises(LayerCodeError, match="not installed"):
        link.status()
