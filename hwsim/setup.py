"""Geometry setup: snap screen-space triangles to the subpixel grid and orient them.

Input: `TRIANGLE_DTYPE` records (x, y in pixels with pixel centres at +0.5, row 0 at the
top; z the normalized depth in [0, 1]; id the face id).  Output: `Setup`, with integer
vertex coordinates in units of 1/2^subpixel_bits pixel, counter-clockwise on screen
(positive doubled area), and each edge's top-left bias (SPEC §4).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TRIANGLE_DTYPE = np.dtype([("x", "f8", 3), ("y", "f8", 3), ("z", "f8", 3), ("id", "u4")])
MAX_IMAGE_SIDE = 8192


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
    one = 1 << subpixel_bits
    X = np.floor(tris["x"] * one + 0.5).astype(np.int64)
    Y = np.floor(tris["y"] * one + 0.5).astype(np.int64)
    Z = tris["z"].astype(np.float64, copy=True)
    area2 = (X[:, 1] - X[:, 0]) * (Y[:, 2] - Y[:, 0]) - (Y[:, 1] - Y[:, 0]) * (X[:, 2] - X[:, 0])
    flip = area2 < 0
    for A in (X, Y, Z):
        A[flip, 1], A[flip, 2] = A[flip, 2].copy(), A[flip, 1].copy()
    area2 = np.abs(area2)
    # Edge i runs from vertex i+1 to vertex i+2; top: horizontal going right; left: going up.
    dx = np.stack([X[:, 2] - X[:, 1], X[:, 0] - X[:, 2], X[:, 1] - X[:, 0]], axis=1)
    dy = np.stack([Y[:, 2] - Y[:, 1], Y[:, 0] - Y[:, 2], Y[:, 1] - Y[:, 0]], axis=1)
    top_left = ((dy == 0) & (dx > 0)) | (dy < 0)
    bias = np.where(top_left, 0, 1).astype(np.int64)
    half = one >> 1
    rows = np.stack([-((half - Y.min(axis=1)) // one), (Y.max(axis=1) - half) // one], axis=1)
    cols = np.stack([-((half - X.min(axis=1)) // one), (X.max(axis=1) - half) // one], axis=1)
    return Setup(X, Y, Z, tris["id"].astype(np.uint32), area2, bias, subpixel_bits, rows, cols)
