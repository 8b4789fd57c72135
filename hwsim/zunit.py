"""Z unit: depth quantization and the per-fragment compare-and-write of the item buffer.

Depths live in float64 arrays in every mode.  With integer `z_bits` they hold the stored
integer codes (exact in float64 up to 2^53): code = 1 + floor(z (2^bits - 3)), 0 and
2^bits - 1 reserved for hither and yon (SPEC §4).  With "float" they hold the normalized
depth itself, hither = -inf, yon = +inf.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from microcode.execute import SET_MODIFIED, WRITE_ID, WRITE_Z, relation_index  # noqa: F401


@dataclass(frozen=True)
class DepthFormat:
    """How depths are stored: `bits` = 16, 24 or 32, or 0 for float."""

    bits: int

    @staticmethod
    def parse(z_bits) -> "DepthFormat":
        return DepthFormat(0 if z_bits == "float" else int(z_bits))

    @property
    def scale(self) -> float:
        """Codes per unit of normalized depth (0.0 for float)."""
        return float((1 << self.bits) - 3) if self.bits else 0.0

    @property
    def hither(self) -> float:
        return 0.0 if self.bits else -math.inf

    @property
    def yon(self) -> float:
        return float((1 << self.bits) - 1) if self.bits else math.inf

    @property
    def word_bytes(self) -> int:
        """Bytes of one stored depth word (float mode counted as 4-byte IEEE single words)."""
        return (self.bits + 7) // 8 if self.bits else 4

    @property
    def exact_dtype(self):
        """The narrowest float dtype that holds every stored depth exactly: float32 for codes below 2^24
        (z_bits <= 24), else float64 (32-bit codes, and the float mode's normalized depths)."""
        return np.float32 if 0 < self.bits <= 24 else np.float64

    def start_values(self, order: str) -> tuple[float, float]:
        """(previous_z start, z_buffer clear value) for a peel order."""
        return (self.hither, self.yon) if order == "front_to_back" else (self.yon, self.hither)

    def decode(self, codes: np.ndarray) -> np.ndarray:
        """Stored depths -> normalized depth in [0, 1]: a code decodes to its bin centre."""
        if not self.bits:
            return np.asarray(codes, np.float64)
        return np.clip((np.asarray(codes, np.float64) - 0.5) / self.scale, 0.0, 1.0)


@njit(cache=True, inline="always")
def quantize(z, scale):
    """Normalized depth -> stored depth (identity when scale == 0, the float mode)."""
    if scale == 0.0:
        return z
    code = 1.0 + math.floor(z * scale)
    return min(max(code, 1.0), scale + 1.0)
