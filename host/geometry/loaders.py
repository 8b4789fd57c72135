"""Load the grids a scene names, check them, and give their node scalars."""
from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
from numba import njit, prange

from host.errors import DzsimError
from host.geometry import synthetic, vtkmesh
from host.geometry.fields import grid_scalar, node_scalar
from host.geometry.grid import StructuredGrid, bounds
from host.geometry.plot3d import load_plot3d
from host.scene.scene import GridSpec
from host.scene.values import MAX_COORDINATE
from hwsim.kernels import parallel_kernel


def data_dir() -> Path:
    """The shared data sets: $DZSIM_DATA, else shared/data beside the repository."""
    env = os.environ.get("DZSIM_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[3] / "shared" / "data"


def load_grid(spec: GridSpec):
    """A GridSpec -> StructuredGrid | UnstructuredGrid (files read, generators run, cells checked)."""
    if spec.synthetic is not None:
        grid = synthetic.make(spec.synthetic, spec.keys, spec.where)
    elif spec.file.suffix.lower() in vtkmesh.SUFFIXES:
        if spec.q is not None:
            raise DzsimError(f"{spec.where}: q = ... is for PLOT3D grids; {spec.file.name} is a VTK mesh")
        grid = vtkmesh.load_vtk(spec.file)
    else:
        grid = load_plot3d(spec.file, spec.q)
    check_coordinates(grid_nodes(grid), spec.where)
    check_cells(grid, spec.where)
    return grid


def grid_nodes(grid) -> list[np.ndarray]:
    """The (N, 3) node arrays of a grid: one per block, or the unstructured points."""
    return [b.xyz for b in grid.blocks] if isinstance(grid, StructuredGrid) else [grid.points]


def check_coordinates(nodes: list[np.ndarray], where: str, how: str = "") -> None:
    """A one-line error unless every coordinate of the (N, 3) arrays `nodes` is at most MAX_COORDINATE in
    magnitude (world units; an inf or nan is over it); `how` says what put them there."""
    reach = 0.0
    for xyz in nodes:
        if len(xyz):
            lo, hi = bounds(xyz)
            reach = max(reach, float(np.max(np.maximum(np.abs(lo), np.abs(hi)))))
    if not reach <= MAX_COORDINATE:
        raise DzsimError(f"{where}: node coordinates reach {reach:.3g}{how}; at most {MAX_COORDINATE:g} in "
                         f"magnitude (world units)")


def _tet_volumes(p0, p1, p2, p3):
    return np.einsum("ij,ij->i", np.cross(p1 - p0, p2 - p0), p3 - p0) / 6.0


HEX_TETS = ((0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6))


def _hex_volumes(corners):
    """(M, 8, 3) VTK-ordered hexahedra -> (M,) signed volumes (sum of the 6 tets around diagonal 0-6)."""
    return sum(_tet_volumes(*(corners[:, n] for n in tet)) for tet in HEX_TETS)


HEX_CORNERS = ((0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0), (1, 0, 0), (1, 0, 1), (1, 1, 1), (1, 1, 0))  # dk, dj, di


def cell_corner_blocks(grid):
    """Yield (VTK cell type, (M, n, 3) corner coordinates in VTK node order) per block, in global cell order."""
    if isinstance(grid, StructuredGrid):
        for b in grid.blocks:
            ni, nj, nk = b.dims
            x = b.xyz.reshape(nk, nj, ni, 3)
            c = [x[dk:nk - 1 + dk, dj:nj - 1 + dj, di:ni - 1 + di].reshape(-1, 3) for dk, dj, di in HEX_CORNERS]
            yield "hexahedron", np.stack(c, axis=1)
    else:
        for ctype, conn in grid.cells:
            yield ctype, grid.points[conn]


@parallel_kernel
def _block_volumes(x, vol):
    """`_hex_volumes`' arithmetic for every cell of a block x (nk, nj, ni, 3), cells in i-fastest order, into vol:
    corners in `HEX_CORNERS` order, the 6 tetrahedra of `HEX_TETS` summed in turn."""
    nk, nj, ni = x.shape[0], x.shape[1], x.shape[2]
    for k in prange(nk - 1):
        for j in range(nj - 1):
            for i in range(ni - 1):
                p0, p1, p2, p3 = x[k, j, i], x[k, j, i + 1], x[k, j + 1, i + 1], x[k, j + 1, i]
                p4, p5, p6, p7 = x[k + 1, j, i], x[k + 1, j, i + 1], x[k + 1, j + 1, i + 1], x[k + 1, j + 1, i]
                total = 0.0
                total += _tet_volume(p0, p1, p2, p6)
                total += _tet_volume(p0, p2, p3, p6)
                total += _tet_volume(p0, p3, p7, p6)
                total += _tet_volume(p0, p7, p4, p6)
                total += _tet_volume(p0, p4, p5, p6)
                total += _tet_volume(p0, p5, p1, p6)
                vol[i + (ni - 1) * (j + (nj - 1) * k)] = total


@njit(cache=True, inline="always")
def _tet_volume(p0, p1, p2, p3):
    ux, uy, uz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    vx, vy, vz = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
    wx, wy, wz = p3[0] - p0[0], p3[1] - p0[1], p3[2] - p0[2]
    return ((uy * vz - uz * vy) * wx + (uz * vx - ux * vz) * wy + (ux * vy - uy * vx) * wz) / 6.0


def cell_volumes(grid) -> np.ndarray:
    """Signed volume of every cell (world units^3), in global cell order."""
    if isinstance(grid, StructuredGrid):
        out = []
        for b in grid.blocks:
            ni, nj, nk = b.dims
            vol = np.empty((nk - 1) * (nj - 1) * (ni - 1))
            _block_volumes(np.ascontiguousarray(b.xyz, np.float64).reshape(nk, nj, ni, 3), vol)
            out.append(vol)
        return np.concatenate(out)
    out = []
    for ctype, p in cell_corner_blocks(grid):
        if ctype == "tetra":
            out.append(_tet_volumes(p[:, 0], p[:, 1], p[:, 2], p[:, 3]))
        elif ctype == "hexahedron":
            out.append(_hex_volumes(p))
        else:
            out.append(np.full(len(p), np.nan))
    return np.concatenate(out)


def check_cells(grid, where: str) -> None:
    """Error on inverted cells of a structured grid: signed volume opposite to the grid's majority.

    Zero-volume (degenerate) cells are allowed: they are drawn and enclose no segment.  Unstructured
    cells carry no orientation the method depends on (the shared tetraMesh.vtk mixes both), so
    only their face sharing is checked (host.faces.table).
    """
    if not isinstance(grid, StructuredGrid):
        return
    vol = cell_volumes(grid)
    vol = vol[np.isfinite(vol)]
    if len(vol) == 0:
        return
    scale = np.abs(vol).max()
    tol = 1e-9 * scale
    pos, neg = np.sum(vol > tol), np.sum(vol < -tol)
    if pos and neg:
        bad_sign = -1 if pos >= neg else 1
        bad = int(np.flatnonzero(np.sign(vol) == bad_sign)[0])
        raise DzsimError(f"{where}: {min(pos, neg)} inverted cell(s) (signed volume opposite to the other "
                         f"{max(pos, neg)}), first at cell {_cell_name(grid, bad)}; expected consistently "
                         f"oriented cells")


def _cell_name(grid, n: int) -> str:
    if isinstance(grid, StructuredGrid):
        for bi, b in enumerate(grid.blocks):
            ni, nj, nk = b.dims
            m = (ni - 1) * (nj - 1) * (nk - 1)
            if n < m:
                i, j, k = n % (ni - 1), (n // (ni - 1)) % (nj - 1), n // ((ni - 1) * (nj - 1))
                return f"(i, j, k) = ({i}, {j}, {k})" + (f" of block {bi + 1}" if len(grid.blocks) > 1 else "")
            n -= m
    return f"#{n} (file order)"


def scene_scalars(grids, specs) -> tuple[np.ndarray, np.ndarray | None]:
    """(node values of all grids, cell values or None): a cell array (host.geometry.fields.grid_scalar) only
    for one grid."""
    if len(grids) == 1:
        return grid_scalar(grids[0], specs[0].scalar, specs[0].where)
    return np.concatenate([node_scalar(g, s.scalar, s.where) for g, s in zip(grids, specs)]), None


def load_iblank(path: Path, where: str) -> np.ndarray:
    try:
        arr = np.load(path) if path.suffix.lower() == ".npy" else np.loadtxt(path, dtype=np.float64, ndmin=1)
    except Exception as e:     # noqa: BLE001 - numpy raises ValueError, OSError, pickle errors...
        raise DzsimError(f"{where}: iblank = {path.name!r}: cannot read it ({e})") from None
    arr = np.asarray(arr).ravel()
    if arr.dtype.kind not in "biuf" or (arr.dtype.kind == "f" and not np.all(arr == np.round(arr))):
        raise DzsimError(f"{where}: iblank = {path.name!r} should hold integers")
    lo, hi = np.iinfo(np.int32).min, np.iinfo(np.int32).max
    if len(arr) and not (lo <= arr.min() and arr.max() <= hi):
        bad = arr[(arr < lo) | (arr > hi)][0]
        raise DzsimError(f"{where}: iblank = {path.name!r} holds {bad.item()!r}; IBLANK values are integers between "
                         f"{lo:,} and {hi:,} (1 active, 0 blanked, < 0 interpolation or seam nodes)")
    return arr.astype(np.int32)


def load_grid_uses(spec):
    """A grid with its placement and IBLANK file applied: (grid, node iblank or None for unstructured)."""
    grid = load_grid(spec)
    if spec.scale is None and spec.translate is None and spec.iblank is None:
        return grid, None
    s = spec.scale if spec.scale is not None else 1.0
    t = np.asarray(spec.translate if spec.translate is not None else (0.0, 0.0, 0.0))
    if spec.scale is not None or spec.translate is not None:
        with np.errstate(over="ignore", invalid="ignore"):      # an overflow is refused just below
            grid = (replace(grid, blocks=tuple(replace(b, xyz=b.xyz * s + t) for b in grid.blocks))
                    if isinstance(grid, StructuredGrid) else replace(grid, points=grid.points * s + t))
        placed = " and ".join(f"{k} = {v:g}" if k == "scale" else f"{k} = {list(v)}"
                              for k, v in (("scale", spec.scale), ("translate", spec.translate)) if v is not None)
        check_coordinates(grid_nodes(grid), spec.where, f" after {placed}")
    ib = load_iblank(spec.iblank, spec.where) if spec.iblank is not None else None
    if isinstance(grid, StructuredGrid):
        n = sum(b.n_nodes for b in grid.blocks)
        if ib is not None and len(ib) != n:
            raise DzsimError(f"{spec.where}: iblank = {spec.iblank.name!r} has {len(ib):,} values but the grid has "
                             f"{n:,} nodes; expected one IBLANK value per node")
        blocks, off = [], 0
        for b in grid.blocks:
            iblank = b.iblank
            if ib is not None:
                own = ib[off:off + b.n_nodes]
                iblank = own if iblank is None else np.where(own == 0, 0, iblank).astype(np.int32)
            blocks.append(replace(b, iblank=iblank))
            off += b.n_nodes
        return StructuredGrid(tuple(blocks), grid.source), None
    n = len(grid.points)
    if ib is not None and len(ib) != n:
        raise DzsimError(f"{spec.where}: iblank = {spec.iblank.name!r} has {len(ib):,} values but the grid has "
                         f"{n:,} nodes; expected one IBLANK value per node")
    return grid, ib
