"""Geometry setup: snap screen-space triangles to the subpixel grid and orient them.

Input: `TRIANGLE_DTYPE` records (x, y in pixels with pixel centres at +0.5, row 0 at the
top; z the normalized depth in [0, 1]; id the face id).  Output: `Setup`, with integer
vertex coordinates in units of 1/2^subpixel_bits pixel, counter-clockwise on screen
(positive doubled area), and each edge's top-left bias (SPEC §4).
"""
from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np
from numba import prange

from hwsim.kernels import parallel_kernel

TRIANGLE_DTYPE = np.dtype([("x", "f8", 3), ("y", "f8", 3), ("z", "f8", 3), ("id", "u4")])
MAX_IMAGE_SIDE = 8192
# Items per iteration of a parallel loop over many cheap, even items (triangles, faces, pixels): the
# chunks of host.threads.CHUNK iterations (sized for rows) then hold enough work to be cheap to schedule.
ITEM_BLOCK = 1024


@dataclass(frozen=True)
class Setup:
    """Snapped triangles, structure of arrays (T triangles)."""

    X: np.ndarray        # (T, 3) int64 subpixel x
    Y: np.ndarray        # (T, 3) int64 subpixel y (downward)
    Z: np.ndarray        # (T, 3) float64 normalized depth per vertex
    ids: np.ndarray      # (T,) uint32
    area2: np.ndarray    # (T,) int64 doubled signed area, >= 0 after orientation (0 = degenerate)
    bias: np.ndarray     # (T, 3) int64: 0 when edge i (opposite vertex i) is top or left, else 1
    subpixel_bits: int
    rows: np.ndarray     # (T, 2) int64 first and last pixel row whose centre lies in the y extent (unclipped)
    cols: np.ndarray     # (T, 2) int64 first and last pixel column likewise in x (unclipped)

    @property
    def count(self) -> int:
        return len(self.ids)


def setup_triangles(tris: np.ndarray, subpixel_bits: int) -> Setup:
    """Snap vertices to 1/2^subpixel_bits pixel (round half up) and make every triangle CCW."""
    n = len(tris)
    X, Y, Z = np.empty((n, 3), np.int64), np.empty((n, 3), np.int64), np.empty((n, 3))
    area2, bias = np.empty(n, np.int64), np.empty((n, 3), np.int64)
    rows, cols = np.empty((n, 2), np.int64), np.empty((n, 2), np.int64)
    _setup(tris["x"], tris["y"], tris["z"], subpixel_bits, X, Y, Z, area2, bias, rows, cols)
    return Setup(X, Y, Z, tris["id"].astype(np.uint32), area2, bias, subpixel_bits, rows, cols)


@parallel_kernel
def _setup(x, y, z, bits, X, Y, Z, area2, bias, rows, cols):
    """Snap, orient and bound each triangle; floor division by one = 2^bits subpixels is a right shift."""
    one = 1 << bits
    half = one >> 1
    for blk in prange((x.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK):
        for t in range(blk * ITEM_BLOCK, min(x.shape[0], (blk + 1) * ITEM_BLOCK)):
            for v in range(3):
                X[t, v] = np.int64(math.floor(x[t, v] * one + 0.5))
                Y[t, v] = np.int64(math.floor(y[t, v] * one + 0.5))
                Z[t, v] = z[t, v]
            a2 = (X[t, 1] - X[t, 0]) * (Y[t, 2] - Y[t, 0]) - (Y[t, 1] - Y[t, 0]) * (X[t, 2] - X[t, 0])
            if a2 < 0:
                X[t, 1], X[t, 2] = X[t, 2], X[t, 1]
                Y[t, 1], Y[t, 2] = Y[t, 2], Y[t, 1]
                Z[t, 1], Z[t, 2] = Z[t, 2], Z[t, 1]
            area2[t] = abs(a2)
            # Edge i runs from vertex i+1 to vertex i+2; top: horizontal going right; left: going up.
            for i in range(3):
                a, b = (i + 1) % 3, (i + 2) % 3
                dx, dy = X[t, b] - X[t, a], Y[t, b] - Y[t, a]
                bias[t, i] = 0 if (dy == 0 and dx > 0) or dy < 0 else 1
            ymin, ymax = min(Y[t, 0], Y[t, 1], Y[t, 2]), max(Y[t, 0], Y[t, 1], Y[t, 2])
            xmin, xmax = min(X[t, 0], X[t, 1], X[t, 2]), max(X[t, 0], X[t, 1], X[t, 2])
            rows[t, 0], rows[t, 1] = -((half - ymin) >> bits), (ymax - half) >> bits
            cols[t, 0], cols[t, 1] = -((half - xmin) >> bits), (xmax - half) >> bits
