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
    colours change only every other pixel while its lightness changes at every pixel."""

    rgb: np.ndarray
    alpha: np.ndarray | None
    grey: bool = False
    _rgba: np.ndarray | None = None
    chroma_step: int = 1
    _shrunk: tuple | None = None  # (scale, array) of the last shrunk() call

    @property
    def rgba(self) -> np.ndarray:
        """H×W×4 uint8 (alpha 255 where there is none)."""
        if self._rgba is None:
            a = np.full(self.rgb.shape[:2], 255, np.uint8) if self.alpha is None else \
                np.clip(self.alpha * 255 + 0.5, 0, 255).astype(np.uint8)
            self._rgba = np.dstack([self.rgb, a])
        return self._rgba

    def shrunk(self, scale: float) -> np.ndarray:
        """The photo (RGBA where it has alpha, else RGB) resized by ``scale`` ≤ 1 by area
        averaging, kept for the next call with the same scale: both readers take their first
        look at the same size. Read-only for the caller."""
        if self._shrunk is None or self._shrunk[0] != scale:
            whole = self.rgb if self.alpha is None else self.rgba
            small = resize_by(whole, scale)
            if small is not whole:
                small.flags.writeable = False
            self._shrunk = (scale, small)
        return self._shrunk[1]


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


def read_photo(path: str | os.PathLike, max_pixels: int = MAX_PIXELS) -> Photo:
    """Read an image file safely (any format Pillow reads; 8/16-bit, grey, palette, RGBA).

    The size is read from the header and checked against ``max_pixels`` before any pixel
    is decoded; truncated files are refused rather than read half-grey.
    """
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
                img.load()
                array = _pil_to_array(img)
                chroma_step = _chroma_step(img)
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
    h, w = array.shape[:2]
    size = (max(1, int(round(w * scale))), max(1, int(round(h * scale))))
    if scale > 1:
        return cv2.resize(array, size, interpolation=cv2.INTER_CUBIC if upscale == "cubic" else cv2.INTER_LINEAR)
    while scale <= 0.5 and min(array.shape[:2]) >= 2:
        half_h, half_w = array.shape[0] // 2, array.shape[1] // 2  # (an odd last row or column is left out)
        array = cv2.resize(array[: 2 * half_h, : 2 * half_w], (half_w, half_h), interpolation=cv2.INTER_AREA)
        scale *= 2
    if array.shape[1] == size[0] and array.shape[0] == size[1]:
        return array
    return cv2.resize(array, size, interpolation=cv2.INTER_AREA)


def rgb_part(image: np.ndarray) -> np.ndarray:
    """The RGB of an RGB or RGBA uint8 image, contiguous (for RGBA by cvtColor: much faster
    than a copy of ``[..., :3]``, and OpenCV and reshape copy a strided view on every call)."""
    import cv2

    return cv2.cvtColor(image, cv2.COLOR_RGBA2RGB) if image.shape[2] == 4 else np.ascontiguousarray(image)
