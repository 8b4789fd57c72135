"""Grid data: structured (PLOT3D-style) blocks and unstructured cell meshes.

Plain frozen dataclasses over numpy arrays.  Coordinates are float64 world units.
Structured node order is PLOT3D's: i fastest, node index n = i + ni * (j + nj * k).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

Q_NAMES = ("density", "x-momentum", "y-momentum", "z-momentum", "energy")


def bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (3,) of points (N, 3): min and max over the points, reduced along contiguous rows of the
    transpose (numpy's min(axis=0) over an (N, 3) array is about 20x slower)."""
    cols = np.ascontiguousarray(np.asarray(points).reshape(-1, 3).T)
    return cols.min(axis=1), cols.max(axis=1)


def as_float64(values) -> np.ndarray:
    """A C-contiguous float64 copy of user data, without numpy's "invalid value" warning for a signalling NaN
    (a bit flip): the caller's finite check (`first_nonfinite_row`, ...) follows and names the bad value."""
    with np.errstate(invalid="ignore"):
        return np.array(values, np.float64, order="C")


def dot3(points, v) -> np.ndarray:
    """points (..., 3) dotted with v (3,), summed as (p0 v0 + p1 v1) + p2 v2 in float64.

    The same bits on every machine: numpy's `@`, `np.dot` and `np.linalg.norm` of a vector call BLAS,
    whose kernel is chosen per processor (and by OPENBLAS_CORETYPE) and rounds in its own order."""
    p = np.asarray(points, dtype=np.float64)
    return (p[..., 0] * v[0] + p[..., 1] * v[1]) + p[..., 2] * v[2]


def norm3(v) -> float:
    """Euclidean length of one 3-vector by `math.hypot`: the same bits on every machine (see `dot3`), and no
    overflow or underflow of the squares."""
    return math.hypot(*(float(c) for c in v))


def first_nonfinite_row(values: np.ndarray) -> int:
    """The first row of values (N, k) holding a nan or inf, -1 when every number is finite (the flat array is
    tested first: numpy's reduction over short rows is slow)."""
    if np.isfinite(values.ravel()).all():
        return -1
    return int(np.argmax(~np.isfinite(values).all(axis=1)))


@dataclass(frozen=True)
class StructuredBlock:
    """One curvilinear block with node dims (ni, nj, nk)."""

    dims: tuple[int, int, int]
    xyz: np.ndarray                      # (ni*nj*nk, 3) float64
    iblank: np.ndarray | None = None     # (ni*nj*nk,) int32, or None (all active)
    q: np.ndarray | None = None          # (ni*nj*nk, 5) float64: Q_NAMES
    q_header: tuple[float, float, float, float] | None = None   # mach, alpha, re, time
    fields: dict[str, np.ndarray] = field(default_factory=dict)  # extra named node fields (synthetic grids)

    @property
    def n_nodes(self) -> int:
        ni, nj, nk = self.dims
        return ni * nj * nk


@dataclass(frozen=True)
class StructuredGrid:
    blocks: tuple[StructuredBlock, ...]
    source: str = ""


# VTK cell type names (meshio's) and node counts this project draws.
CELL_NODES = {"tetra": 4, "pyramid": 5, "wedge": 6, "hexahedron": 8}


@dataclass(frozen=True)
class UnstructuredGrid:
    """Cells in file order; `cells` is a tuple of (meshio type name, (M, nverts) int64) in file order."""

    points: np.ndarray                                 # (N, 3) float64
    cells: tuple[tuple[str, np.ndarray], ...]
    point_data: dict[str, np.ndarray] = field(default_factory=dict)   # name -> (N,) float64
    source: str = ""
    cell_data: dict[str, np.ndarray] = field(default_factory=dict)    # name -> (n_cells,) float64, cell order
    warnings: tuple[str, ...] = ()                                    # reader notes (ignored cells), one line each
