"""Safe image reading: header checks first, then a full decode to uint8 RGB and alpha.

Every problem (missing, unreadable, truncated, too large, unsupported mode) becomes a
:class:`layercode.errors.LayerCodeError` that says what is wrong and what to do.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import numpy as np

from layercode.errors import LayerCodeError

MAX_PIXELS = 100_000_000
"""Largest image (width × height) read; larger ones are refused before decoding (pixel bombs)."""


@dataclass
class Photo:
    """A decoded photo: ``rgb`` (H×W×3 uint8), ``alpha`` (H×W float32 in [0, 1]) or None,
    ``grey`` True when the file had no colour channels, ``chroma_step`` the spacing (px) of
    the file's colour samples: 2 for a JPEG with subsampled chroma (4:2:0, 4:2:2), whose
    colours change only every other pixel while its lightness changes at every pixel;
    ``file_scale`` the photo's pixels per pixel of the file (< 1 for a JPEG decoded at a
    reduced size, :func:`read_photo`'s ``reduce``)."""

    rgb: np.ndarray
    alpha: np.ndarray | None
    grey: bool = False
    _rgba: np.ndarray | None = None
    chroma_step: int = 1
    file_scale: float = 1.0
    _shrunk: tuple | None = None  # (scale, array) of the last shrunk() call
    _kept: dict | None = None  # kept() values by key
    _halves: list | None = None  # the photo, then halved once, twice, … (halved())

    @property
    def rgba(self) -> np.ndarray:
        """H×W×4 uint8 (alpha 255 where there is none)."""
        if self._rgba is None:
            a = np.full(self.rgb.shape[:2], 255, np.uint8) if self.alpha is None else \
                np.clip(self.alpha * 255 + 0.5, 0, 255).astype(np.uint8)
            self._rgba = np.dstack([self.rgb, a])
        return self._rgba

    def with_rgb(self, rgb: np.ndarray) -> "Photo":
        """The same photo with other colour pixels of the same size (noise added, say), none
        of the looks kept for this one."""
        return Photo(rgb, self.alpha, self.grey, chroma_step=self.chroma_step)

    def shrunk(self, scale: float) -> np.ndarray:
        """The photo (RGBA where it has alpha, else RGB) resized by ``scale`` ≤ 1 by area
        averaging, kept for the next call with the same scale: both readers take their first
        look at the same size. Read-only for the caller."""
        if self._shrunk is None or self._shrunk[0] != scale:
            whole = self.rgb if self.alpha is None else self.rgba
            small = self.resized((0, 0, whole.shape[1], whole.shape[0]), scale)
            if small is not whole:
                small.flags.writeable = False
            self._shrunk = (scale, small)
        return self._shrunk[1]

    def resized(self, box, scale: float, upscale: str = "cubic") -> np.ndarray:
        """:func:`resize_by` of the photo's ``box`` (x0, y0, x1, y1 px; RGBA where it has
        alpha, else RGB), its halvings taken from the photo's (:meth:`halved`) where the box's
        corner falls on their pixels: the same 2×2 means. Read-only for the caller."""
        x0, y0, x1, y1 = box
        whole = self.rgb if self.alpha is None else self.rgba
        crop = whole if tuple(box) == (0, 0, whole.shape[1], whole.shape[0]) else whole[y0:y1, x0:x1]
        times = 0 if scale > 1 or abs(scale - 1.0) < 1e-6 else _halvings(crop.shape, scale)
        if times == 0 or x0 % (1 << times) or y0 % (1 << times):
            return resize_by(crop, scale, upscale)
        top, left = y0 >> times, x0 >> times
        halves = self.halved(times)[top:top + (crop.shape[0] >> times), left:left + (crop.shape[1] >> times)]
        return _area_to(halves, _size_by(crop.shape, scale))

    def halved(self, times: int) -> np.ndarray:
        """The photo (RGBA where it has alpha, else RGB) halved ``times`` times as
        :func:`resize_by` halves it, kept for the next call (read-only)."""
        if self._halves is None:
            self._halves = [self.rgb if self.alpha is None else self.rgba]
        while len(self._halves) <= times:
            half = _halve(self._halves[-1])
            half.flags.writeable = False
            self._halves.append(half)
        return self._halves[times]

    def kept(self, key, make):
        """``make()`` the first time ``key`` is asked for, then the same value again: what both
        readers find in their first look (the object's mask at the probe scale). Arrays in it
        are read-only."""
        if self._kept is None:
            self._kept = {}
        if key not in self._kept:
            value = make()
            for part in value if isinstance(value, tuple) else (value,):
                if isinstance(part, np.ndarray):
                    part.flags.writeable = False
            self._kept[key] = value
        return self._kept[key]


def _scale_to_uint8(array: np.ndarray) -> np.ndarray:
    if array.dtype == np.uint8:
        return array
    if array.dtype == np.uint16 or array.dtype.kind in "iu":
        top = 65535.0 if array.max(initial=0) > 255 else 255.0
        return np.clip(array.astype(np.float32) * (255.0 / top), 0, 255).round().astype(np.uint8)
    if array.dtype.kind == "f":
        top = 1.0 if np.nanmax(array, initial=0) <= 1.0 else 255.0
        return np.clip(np.nan_to_num(array) * (255.0 / top), 0, 255).round().astype(np.uint8)
    if array.dtype == np.bool_:
        return array.astype(np.uint8) * 255
    raise LayerCodeError(f"unsupported pixel type {array.dtype}")


def photo_from_array(image: np.ndarray, alpha: np.ndarray | None = None) -> Photo:
    """Normalise an array (H×W grey, H×W×3 RGB or H×W×4 RGBA; uint8, uint16 or float in [0, 1])."""
    image = np.asarray(image)
    if image.ndim not in (2, 3) or image.size == 0:
        raise LayerCodeError(f"an image must be H×W, H×W×3 or H×W×4 (got shape {image.shape})")
    if image.ndim == 3 and image.shape[2] not in (1, 2, 3, 4):
        raise LayerCodeError(f"an image must have 1–4 channels (got {image.shape[2]})")
    image = _scale_to_uint8(image)
    grey = image.ndim == 2 or image.shape[2] <= 2
    if image.ndim == 2:
        image = image[:, :, None]
    if image.shape[2] in (2, 4) and alpha is None:
        alpha = image[:, :, -1]
    colour = image[:, :, :3] if image.shape[2] >= 3 else np.repeat(image[:, :, :1], 3, axis=2)
    if alpha is not None:
        alpha = np.asarray(alpha)
        if alpha.shape != colour.shape[:2]:
            raise LayerCodeError(f"alpha shape {alpha.shape} does not match image {colour.shape[:2]}")
        alpha = _scale_to_uint8(alpha).astype(np.float32) / 255.0
        if alpha.min() >= 1.0:
            alpha = None
    photo = Photo(np.ascontiguousarray(colour), alpha, grey)
    if alpha is not None and image.shape[2] == 4:
        photo._rgba = np.ascontiguousarray(image)  # the file's own RGBA, no copy needed later
    return photo


REDUCTIONS = (1, 2, 4, 8)
"""The sizes a JPEG can be decoded at directly (1/1 … 1/8, by scaling its DCT blocks)."""


def read_photo(path: str | os.PathLike, max_pixels: int = MAX_PIXELS, reduce: int = 1) -> Photo:
    """Read an image file safely (any format Pillow reads; 8/16-bit, grey, palette, RGBA).

    The size is read from the header and checked against ``max_pixels`` before any pixel
    is decoded; truncated files are refused rather than read half-grey. ``reduce`` (one of
    :data:`REDUCTIONS`): a JPEG is decoded at 1/``reduce`` of its size, several times
    faster than whole (``file_scale`` says so); other formats are read whole.
    """
    if reduce not in REDUCTIONS:
        raise ValueError(f"reduce must be one of {REDUCTIONS} (got {reduce})")
    from PIL import Image, UnidentifiedImageError

    path = os.fspath(path)
    if not os.path.exists(path):
        raise LayerCodeError(f"{path}: no such file", "check the path")
    if os.path.isdir(path):
        raise LayerCodeError(f"{path} is a folder, not an image", "give image files, e.g. photos/*.png")
    if not os.access(path, os.R_OK):
        raise LayerCodeError(f"{path}: permission denied", "make the file readable")
    if os.path.getsize(path) == 0:
        raise LayerCodeError(f"{path} is empty (0 bytes)", "give a PNG or JPEG photo")
    saved = Image.MAX_IMAGE_PIXELS
    try:
        # Pillow's own bomb guard would stop at open() without the size; the header's size is
        # checked here instead, before any pixel is decoded.
        Image.MAX_IMAGE_PIXELS = None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                width, height = img.size
                if width * height > max_pixels:
                    raise LayerCodeError(
                        f"{path} is {width}×{height} = {width * height / 1e6:.0f} Mpx, over the "
                        f"{max_pixels / 1e6:.0f} Mpx limit (a decompression bomb?)",
                        "resize the photo; a few Mpx are enough to decode",
                    )
                if width == 0 or height == 0:
                    raise LayerCodeError(f"{path} has no pixels ({width}×{height})")
                chroma_step = _chroma_step(img)
                if reduce > 1 and img.format == "JPEG":
                    img.draft(img.mode, (max(1, width // reduce), max(1, height // reduce)))
                img.load()
                array = _pil_to_array(img)
                file_scale = array.shape[1] / width
                if file_scale < 1:  # (the chroma's blocks are scaled less: a colour sample per pixel)
                    chroma_step = 1
    except LayerCodeError:
        raise
    except UnidentifiedImageError:
        raise LayerCodeError(f"{path} is not an image file Pillow can read", "give a PNG or JPEG photo") from None
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise LayerCodeError(f"{path} is too large to read safely (a decompression bomb?)",
                             "resize the photo; a few Mpx are enough to decode") from None
    except (OSError, SyntaxError, ValueError, EOFError) as exc:
        raise LayerCodeError(f"{path} cannot be read: {exc}",
                             "the file is damaged or truncated; copy or export it again") from None
    finally:
        Image.MAX_IMAGE_PIXELS = saved
    photo = photo_from_array(array)
    photo.chroma_step = chroma_step
    photo.file_scale = file_scale
    return photo


def _chroma_step(img) -> int:
    """2 for a JPEG whose chroma is subsampled (4:2:0 or 4:2:2), else 1."""
    if getattr(img, "format", None) != "JPEG":
        return 1
    from PIL import JpegImagePlugin

    return 2 if JpegImagePlugin.get_sampling(img) in (1, 2) else 1


def _pil_to_array(img) -> np.ndarray:
    mode = img.mode
    if mode in ("1", "L", "LA", "RGB", "RGBA"):
        return np.asarray(img)
    if mode in ("I;16", "I;16B", "I;16L", "I;16N"):
        return np.asarray(img).astype(np.uint16)
    if mode in ("I", "F"):
        array = np.asarray(img)
        if mode == "I":
            array = array.astype(np.int64).clip(0, 65535).astype(np.uint16)
        return array
    if mode in ("P", "PA"):
        return np.asarray(img.convert("RGBA"))
    return np.asarray(img.convert("RGB"))


def resize_by(array: np.ndarray, scale: float, upscale: str = "cubic") -> np.ndarray:
    """``array`` (H×W or H×W×C) resized by ``scale``: down by area averaging, halved (2×2
    means) while the factor left is at most 1/2 and then by the rest; up by ``upscale``
    "cubic" or "linear" interpolation; the array itself when ``scale`` is 1.

    (OpenCV's 2×2 area mean takes 0.4–0.9 ms on a 2048² RGBA image, its other factors
    5–10 ms; on the authors' renders under imperceptible noise the halved pictures read as
    often or more often, see docs/decoder.md.)"""
    import cv2

    if abs(scale - 1.0) < 1e-6:
        return array
    size = _size_by(array.shape, scale)
    if scale > 1:
        return cv2.resize(array, size, interpolation=cv2.INTER_CUBIC if upscale == "cubic" else cv2.INTER_LINEAR)
    for _ in range(_halvings(array.shape, scale)):
        array = _halve(array)
    return _area_to(array, size)


def _size_by(shape: tuple, scale: float) -> tuple[int, int]:
    """(width, height) of an image of ``shape`` resized by ``scale``."""
    h, w = shape[:2]
    return max(1, int(round(w * scale))), max(1, int(round(h * scale)))


def _halvings(shape: tuple, scale: float) -> int:
    """How often :func:`resize_by` halves an image of ``shape`` on its way to ``scale`` ≤ 1:
    while the factor left is at most 1/2 and both sides at least 2."""
    h, w = shape[:2]
    times = 0
    while scale <= 0.5 and min(h, w) >= 2:
        h, w, scale, times = h // 2, w // 2, scale * 2, times + 1
    return times


def _halve(array: np.ndarray) -> np.ndarray:
    """2×2 means (an odd last row or column is left out)."""
    import cv2

    half_h, half_w = array.shape[0] // 2, array.shape[1] // 2
    return cv2.resize(array[: 2 * half_h, : 2 * half_w], (half_w, half_h), interpolation=cv2.INTER_AREA)


def _area_to(array: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``array`` resized to ``size`` (width, height) by area averaging; itself at that size."""
    import cv2

    if array.shape[1] == size[0] and array.shape[0] == size[1]:
        return array
    return cv2.resize(array, size, interpolation=cv2.INTER_AREA)


def rgb_part(image: np.ndarray) -> np.ndarray:
    """The RGB of an RGB or RGBA uint8 image, contiguous (for RGBA by cvtColor: much faster
    than a copy of ``[..., :3]``, and OpenCV and reshape copy a strided view on every call)."""
    import cv2

    return cv2.cvtColor(image, cv2.COLOR_RGBA2RGB) if image.shape[2] == 4 else np.ascontiguousarray(image)
