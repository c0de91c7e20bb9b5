"""`layercode ember build`: a mesh and a layer plan -> an Ember print job (.tar.gz).

The job is flat: ``slice_1.png … slice_N.png`` (8-bit grey, 1280×800, 50 µm per pixel),
``printsettings`` (JSON ``{"Settings": {…}}`` with the firmware's strict typing) and
``layersettings.csv`` whose ``TrayIndex`` column gives each layer's tray (0 plain, 1 NIR dye).
"""

from __future__ import annotations

import io
import os
import json
import math
import tarfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from layercode.atomic import atomic_open
from layercode.ember import raster, schedule
from layercode.ember.settings import BUILD_MM, LAYER_THICKNESSES_UM, PATCH_PRINT_SETTINGS, STOCK_PRINT_SETTINGS
from layercode.errors import LayerCodeError


@dataclass(frozen=True)
class JobSummary:
    layers: int
    trays: list[int]
    swaps: int
    swap_seconds: float
    seconds: float  # wall time of the build


def ember_plan(height_mm: float, payload_id: int, fmt, layer_um: int, *, h=None, copies=None, M=2.0, N=4.0,
               axis="z"):
    """A plan whose boundaries land on the printing layers; the first (bottom) layer is on tray 0."""
    from layercode.plan import make_plan

    t = layer_um / 1000.0
    if h is not None:
        if not 0 < h < math.inf:
            raise LayerCodeError(f"h must be a positive number of mm (got {h})", f"e.g. --h {4 * t:g}")
        if abs(h / t - round(h / t)) > 1e-6:
            raise LayerCodeError(f"h = {h} mm is not a whole number of {layer_um} µm layers",
                                 f"try h = {max(1, round(h / t)) * t:.4g} mm")
        return make_plan(height_mm, payload_id, fmt, h=h, M=M, N=N, axis=axis, first_color="white")
    last = None
    for n in ([copies] if copies is not None else [3, 2, 1]):
        try:
            plan = make_plan(height_mm, payload_id, fmt, copies=n, M=M, N=N, axis=axis, first_color="white")
        except LayerCodeError as exc:
            last = exc
            continue
        h_grid = math.floor(plan.h_mm / t + 1e-9) * t
        if h_grid >= t:
            try:
                return make_plan(height_mm, payload_id, fmt, h=h_grid, M=M, N=N, axis=axis, first_color="white")
            except LayerCodeError as exc:
                last = exc
        else:
            last = LayerCodeError(f"{n} copies would need coding layers thinner than one {layer_um} µm layer",
                                  "use fewer copies or ID bits, a thinner --layer-um, or a taller part")
    raise last


def print_settings(layer_um: int, job_name: str, stock_firmware: bool, exposure: dict | None = None) -> dict:
    settings = {
        "JobName": job_name,
        "LayerThicknessMicrons": int(layer_um),
        "FirstExposureSec": float(STOCK_PRINT_SETTINGS["FirstExposureSec"]),
        "BurnInLayers": int(STOCK_PRINT_SETTINGS["BurnInLayers"]),
        "BurnInExposureSec": float(STOCK_PRINT_SETTINGS["BurnInExposureSec"]),
        "ModelExposureSec": float(STOCK_PRINT_SETTINGS["ModelExposureSec"]),
    }
    for key, value in (exposure or {}).items():
        settings[key] = float(value)
    if not stock_firmware:
        settings.update({k: v for k, v in PATCH_PRINT_SETTINGS.items() if k != "TrayIndex"})
    return settings


def layer_csv(trays: list[int]) -> str:
    return "Layer,TrayIndex\n" + "".join(f"{i},{tray}\n" for i, tray in enumerate(trays, start=1))


def _add(tar: tarfile.TarFile, name: str, data: bytes, mtime: float) -> None:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    info.mtime = int(mtime)
    info.mode = 0o644
    tar.addfile(info, io.BytesIO(data))


def build_job(mesh, plan, output, layer_um: int = 50, *, stock_firmware: bool = False, job_name: str = "layercode",
              mirror: bool = False, exposure: dict | None = None) -> JobSummary:
    """Slice ``mesh`` (already oriented: print axis +Z, bottom at z = 0) and write the job."""
    started = time.perf_counter()
    if layer_um not in LAYER_THICKNESSES_UM:
        raise LayerCodeError(f"layer thickness {layer_um} µm is not supported",
                             f"use one of {', '.join(map(str, LAYER_THICKNESSES_UM))} µm")
    bounds = mesh.bounds
    raster.check_fits(bounds, BUILD_MM)
    solid = raster.to_manifold(mesh)
    t = layer_um / 1000.0
    count = max(1, math.ceil(round((bounds[1][2] - bounds[0][2]) / t, 6)))
    trays = schedule.trays_from_plan(plan, layer_um, count)
    settings = print_settings(layer_um, job_name, stock_firmware, exposure)
    estimate = schedule.estimate_swaps(trays, layer_um, settings)
    centre = raster.placement_offset(bounds[:, :2])
    now = time.time()

    def layer_png(i: int) -> bytes:
        z = bounds[0][2] + (i + 0.5) * t
        return raster.encode_png(raster.slice_image(solid, z, centre, mirror))

    with atomic_open(output, "wb") as handle, ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        with tarfile.open(fileobj=handle, mode="w:gz", compresslevel=1) as tar:
            for i, png in enumerate(pool.map(layer_png, range(count))):
                _add(tar, f"slice_{i + 1}.png", png, now)
            _add(tar, "printsettings", (json.dumps({"Settings": settings}, indent=1) + "\n").encode(), now)
            _add(tar, "layersettings.csv", layer_csv(trays).encode(), now)
    return JobSummary(count, trays, estimate.swaps, estimate.seconds, time.perf_counter() - started)
