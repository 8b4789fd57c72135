"""VTK unstructured meshes (legacy .vtk, ASCII or binary, and XML .vtu) read through meshio.

Only linear 3-D cells are kept: tetra, hexahedron, wedge, pyramid, in file order and
with VTK's node order.  Lower-dimensional cells (vertex, line, triangle, quad, ...)
are dropped.  Cell validity (inverted or flat cells) is checked elsewhere.
"""
from __future__ import annotations

import contextlib
import io
import warnings
from pathlib import Path

import numpy as np

from host.errors import DzsimError
from host.grid import CELL_NODES, UnstructuredGrid

_READERS = {".vtk": "vtk", ".vtu": "vtu"}
_LOWER_DIMENSIONAL = ("vertex", "line", "triangle", "quad", "polygon")


def _read_mesh(path: Path):
    """meshio's reader for the extension, with its console warnings silenced.

    The format readers are called directly: meshio.read prints and calls sys.exit(1) on a parse failure.
    """
    import meshio
    import meshio.vtk
    import meshio.vtu

    reader = {"vtk": meshio.vtk.read, "vtu": meshio.vtu.read}[_READERS[path.suffix.lower()]]
    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()), \
            contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        try:
            return reader(str(path))
        except Exception as e:   # meshio raises many kinds (ReadError, ValueError, KeyError, ...)
            detail = " ".join(str(e).split()) or f"meshio {type(e).__name__} while parsing"
            raise DzsimError(f"{path}: not a readable VTK {path.suffix} mesh ({detail})") from None


def _is_3d(cell_type: str) -> bool:
    """False for meshio's 0-, 1- and 2-D cell types (vertex, line*, triangle*, quad*, polygon, ...)."""
    return not cell_type.lower().removeprefix("vtk_lagrange_").startswith(_LOWER_DIMENSIONAL)


def load_vtk(path) -> UnstructuredGrid:
    """Read a .vtk or .vtu mesh: points (N, 3) float64, linear 3-D cells, 1-component point data.

    Multi-component point arrays are stored as their per-point magnitude under the same name.
    """
    path = Path(path)
    if path.suffix.lower() not in _READERS:
        raise DzsimError(f"{path}: unknown mesh extension '{path.suffix}', expected .vtk or .vtu")
    if not path.is_file():
        raise DzsimError(f"{path}: no such file (expected a VTK .vtk or .vtu mesh)")
    mesh = _read_mesh(path)

    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise DzsimError(f"{path}: points have shape {points.shape}, expected (N, 3)")
    if points.shape[1] == 2:
        points = np.column_stack([points, np.zeros(len(points))])
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise DzsimError(f"{path}: point {int(np.argmax(bad))} (0-based) has a non-finite coordinate, "
                         "expected finite coordinates")

    cells = []
    first = 0
    for block in mesh.cells:
        if not _is_3d(block.type):
            first += len(block.data)
            continue
        if block.type not in CELL_NODES:
            raise DzsimError(f"{path}: has cells of type '{block.type}', expected only linear "
                             f"3-D cells ({', '.join(CELL_NODES)})")
        conn = np.asarray(block.data, dtype=np.int64).reshape(-1, CELL_NODES[block.type])
        out = (conn < 0) | (conn >= len(points))
        if out.any():
            c = int(np.argmax(out.any(axis=1)))
            raise DzsimError(f"{path}: {block.type} cell {first + c} (0-based, in file order) refers to "
                             f"point {int(conn[c][out[c]][0])}, expected indices 0 to {len(points) - 1}")
        cells.append((block.type, conn))
        first += len(conn)
    if not cells:
        types = ", ".join(sorted({b.type for b in mesh.cells})) or "none"
        raise DzsimError(f"{path}: has no 3-D cells (cell types: {types}), expected "
                         f"{', '.join(CELL_NODES)} cells")

    point_data = {}
    for name, values in mesh.point_data.items():
        values = np.asarray(values)
        if values.dtype.kind not in "biuf" or len(values) != len(points):
            continue
        values = values.astype(np.float64).reshape(len(points), -1)
        point_data[name] = values[:, 0].copy() if values.shape[1] == 1 else np.linalg.norm(values, axis=1)
    return UnstructuredGrid(points, tuple(cells), point_data, str(path))
