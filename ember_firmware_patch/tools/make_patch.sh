#!/bin/sh
# Regenerate or verify ember-two-tray.patch against spark3dp/ember-firmware.
# Part of the LayerCode two-tray patch (GPL-2.0-or-later).  It never builds
# the firmware.
#
#   tools/make_patch.sh verify CHECKOUT
#       CHECKOUT: any git clone of ember-firmware holding commit $COMMIT.
#       Extracts C++/ at $COMMIT into a temporary folder, applies the patch
#       with git apply --unidiff-zero, and checks that every file the patch
#       creates equals our copy in src/ and that the patch removes nothing.
#
#   tools/make_patch.sh regenerate CHECKOUT
#       CHECKOUT: a work tree of ember-firmware at $COMMIT holding our small
#       insertions in upstream files.  Copies our own files from src/ into it,
#       writes the zero-context diff to ember-two-tray.patch, then verifies.
set -eu

COMMIT=3964eaf70273e8112f577c8f7dab4e98184e9d39
HERE=$(cd "$(dirname "$0")/.." && pwd)
PATCH="$HERE/ember-two-tray.patch"
SRC="$HERE/src"

die() { echo "make_patch.sh: $*" >&2; exit 1; }

[ $# -eq 2 ] || die "usage: make_patch.sh verify|regenerate CHECKOUT"
MODE=$1
CHECKOUT=$(cd "$2" && pwd) || die "no such folder: $2"
git -C "$CHECKOUT" cat-file -e "$COMMIT^{commit}" 2>/dev/null ||
    die "$CHECKOUT does not hold upstream commit $COMMIT"

our_files() { (cd "$SRC" && find . -type f | sed 's|^\./||' | sort); }

verify() {
    [ -f "$PATCH" ] || die "missing $PATCH"
    if grep -n '^-' "$PATCH" | grep -v '^[0-9]*:--- ' >/dev/null; then
        die "the patch removes upstream lines"
    fi
    TMP=$(mktemp -d)
    trap 'rm -rf "$TMP"' EXIT
    git -C "$CHECKOUT" archive "$COMMIT" C++ | tar -x -C "$TMP"
    (cd "$TMP" && git apply --unidiff-zero --whitespace=nowarn --check "$PATCH" &&
                  git apply --unidiff-zero --whitespace=nowarn "$PATCH") ||
        die "the patch does not apply to $COMMIT"
    created=$(grep -A1 '^--- /dev/null' "$PATCH" | sed -n 's|^+++ b/||p' | sort)
    [ "$created" = "$(our_files)" ] ||
        die "files created by the patch differ from the list in src/"
    for f in $created; do
        cmp -s "$TMP/$f" "$SRC/$f" || die "$f in the patch differs from src/$f"
    done
    echo "ok: patch applies to $COMMIT, removes nothing," \
         "$(echo "$created" | wc -l) new files match src/"
}

regenerate() {
    [ "$(git -C "$CHECKOUT" rev-parse HEAD)" = "$COMMIT" ] ||
        die "$CHECKOUT is not checked out at $COMMIT"
    for f in $(our_files); do
        mkdir -p "$CHECKOUT/$(dirname "$f")"
        cp "$SRC/$f" "$CHECKOUT/$f"
    done
    ATTR=$(mktemp)
    echo '* diff=nofunc' > "$ATTR"
    # intent-to-add makes the new files show in the diff; undone right after
    (cd "$CHECKOUT" && git add -N $(our_files))
    (cd "$CHECKOUT" && git -c core.attributesFile="$ATTR" \
        -c 'diff.nofunc.xfuncname=^x\bnever\b$' \
        diff -U0 --no-color --no-ext-diff "$COMMIT" -- C++) > "$PATCH.tmp" ||
        { rm -f "$PATCH.tmp" "$ATTR"; die "git diff failed"; }
    (cd "$CHECKOUT" && git rm -q --cached -- $(our_files))
    rm -f "$ATTR"
    mv "$PATCH.tmp" "$PATCH"
    echo "wrote $PATCH"
    verify
}

case "$MODE" in
    verify) verify ;;
    regenerate) regenerate ;;
    *) die "unknown mode $MODE" ;;
esac
