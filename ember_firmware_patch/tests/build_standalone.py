"""Compile the patch's TrayPlanner with its unit tests, without the Ember tree.

Used by /work/main/tests/test_firmware_*.py.  Part of the LayerCode two-tray patch
(GPL-2.0-or-later).
"""

from pathlib import Path
import shutil
import subprocess

PATCH_DIR = Path(__file__).resolve().parents[1]
SRC = PATCH_DIR / "src" / "C++"
SOURCES = [SRC / "TrayPlanner.cpp", PATCH_DIR / "tests" / "tray_planner_test.cpp"]
INCLUDES = [PATCH_DIR / "tests" / "shim", SRC / "include"]


def compiler() -> str | None:
    return shutil.which("g++")


def build(out_dir: Path) -> Path:
    """Compile into out_dir and return the path of the test binary."""
    exe = Path(out_dir) / "tray_planner_test"
    cmd = [compiler() or "g++", "-std=c++11", "-Wall", "-Wextra", "-Werror", "-O1"]
    cmd += [f"-I{p}" for p in INCLUDES] + [str(s) for s in SOURCES] + ["-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def trace(exe: Path, schedule: str, *options: str) -> str:
    """Run the trace writer and return the trace text."""
    res = subprocess.run([str(exe), "--trace", schedule, *options], check=True,
                         capture_output=True, text=True)
    return res.stdout
