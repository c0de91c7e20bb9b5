import json
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from layercode import codec
from layercode.errors import LayerCodeError
from layercode.payload import PayloadFormat, decode_payload
from layercode.plan import LayerPlan, Printing, make_plan

ROOT = Path(__file__).resolve().parents[1]


def units_between_markers(plan):
    """Split the plan into copies at marker layers and decode each like a reader would."""
    copies, current = [], []
    for layer in plan.layers:
        current.append(layer.thickness / plan.h_mm)
        if layer.role == "marker" and len(current) > 1:
            copies.append(current)
            current = [current[-1]]
    return copies


@settings(max_examples=60, deadline=None)
@given(
    st.integers(min_value=1, max_value=(1 << 24) - 1),
    st.floats(min_value=30, max_value=200),
    st.integers(min_value=1, max_value=4),
)
def test_plan_copies_decode_back(value, height, copies):
    fmt = PayloadFormat(bits=24, check="crc8")
    plan = make_plan(height, value, fmt, copies=copies)
    assert plan.copies == copies
    found = units_between_markers(plan)
    assert len(found) == copies
    for units in found:
        bits = codec.decode_units(units, plan.M, plan.N)
        assert decode_payload(bits, fmt).id == value
    assert plan.layers[0].start == 0 and abs(plan.layers[-1].end - height) < 1e-6
    colors = [layer.color for layer in plan.layers]
    assert all(a != b for a, b in zip(colors, colors[1:]))


@given(st.floats(min_value=20, max_value=300), st.floats(min_value=0.1, max_value=1.0))
def test_plan_with_h_fills_the_height(height, h):
    try:
        plan = make_plan(height, 77, PayloadFormat(bits=12, check="crc4"), h=h)
    except LayerCodeError as exc:
        assert "short" in exc.message
        return
    per_copy = codec.copy_units(plan.code_bits) - plan.N
    # one more copy would not fit
    assert (plan.copies + 1) * per_copy + plan.N > height / h - 1e-6
    assert plan.layers[-1].units >= plan.N - 1e-6


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=1, max_value=4095), st.sampled_from([(0.1, 2, 0.2), (0.1, 3, 0.3), (0.05, 4, 0.2), (0.12, 2, 0.3)]))
def test_printing_grid(value, printing):
    h0, k, first = printing
    plan = make_plan(60.0, value, PayloadFormat(bits=12, check="crc4"), copies=1, printing=Printing(h0, k, first))
    for z in plan.boundaries():
        for step in (h0, h0 * k):
            n = (z - first) / step
            assert abs(n - round(n)) < 1e-6


def test_h_off_grid_refused():
    with pytest.raises(LayerCodeError, match="not a multiple"):
        make_plan(60.0, 5, PayloadFormat(bits=8), h=0.25, printing=Printing(0.1, 2, 0.2))


def test_too_short_names_shortfall_and_what_fits():
    with pytest.raises(LayerCodeError) as info:
        make_plan(5.0, 1234, PayloadFormat(bits=24), h=0.3)
    assert "short" in info.value.message
    assert "fits" in info.value.hint


def test_json_round_trip(tmp_path):
    plan = make_plan(40.0, 99, PayloadFormat(bits=16, check="crc8", ecc_symbols=2), copies=2,
                     printing=Printing(0.1, 2, 0.2))
    path = tmp_path / "plan.json"
    plan.save(path)
    again = LayerPlan.load(path)
    assert again == plan
    assert again.color_at(0.01) == "black"
    assert again.payload_format() == PayloadFormat(bits=16, check="crc8", ecc_symbols=2)


@pytest.mark.parametrize("text, message", [
    ("{", "not valid JSON"),
    ('{"format": "other"}', "not a LayerCode plan"),
    ('{"format": "layercode-plan", "version": 2}', "incomplete"),
    ('{"format": "layercode-plan", "version": 1}', "version 1 is not supported"),  # made before the CRCs' xorout
])
def test_bad_plan_files(tmp_path, text, message):
    path = tmp_path / "p.json"
    path.write_text(text)
    with pytest.raises(LayerCodeError, match=message):
        LayerPlan.load(path)


def test_tampered_plan_refused():
    data = make_plan(40.0, 9, PayloadFormat(bits=8), copies=1).to_dict()
    data["layers"][3]["color"] = data["layers"][2]["color"]
    with pytest.raises(LayerCodeError, match="alternating"):
        LayerPlan.from_dict(data)


def test_plan_modules_use_the_standard_library_only():
    code = (
        "import sys, layercode.codec, layercode.payload, layercode.plan;"
        "bad = [m for m in sys.modules if m.split('.')[0] in {'numpy','cv2','trimesh','scipy'}];"
        "print(bad); raise SystemExit(bool(bad))"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)
