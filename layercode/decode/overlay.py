"""A picture of what the decoder saw: regions, the chosen paths and the bits, on the photo."""

from __future__ import annotations

import cv2
import numpy as np

from layercode.decode.result import DecodeResult


def draw_overlay(rgb: np.ndarray, result: DecodeResult, max_paths: int = 12) -> np.ndarray:
    """RGB uint8 image: ``rgb`` with the regions tinted (one colour each), the boundary pieces
    of up to ``max_paths`` voting paths drawn as a polyline, and the verdict written on top.

    Needs a result from ``decode_image(..., keep_detail=True)``; a result of the profile
    reader instead carries ``detail["profile_lines"]`` (photo-px polylines between the two
    markers of strings that read the voted bits), drawn the same way. Without detail only
    the verdict is written.
    """
    out = np.ascontiguousarray(rgb[..., :3]).copy()
    detail = result.detail or {}
    reg = detail.get("regions")
    if reg is not None:
        scale = detail["scale"]
        x0, y0, x1, y1 = detail["box"]
        h, w = y1 - y0, x1 - x0
        rng = np.random.default_rng(7)
        colours = rng.integers(40, 255, (reg.count + 1, 3)).astype(np.uint8)
        ids = cv2.resize(reg.ids.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST).astype(np.int64)
        tint = colours[ids]
        inside = ids > 0
        crop = out[y0:y1, x0:x1]
        crop[inside] = (0.55 * crop[inside] + 0.45 * tint[inside]).astype(np.uint8)
        bnd = detail.get("boundary")
        centres = None
        if bnd is not None and len(bnd.segment):
            count = np.bincount(bnd.segment, minlength=bnd.segments).astype(np.float64)
            cy = np.bincount(bnd.segment, bnd.p[:, 0] + 0.5, bnd.segments) / np.maximum(count, 1)
            cx = np.bincount(bnd.segment, bnd.p[:, 1] + 0.5, bnd.segments) / np.maximum(count, 1)
            centres = np.stack([cx / scale + x0, cy / scale + y0], 1)
        thick = max(2, int(round(2 / max(scale, 1e-3) / 2)))
        for i, path in enumerate((detail.get("paths") or [])[:max_paths]):
            if centres is None:
                break
            pts = np.array([centres[c // 2] for c in path.crossings], np.int32).reshape(-1, 1, 2)
            colour = (255, 255, 0) if i == 0 else (0, 255, 255)
            cv2.polylines(out, [pts], False, (0, 0, 0), thick + 2, cv2.LINE_AA)
            cv2.polylines(out, [pts], False, colour, thick, cv2.LINE_AA)
            for k, p in enumerate(pts[:, 0]):
                cv2.circle(out, tuple(int(v) for v in p), thick + 1, (255, 0, 0) if k in (0, len(pts) - 1) else colour, -1)
    lines = detail.get("profile_lines") or []
    thick = max(2, out.shape[1] // 700)
    for i, line in enumerate(lines[:max_paths]):
        pts = np.asarray(line, np.float32).round().astype(np.int32).reshape(-1, 1, 2)
        colour = (255, 255, 0) if i == 0 else (0, 255, 255)
        cv2.polylines(out, [pts], False, (0, 0, 0), thick + 2, cv2.LINE_AA)
        cv2.polylines(out, [pts], False, colour, thick, cv2.LINE_AA)
        for p in (pts[0, 0], pts[-1, 0]):  # the two markers
            cv2.circle(out, (int(p[0]), int(p[1])), thick + 2, (255, 0, 0), -1)
    if result.found:
        text = f"id {result.id}  bits {result.bits}  check {result.check}  conf {result.confidence:.2f}"
    else:
        text = f"no tag: {result.reason}"[:120]
    size = max(0.4, out.shape[1] / 1600)
    cv2.putText(out, text, (10, int(30 * size) + 5), cv2.FONT_HERSHEY_SIMPLEX, size, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(out, text, (10, int(30 * size) + 5), cv2.FONT_HERSHEY_SIMPLEX, size, (255, 255, 255), 1, cv2.LINE_AA)
    return out
