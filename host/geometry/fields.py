"""Node scalars named in a scene (SPEC §1 `scalar`), for every grid kind."""
from __future__ import annotations

import re

import numpy as np

from host.errors import DzsimError
from host.geometry.grid import Q_NAMES, StructuredGrid, UnstructuredGrid

GAMMA = 1.4
PLOT3D_SCALARS = Q_NAMES + ("velocity_magnitude", "pressure", "x", "y", "z")


def default_scalar(grid) -> str:
    if isinstance(grid, StructuredGrid):
        b = grid.blocks[0]
        return "density" if b.q is not None else ("analytic" if "analytic" in b.fields else "x")
    return "analytic" if "analytic" in grid.point_data else next(iter(grid.point_data), next(iter(grid.cell_data), "x"))


def _q_scalar(q: np.ndarray, name: str) -> np.ndarray:
    rho, mom, energy = q[:, 0], q[:, 1:4], q[:, 4]
    if name in Q_NAMES:
        return q[:, Q_NAMES.index(name)]
    m = re.fullmatch(r"q([1-9][0-9]*)", name)
    if m:
        return q[:, int(m.group(1)) - 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        if name == "velocity_magnitude":
            return np.linalg.norm(mom, axis=1) / rho
        return (GAMMA - 1.0) * (energy - np.einsum("ij,ij->i", mom, mom) / (2.0 * rho))


def _check_finite(values: np.ndarray, name: str, what: str, where: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.isfinite(values))[0])
        raise DzsimError(f"{where}: scalar {name!r} is not finite at {what} {bad}"
                         + (" (e.g. zero density)" if what == "node" else ""))
    return values


def grid_scalar(grid, name: str | None, where: str) -> tuple[np.ndarray, np.ndarray | None]:
    """(node values (N,), cell values (n_cells,) or None) of `name`.

    A VTK cell array (README "Cell data") gives a constant per cell: the node values are then zeros and
    unused.  A point array wins over a cell array of the same name.
    """
    name = name or default_scalar(grid)
    if isinstance(grid, UnstructuredGrid) and name not in grid.point_data and name in grid.cell_data:
        cell = _check_finite(np.asarray(grid.cell_data[name], np.float64), name, "cell", where)
        return np.zeros(len(grid.points)), cell
    return node_scalar(grid, name, where), None


def node_scalar(grid, name: str | None, where: str) -> np.ndarray:
    """(N,) float64 node values of `name` over all nodes of the grid (blocks concatenated)."""
    name = name or default_scalar(grid)
    axes = {"x": 0, "y": 1, "z": 2}
    if isinstance(grid, UnstructuredGrid):
        if name in grid.point_data:
            values = np.asarray(grid.point_data[name], np.float64)
        elif name in axes:
            values = grid.points[:, axes[name]].astype(np.float64)
        elif name in grid.cell_data:
            raise DzsimError(f"{where}: scalar = {name!r} is a cell array of {grid.source}; cell-data scalars "
                             f"are for scenes of one grid (no [[surfaces]], [[primitives]] or overset keys)")
        else:
            raise DzsimError(f"{where}: scalar = {name!r} is not an array of {grid.source}; it has point "
                             f"arrays: {', '.join(map(repr, grid.point_data)) or 'none'}; cell arrays: "
                             f"{', '.join(map(repr, grid.cell_data)) or 'none'} (or use x, y, z)")
    else:
        parts = []
        for n, b in enumerate(grid.blocks):
            if name in b.fields:
                parts.append(np.asarray(b.fields[name], np.float64))
            elif name in axes:
                parts.append(b.xyz[:, axes[name]].astype(np.float64))
            elif b.q is not None and (name in PLOT3D_SCALARS or re.fullmatch(r"q([1-5])", name)):
                parts.append(_q_scalar(b.q, name))
            elif name in PLOT3D_SCALARS or re.fullmatch(r"q[0-9]+", name):
                raise DzsimError(f"{where}: scalar = {name!r} needs a PLOT3D solution file (q = \"...\")"
                                 if b.q is None else f"{where}: scalar = {name!r}: q files hold q1 to q5")
            else:
                known = ", ".join(PLOT3D_SCALARS + ("q<n>",) + tuple(b.fields))
                raise DzsimError(f"{where}: scalar = {name!r} is unknown; expected one of {known}")
        values = np.concatenate(parts)
    return _check_finite(values, name, "node", where)
