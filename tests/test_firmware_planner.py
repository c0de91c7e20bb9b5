"""Ember two-tray patch: the TrayPlanner core compiled on its own with g++ and its
C++ unit tests run."""

from pathlib import Path
import subprocess
import sys

import pytest

PATCH = Path(__file__).resolve().parents[1] / "ember_firmware_patch"
sys.path.insert(0, str(PATCH / "tests"))
import build_standalone  # noqa: E402

pytestmark = pytest.mark.skipif(build_standalone.compiler() is None,
                                reason="g++ absent")


@pytest.fixture(scope="module")
def exe(tmp_path_factory):
    try:
        return build_standalone.build(tmp_path_factory.mktemp("trayplanner"))
    except subprocess.CalledProcessError as e:
        pytest.fail(f"compiling TrayPlanner failed:\n{e.stderr}")


def test_unit_tests_pass(exe):
    res = subprocess.run([str(exe), "--unit"], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    checks = int(res.stdout.split()[0])
    assert checks >= 100
    assert " 0 failures" in res.stdout


def test_bad_schedule_is_refused(exe):
    res = subprocess.run([str(exe), "--trace", "0120"], capture_output=True, text=True)
    assert res.returncode == 2
    assert "TrayIndex 2" in res.stderr


def test_usage_error(exe):
    res = subprocess.run([str(exe)], capture_output=True, text=True)
    assert res.returncode == 2 and "usage" in res.stderr
