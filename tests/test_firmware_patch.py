"""Ember two-tray patch: ember-two-tray.patch is a well-formed zero-context diff that
only adds lines, every file it creates equals our copy in src/, and (when an
upstream checkout is given in EMBER_UPSTREAM) it applies to the pinned commit."""

import os
from pathlib import Path
import re
import shutil
import subprocess

import pytest

PATCH_DIR = Path(__file__).resolve().parents[1] / "ember_firmware_patch"
PATCH = PATCH_DIR / "ember-two-tray.patch"
SRC = PATCH_DIR / "src"
HUNK = re.compile(r"^@@ -(\d+)(?:,(\d+))? \+(\d+)(?:,(\d+))? @@$")


def parse(text):
    """Return {path: {"new": bool, "hunks": [(old_start, old_n, new_start, [lines])]}}.
    Raises AssertionError on anything malformed."""
    files = {}
    lines = text.split("\n")
    assert lines[-1] == "", "patch must end with a newline"
    i = 0
    cur = None
    while i < len(lines) - 1:
        line = lines[i]
        if line.startswith("diff --git "):
            a, b = line[len("diff --git "):].split(" ")
            assert a.startswith("a/") and b.startswith("b/") and a[2:] == b[2:], line
            cur = {"new": False, "hunks": []}
            files[b[2:]] = cur
            i += 1
            while not lines[i].startswith("--- "):
                if lines[i].startswith("new file mode"):
                    cur["new"] = True
                assert lines[i].startswith(("index ", "new file mode")), lines[i]
                i += 1
            old, new = lines[i], lines[i + 1]
            assert old == ("--- /dev/null" if cur["new"] else f"--- {a}"), old
            assert new == f"+++ {b}", new
            i += 2
            continue
        m = HUNK.match(line)
        assert m and cur is not None, f"line {i + 1}: {line!r}"
        old_start, old_n, new_start, new_n = m.groups()
        old_n = 1 if old_n is None else int(old_n)
        new_n = 1 if new_n is None else int(new_n)
        assert old_n == 0, f"line {i + 1}: hunk removes or keeps upstream lines"
        body = lines[i + 1:i + 1 + new_n]
        assert len(body) == new_n and all(l.startswith("+") for l in body), \
            f"line {i + 1}: hunk body is not {new_n} added lines"
        cur["hunks"].append((int(old_start), old_n, int(new_start), [l[1:] for l in body]))
        i += 1 + new_n
    return files


@pytest.fixture(scope="module")
def patch():
    return parse(PATCH.read_bytes().decode())


def test_patch_is_wellformed_and_only_adds(patch):
    assert len(patch) >= 20
    for path, f in patch.items():
        assert path.startswith("C++/"), path
        assert f["hunks"], path
        starts = [h[2] for h in f["hunks"]]
        assert starts == sorted(starts), path


def test_created_files_match_src(patch):
    created = {p for p, f in patch.items() if f["new"]}
    ours = {str(p.relative_to(SRC)) for p in SRC.rglob("*") if p.is_file()}
    assert created == ours
    for path in created:
        (hunk,) = patch[path]["hunks"]
        assert hunk[0] == 0 and hunk[2] == 1
        text = "\n".join(hunk[3]) + "\n"
        assert text == (SRC / path).read_bytes().decode(), f"{path} drifted from src/"
        assert "GNU General Public License" in text, f"{path} lacks the GPL notice"


def test_upstream_files_get_small_insertions(patch):
    modified = {p: f for p, f in patch.items() if not f["new"]}
    assert "C++/PrinterStateMachine.cpp" in modified and "C++/Motor.cpp" in modified
    for path, f in modified.items():
        for hunk in f["hunks"]:
            assert len(hunk[3]) <= 15, f"{path}: an insertion of {len(hunk[3])} lines"
    added = sum(len(h[3]) for f in modified.values() for h in f["hunks"])
    assert added < 160


def test_parser_rejects_removals():
    bad = ("diff --git a/C++/x.cpp b/C++/x.cpp\nindex 1..2 100644\n--- a/C++/x.cpp\n"
           "+++ b/C++/x.cpp\n@@ -3 +3 @@\n-old\n+new\n")
    with pytest.raises(AssertionError):
        parse(bad)


@pytest.mark.skipif(not os.environ.get("EMBER_UPSTREAM"),
                    reason="upstream checkout absent (set EMBER_UPSTREAM to a clone "
                           "of spark3dp/ember-firmware)")
def test_applies_to_upstream():
    assert shutil.which("git")
    res = subprocess.run([str(PATCH_DIR / "tools" / "make_patch.sh"), "verify",
                          os.environ["EMBER_UPSTREAM"]], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "ok: patch applies" in res.stdout
