"""The PNG codec of the frames stored in a dataset's rows (the Hugging Face ``Image`` feature)."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np
from PIL import Image


def encode_png(image: np.ndarray, level: int = 1) -> bytes:
    """PNG bytes of an RGB uint8 image (H, W, 3): no row filter, deflated by zlib at ``level`` (0-9).

    Faster than pillow's encoder for the same size on these frames; any PNG reader (pillow,
    Hugging Face ``Image``) decodes it. zlib, not ISA-L: ISA-L's output for the same frame
    changed from run to run (valid, same pixels, other bytes for 73 of 38,700 frames of two
    conversions of the same MCAP files), and the dataset must be byte-identical for the same params.
    """
    height, width, _ = image.shape
    rows = np.empty((height, 1 + 3 * width), np.uint8)
    rows[:, 0] = 0  # filter type None
    rows[:, 1:] = image.reshape(height, -1)
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB, no interlace
    return b"".join((_PNG_SIGNATURE, _png_chunk(b"IHDR", header),
                     _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), level)), _png_chunk(b"IEND", b"")))


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def decode_png(data: bytes) -> np.ndarray:
    """An RGB uint8 array from PNG bytes."""
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
