"""`layercode ember inspect`: check a job the way the firmware will, safely (standard library only).

Reading is safe against hostile archives: members are read into memory one at a time with
size limits, only flat regular files are accepted (no paths, links or devices), and nothing is
extracted to disk.
"""

from __future__ import annotations

import json
import os
import re
import struct
import tarfile
import zipfile
from dataclasses import dataclass, field

from layercode.ember import schedule
from layercode.ember.settings import IMAGE_HEIGHT, IMAGE_WIDTH, MAX_LAYER_UM, MIN_LAYER_UM, known_settings, setting_type_ok, type_name
from layercode.errors import LayerCodeError

MAX_MEMBER_BYTES = 16 * 1024 * 1024
MAX_MEMBERS = 20000
MAX_TOTAL_BYTES = 4 * 1024 * 1024 * 1024
SLICE_NAME = re.compile(r"slice_(\d+)\.png\Z")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass
class JobReport:
    layers: int = 0
    layer_um: int = 0
    trays: list[int] = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    swaps: int = 0
    swap_seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.errors


def _check_job_file(path) -> None:
    hint = "build one with `layercode ember build`"
    if not os.path.exists(path):
        raise LayerCodeError(f"no such job file: {path}", "check the path")
    if os.path.isdir(path):
        raise LayerCodeError(f"{path} is a folder, not a print job (.tar.gz or .zip)", hint)
    if os.path.getsize(path) == 0:
        raise LayerCodeError(f"{path} is not a readable print job: the file is empty", hint)


def _members(path):
    """Yield (name, bytes) of each regular member, refusing unsafe or oversized ones."""
    _check_job_file(path)
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as archive:
                infos = archive.infolist()
                if len(infos) > MAX_MEMBERS:
                    raise LayerCodeError(f"{path} has {len(infos)} members; a job has at most {MAX_MEMBERS}")
                for info in infos:
                    if info.is_dir():
                        continue
                    _check_name(info.filename)
                    _check_size(info.filename, info.file_size)
                    with archive.open(info) as handle:
                        yield info.filename, _read_limited(handle, info.filename)
            return
        with tarfile.open(path, "r:*") as archive:
            count = 0
            for info in archive:
                count += 1
                if count > MAX_MEMBERS:
                    raise LayerCodeError(f"{path} has more than {MAX_MEMBERS} members")
                if info.isdir():
                    continue
                if not info.isreg():
                    raise LayerCodeError(f"job member {info.name!r} is a link or device, not a file",
                                         "a print job holds only plain files")
                _check_name(info.name)
                _check_size(info.name, info.size)
                handle = archive.extractfile(info)
                yield info.name, _read_limited(handle, info.name)
    except (tarfile.TarError, zipfile.BadZipFile, EOFError, OSError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise LayerCodeError(f"no such job file: {path}") from None
        reason = str(exc).splitlines()[0].rstrip(":") if str(exc) else type(exc).__name__
        if isinstance(exc, tarfile.ReadError) and "could not be opened" in reason:
            reason = "neither a gzip/bzip2/xz-compressed tar nor a zip archive"
        raise LayerCodeError(f"{path} is not a readable .tar.gz or .zip print job ({reason})",
                             "the file is damaged, truncated or of another type; "
                             "build one with `layercode ember build`") from None


def _check_name(name: str) -> None:
    clean = name[2:] if name.startswith("./") else name
    if clean.startswith("/") or ".." in clean.split("/") or "/" in clean.strip("/") or "\\" in clean:
        raise LayerCodeError(f"job member {name!r} has a path; Ember jobs are flat",
                             "a member name with folders or '..' could write outside the print folder")


def _check_size(name: str, size: int) -> None:
    if size > MAX_MEMBER_BYTES:
        raise LayerCodeError(f"job member {name!r} is {size} bytes, over the {MAX_MEMBER_BYTES}-byte limit")


def _read_limited(handle, name: str) -> bytes:
    data = handle.read(MAX_MEMBER_BYTES + 1)
    if len(data) > MAX_MEMBER_BYTES:
        raise LayerCodeError(f"job member {name!r} is over the {MAX_MEMBER_BYTES}-byte limit")
    return data


def png_header(data: bytes) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from a PNG's IHDR chunk."""
    if len(data) < 33 or data[:8] != PNG_SIGNATURE or data[12:16] != b"IHDR":
        raise ValueError("not a PNG file")
    width, height, depth, colour = struct.unpack(">IIBB", data[16:26])
    return width, height, depth, colour


def _check_settings(text: bytes, report: JobReport, patched: bool) -> None:
    try:
        doc = json.loads(text.decode("utf-8"))
        values = doc["Settings"]
        if not isinstance(values, dict):
            raise TypeError
    except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
        report.errors.append('printsettings is not JSON of the form {"Settings": {...}}')
        return
    known = known_settings(patched)
    for key, value in values.items():
        if key not in known:
            hint = " (a two-tray patch setting: stock firmware refuses it)" if key in known_settings(True) else ""
            report.errors.append(f"printsettings: unknown setting {key!r}{hint}")
        elif not setting_type_ok(known[key], value):
            report.errors.append(f"printsettings: {key} must be {type_name(known[key])}, not {type_name(value)} "
                                 f"({json.dumps(value)})")
    report.settings = values


def _check_csv(text: bytes, report: JobReport, patched: bool) -> dict[int, dict[str, str]]:
    lines = text.decode("utf-8", "replace").replace("\r\n", "\n").replace("\r", "\n").split("\n")
    header = [cell.strip() for cell in lines[0].split(",")]
    if not header or header[0] != "Layer":
        report.errors.append("layersettings.csv: the first column must be 'Layer'")
        return {}
    if len(set(header)) != len(header):
        report.errors.append("layersettings.csv: duplicate column names")
        return {}
    known = known_settings(patched)
    for name in header[1:]:
        if name not in known:
            report.warnings.append(f"layersettings.csv: column {name!r} is not a setting this firmware knows; ignored")
    rows: dict[int, dict[str, str]] = {}
    for number, line in enumerate(lines[1:], start=2):
        cells = [cell.strip() for cell in line.split(",")]
        if not cells[0]:
            continue
        try:
            layer = int(float(cells[0]))
        except ValueError:
            continue  # firmware: atoi gives 0, a comment row
        if layer < 1:
            continue
        if layer in rows:
            report.errors.append(f"layersettings.csv: layer {layer} appears twice (line {number})")
            continue
        row = dict(zip(header[1:], cells[1:]))
        for name, cell in row.items():
            if cell:
                try:
                    float(cell)
                except ValueError:
                    report.errors.append(f"layersettings.csv: line {number}, {name} = {cell!r} is not a number")
        rows[layer] = row
    return rows


def inspect_job(path, patched: bool = True) -> JobReport:
    """Check a job as the (patched, or with ``patched=False`` stock) firmware would."""
    report = JobReport()
    slices: dict[int, bytes] = {}
    files: dict[str, bytes] = {}
    for name, data in _members(path):
        name = name[2:] if name.startswith("./") else name
        if name.lower().endswith(".png"):
            match = SLICE_NAME.match(name)
            if not match:
                report.errors.append(f"{name}: every .png counts as a layer and must be named slice_<n>.png")
                continue
            slices[int(match.group(1))] = data
        else:
            files[name] = data
    numbers = sorted(slices)
    if not numbers:
        report.errors.append("the job holds no slice images")
    elif numbers != list(range(1, len(numbers) + 1)):
        missing = sorted(set(range(1, numbers[-1] + 1)) - set(numbers))
        report.errors.append(f"slice numbering is not contiguous from 1 (missing {missing[:5]}"
                             f"{'…' if len(missing) > 5 else ''}{', has slice_0' if 0 in slices else ''})")
    report.layers = len(numbers)
    for n in numbers:
        try:
            width, height, depth, colour = png_header(slices[n])
        except ValueError:
            report.errors.append(f"slice_{n}.png is not a PNG image")
            continue
        if (width, height) != (IMAGE_WIDTH, IMAGE_HEIGHT) or depth != 8 or colour != 0:
            report.errors.append(f"slice_{n}.png is {width}×{height}, {depth}-bit colour type {colour}; "
                                 f"the Ember projects {IMAGE_WIDTH}×{IMAGE_HEIGHT} 8-bit grey")
    if "printsettings" in files:
        _check_settings(files["printsettings"], report, patched)
    else:
        report.warnings.append("no printsettings: the printer's current settings will be used")
    report.layer_um = int(report.settings.get("LayerThicknessMicrons", 25)) if isinstance(
        report.settings.get("LayerThicknessMicrons", 25), int) else 25
    if not MIN_LAYER_UM <= report.layer_um <= MAX_LAYER_UM:
        report.errors.append(f"LayerThicknessMicrons = {report.layer_um} is outside {MIN_LAYER_UM}–{MAX_LAYER_UM} µm")
    rows = _check_csv(files["layersettings.csv"], report, patched) if "layersettings.csv" in files else {}
    trays = []
    default_tray = report.settings.get("TrayIndex", -1)
    current = 0
    for layer in range(1, report.layers + 1):
        cell = rows.get(layer, {}).get("TrayIndex", "")
        tray = int(float(cell)) if cell else default_tray
        if tray not in (-1, 0, 1):
            report.errors.append(f"layer {layer}: TrayIndex {tray} is not 0, 1 or -1")
            tray = current
        current = current if tray == -1 else tray
        trays.append(current)
    report.trays = trays
    if trays and trays[0] != 0:
        report.errors.append("layer 1 is on tray 1: the first layer must be on tray 0 (plain resin, at the home flag)")
    if any(trays) and not patched:
        report.warnings.append("stock firmware ignores TrayIndex: the whole part prints from one tray")
    if trays and report.ok:
        try:
            estimate = schedule.estimate_swaps(trays, report.layer_um, report.settings)
            report.swaps, report.swap_seconds = estimate.swaps, estimate.seconds
            if estimate.clamped_layers:
                report.warnings.append(f"{len(estimate.clamped_layers)} swaps lift less than TraySwapLiftMicrons "
                                       f"(Z headroom), from layer {estimate.clamped_layers[0]}")
        except LayerCodeError as exc:
            report.errors.append(exc.message)
    return report


def format_report(report: JobReport) -> str:
    lines = [f"{report.layers} layers of {report.layer_um} µm "
             f"({report.layers * report.layer_um / 1000:.2f} mm)"]
    if report.trays:
        lines.append("tray schedule (layers: tray):")
        for first, last, tray in schedule.runs(report.trays):
            lines.append(f"  {first:>5}–{last:<5} tray {tray} ({'NIR dye' if tray else 'plain'})")
        lines.append(f"swaps: {report.swaps}, estimated swap time {report.swap_seconds / 60:.1f} min")
    lines += [f"warning: {w}" for w in report.warnings]
    lines += [f"error: {e}" for e in report.errors]
    lines.append("job OK" if report.ok else f"job REFUSED ({len(report.errors)} problem(s))")
    return "\n".join(lines)
