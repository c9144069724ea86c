"""A map's image as nav2's map_server reads it: the shade of every pixel, and its opacity.

PGM greymaps (binary P5 and plain P2) are read here; other formats (PNG, BMP, TIFF, ...) with
Pillow, which matplotlib already brings. As in `nav2_map_server/src/map_io.cpp`: a pixel's
shade is the mean of its red, green and blue (the grey value of a grey image), on [0, 1]; an
image with an alpha channel also gives each pixel's opacity, which trinary mode averages in
as a fourth channel and scale mode reads as unknown unless fully opaque.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from common.importers import ImportFormatError
from common.importers.pgm import read_pgm
from common.world import limits


def read_image(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(shade (H, W) in [0, 1], opacity (H, W) in [0, 1] or None), row 0 at the top."""
    file = str(path)
    try:
        with open(path, "rb") as f:
            magic = f.read(2)
    except FileNotFoundError:
        raise ImportFormatError(file, "<file>", "no such image file") from None
    except OSError as exc:
        raise ImportFormatError(file, "<file>", f"cannot read image: {exc.strerror or exc}") from None
    if magic in (b"P5", b"P2"):
        pixels, maxval = read_pgm(path)
        return pixels / maxval, None
    return _read_with_pillow(path, file)


def _read_with_pillow(path: Path, file: str) -> tuple[np.ndarray, np.ndarray | None]:
    try:
        from PIL import Image
    except ImportError:   # pragma: no cover - Pillow comes with matplotlib
        raise ImportFormatError(file, "<file>", "not a PGM image, and Pillow is not installed "
                                                "to read other formats") from None
    cells = int(limits.limit("map_cells"))
    Image.MAX_IMAGE_PIXELS = cells
    try:
        raw = limits.read_file(path, "image_file_bytes")   # no FIFO, no device, bounded
    except limits.LimitError as exc:
        raise ImportFormatError(file, exc.field, exc.reason) from None
    except OSError as exc:
        raise ImportFormatError(file, "<file>", f"cannot read image: {exc.strerror or exc}") from None
    try:
        with Image.open(io.BytesIO(raw)) as img:
            reason = limits.exceeded("map_cells", img.width * img.height,
                                     f"{img.width} x {img.height} pixels")
            if reason:
                raise ImportFormatError(file, "<header>", reason)
            mode = img.mode
            if mode == "P":
                img = img.convert("RGBA" if "transparency" in img.info else "RGB")
                mode = img.mode
            if mode in ("1", "L", "I;16", "I;16B", "I;16L", "I", "F"):
                grey = np.asarray(img, dtype=float)
                top = {"1": 1.0, "L": 255.0, "I": 65535.0, "F": 1.0}.get(mode, 65535.0)
                return np.clip(grey / top, 0.0, 1.0), None
            if mode not in ("LA", "RGB", "RGBA"):
                img = img.convert("RGBA")
                mode = "RGBA"
            data = np.asarray(img, dtype=float) / 255.0
    except ImportFormatError:
        raise
    except Exception as exc:   # Pillow's UnidentifiedImageError, DecompressionBombError, ...
        raise ImportFormatError(file, "<file>", f"not an image Pillow can read ({exc})") from None
    if mode == "LA":
        return data[..., 0], data[..., 1]
    shade = data[..., :3].mean(axis=-1)
    return shade, (data[..., 3] if mode == "RGBA" else None)
