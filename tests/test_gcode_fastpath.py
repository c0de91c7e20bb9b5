"""The fast paths of the G-code engine give what the general code gives.

``advance`` reads absolute-positioning G-code with shortcuts for the common move shapes (with
and without timing); on the same random G-code it must end in the same state, statistics and
learned settings as the general interpreter. Merge's rebuild keeps the state after its rewritten
lines as it goes; it must equal reading those lines back. Text-only layers are split into lines
only on demand and must still give the same text.
"""

from __future__ import annotations

import random

import pytest

from test_gcode_support import pair

from layercode.errors import LayerCodeError
from layercode.gcode import open_gcode, read_layers
from layercode.gcode.thicken import Thicken
from layercode.gcode.reader import Layer, TextLayer
from layercode.gcode.state import ChunkStats, Learned, State, _advance_full, advance, fmt

OTHER = ["G92 E0", "G92 E1.5", "G92", "G90", "M82", "M83", "G10", "G11", "M106 S128", "M107", "M104 S200",
         "M109 R210", "M140 S60", "M204 S500", "M205 X10", ";TYPE:FILL", ";TIME_ELAPSED:12.5", ";Z:0.3", "T0",
         "G28", "G28 X", "G1", "G21", ";MESH:part.stl", "G4 P10"]


def _number(rng, digits=3):
    return fmt(rng.choice([0.0, 1.5, 10.0, 20.0, rng.uniform(-5.0, 60.0)]), digits)


def _move(rng):
    """A move in one of Cura's shapes, or with words in any order (numbers written canonically)."""
    code = rng.choice(["G0", "G1", "G1", "G1"])
    shape = rng.choice(["XYE", "XYE", "FXYE", "FXY", "XY", "FE", "Z", "FXYZ", "any"])
    letters = rng.sample("FXYZEE", rng.randint(0, 5)) if shape == "any" else list(shape)
    words = [code] + [f"{a}{_number(rng, 5 if a == 'E' else 3)}" for a in letters]
    return " ".join(words) + (" ;note" if rng.random() < 0.03 else "")


def _chunk(rng, n):
    return [(_move(rng) if rng.random() < 0.85 else rng.choice(OTHER)) + "\n" for _ in range(n)]


def _slots(obj, names):
    return {name: getattr(obj, name) for name in names}


@pytest.mark.parametrize("seed", range(4))
def test_fast_interpreters_match_the_general_one(seed):
    rng = random.Random(seed)
    for _ in range(400):
        lines = _chunk(rng, rng.randint(1, 40))
        if rng.random() < 0.1:
            lines.insert(rng.randrange(len(lines) + 1), "G91\n")
        absolute_e, retracted = rng.random() < 0.7, rng.choice([0.0, 0.0, 0.8])
        for timing in (False, True):
            results = []
            for run in (advance, _general):
                st = State()
                st.absolute_e, st.retracted = absolute_e, retracted
                learned = Learned()
                stats = run(lines, st, learned, timing)
                results.append((_slots(st, State.__slots__), _slots(learned, Learned.__slots__),
                                _slots(stats, ChunkStats.__slots__)))
            assert results[0] == results[1], (timing, lines)


def _general(lines, st, learned, timing):
    stats = ChunkStats()
    _advance_full(lines, st, learned, timing, stats)
    return stats


def _thicken_lines(rng, n):
    lines = [";LAYER:7\n"]
    for line in _chunk(rng, n):
        lines.append(line)
        if rng.random() < 0.05:
            lines.append(rng.choice(["G91\n", "G92.1 X0 E1\n", "G1 X5 Y5 E2 F900\n"]))
    return lines


@pytest.mark.parametrize("seed", range(3))
def test_merge_rebuild_keeps_the_state_of_its_output(seed):
    rng = random.Random(100 + seed)
    capped = 0
    for _ in range(400):
        lines = _thicken_lines(rng, rng.randint(1, 30))
        start = State()
        start.absolute_e = rng.random() < 0.7
        start.retracted = rng.choice([0.0, 0.0, 0.8])
        start.e, start.f = rng.choice([0.0, 5.0]), rng.choice([0.0, 1500.0])
        layer = Layer(7, 7, 0.3, lines, None, None, -1, 0.0, None, 0.0, -1, -1)
        rebuild = Thicken(rng.choice([0.2, 0.15]), rng.choice([2, 3]), rng.choice([None, 12.0, 0.5]), 2.405,
                           len(lines))
        thick = rebuild(layer, start.copy())
        capped += thick.extra_seconds > 0
        expected = thick.start.copy()
        advance(thick.lines, expected)
        assert _slots(thick.end, State.__slots__) == _slots(expected, State.__slots__), lines
    assert capped > 0  # the flow cap was exercised


def test_text_layers_give_the_same_text():
    fine, _ = pair("shape:box-20", "absolute")
    parsed = [layer.lines for layer in open_gcode(fine).layers()]
    stream = open_gcode(fine, parse=False)
    texts = list(stream.layers())
    assert len(texts) == len(parsed)
    for lines, layer in zip(parsed[:-1], texts):
        assert isinstance(layer, TextLayer)
        marker, body = layer.marker_and_body()
        assert marker == lines[0] and marker + body == "".join(lines)
        assert layer.marker_and_body(5) == (lines[0], "".join(lines[1:5]))
        assert layer.lines == lines
    odd = TextLayer(0, ";LAYER:0\fx\nG1 X1\n")  # a form feed: splitlines() cuts there too
    assert odd.marker_and_body() == (";LAYER:0\f", "x\nG1 X1\n")


def test_a_malformed_number_is_a_clear_error():
    fine, _ = pair("shape:box-20", "absolute")
    text = fine.read_text()
    cut = text.index("\nG1 X", text.index(";LAYER:3\n")) + 1
    bad = text[:cut] + "G1 X10.5 Y2 E3.O\n" + text[cut:]
    with pytest.raises(LayerCodeError, match="malformed number in layer 3"):
        for _ in read_layers(bad.splitlines(True)).layers():
            pass
