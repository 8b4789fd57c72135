"""Frame memories of the unit: z_buffer, previous_z and the item (id) buffer.

The item buffer holds a face id as 24-bit RGB, R = (id >> 16) & 255, G = (id >> 8) & 255,
B = id & 255 (SPEC §2); a wider id buffer adds an A byte holding id >> 24.
"""
from __future__ import annotations

import numpy as np


def encode_rgb(ids: np.ndarray, channels: int = 3) -> np.ndarray:
    """Face ids -> (..., channels) uint8: R, G, B (and A = id >> 24 when channels == 4)."""
    ids = np.asarray(ids, dtype=np.uint32)
    planes = [(ids >> 16) & 255, (ids >> 8) & 255, ids & 255]
    if channels == 4:
        planes.append(ids >> 24)
    return np.stack(planes, axis=-1).astype(np.uint8)


def decode_rgb(rgb: np.ndarray) -> np.ndarray:
    """(..., 3 or 4) uint8 -> uint32 face ids (inverse of `encode_rgb`)."""
    rgb = np.asarray(rgb).astype(np.uint32)
    ids = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    if rgb.shape[-1] == 4:
        ids |= rgb[..., 3] << 24
    return ids
