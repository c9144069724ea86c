"""Netpbm greymaps (PGM, binary P5 and plain P2), the image format of ROS map files."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from common.importers import ImportFormatError
from common.world import limits
from common.world.document import shown


def read_pgm(path: Path) -> tuple[np.ndarray, int]:
    """The image as an (height, width) integer array, row 0 at the top, and its maxval."""
    file = str(path)
    try:
        raw = limits.read_file(path, "image_file_bytes")
    except limits.LimitError as exc:
        raise ImportFormatError(file, exc.field, exc.reason) from None
    except FileNotFoundError:
        raise ImportFormatError(file, "<file>", "no such image file") from None
    except OSError as exc:
        raise ImportFormatError(file, "<file>", f"cannot read image: {exc.strerror or exc}") from None
    magic = raw[:2]
    if magic not in (b"P5", b"P2"):
        raise ImportFormatError(file, "<file>", "not a PGM image (P5 or P2); convert it, e.g. "
                                                "with `convert map.png map.pgm`")
    tokens, pos = [], 2
    while len(tokens) < 3:   # width, height, maxval; '#' starts a comment to the end of line
        while pos < len(raw) and raw[pos:pos + 1].isspace():
            pos += 1
        if pos < len(raw) and raw[pos:pos + 1] == b"#":
            while pos < len(raw) and raw[pos:pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        end = pos
        while end < len(raw) and not raw[end:end + 1].isspace() and raw[end:end + 1] != b"#":
            end += 1
        if end == pos:
            raise ImportFormatError(file, "<header>", "ends before width, height and maxval")
        tokens.append(raw[pos:end])
        pos = end
    try:
        width, height, maxval = (int(t) for t in tokens)
    except ValueError:
        raise ImportFormatError(file, "<header>", f"width, height, maxval must be integers, "
                                                  f"got {b' '.join(tokens).decode(errors='replace')}") from None
    if width < 1 or height < 1 or not 1 <= maxval <= 65535:
        raise ImportFormatError(file, "<header>", f"invalid size {shown(width)} x {shown(height)} "
                                                  f"or maxval {shown(maxval)}")
    reason = limits.exceeded("map_cells", width * height, f"{width} x {height} pixels")
    if magic == b"P2" and not reason:   # text: every pixel a token while it is read
        reason = limits.exceeded("plain_pgm_pixels", width * height, f"{width} x {height} pixels")
    if reason:
        raise ImportFormatError(file, "<header>", reason)
    if magic == b"P5":
        pos += 1   # exactly one whitespace byte before the raster
        depth = 1 if maxval < 256 else 2
        need = width * height * depth
        data = raw[pos:pos + need]
        if len(data) < need:
            raise ImportFormatError(file, "<raster>", f"{len(data)} bytes, {need} needed for "
                                                      f"{width} x {height} pixels")
        pixels = np.frombuffer(data, dtype=np.uint8 if depth == 1 else ">u2").astype(np.int64)
    else:
        text = b"\n".join(line.split(b"#")[0] for line in raw[pos:].splitlines())
        tokens = text.split()
        if not all(t.isdigit() for t in tokens):
            raise ImportFormatError(file, "<raster>", "plain PGM pixels must be integers >= 0")
        if any(len(t) > 5 for t in tokens):   # beyond 65535, the largest maxval
            raise ImportFormatError(file, "<raster>", f"a pixel exceeds maxval {maxval}")
        values = [int(t) for t in tokens]
        if len(values) < width * height:
            raise ImportFormatError(file, "<raster>", f"{len(values)} pixels, "
                                                      f"{width * height} needed")
        pixels = np.array(values[: width * height], dtype=np.int64)
    if pixels.max(initial=0) > maxval:
        raise ImportFormatError(file, "<raster>", f"a pixel exceeds maxval {maxval}")
    return pixels.reshape(height, width), maxval


def write_pgm(path: Path, pixels: np.ndarray, *, plain: bool = False) -> None:
    """An 8-bit greymap (what map_saver writes); row 0 is the top of the image."""
    pixels = np.asarray(pixels, dtype=np.uint8)
    height, width = pixels.shape
    if plain:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in pixels)
        path.write_bytes(f"P2\n{width} {height}\n255\n{body}\n".encode())
    else:
        path.write_bytes(f"P5\n# written by mapp\n{width} {height}\n255\n".encode() + pixels.tobytes())
