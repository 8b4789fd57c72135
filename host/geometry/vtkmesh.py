"""VTK unstructured meshes (docs/meshes.md): legacy .vtk (versions 2 to 5.1, ASCII or binary) and XML .vtu through
meshio; files meshio cannot parse (and the other XML datasets .pvtu, .vts, .vtr, .vti) through VTK's own readers,
the optional extra `dzsim[vtk]`.

Only linear volume cells are kept: tetra, hexahedron (and voxel, reordered as a hexahedron), wedge,
pyramid, in file order and with VTK's node order.  Lower-dimensional cells (vertex, line, triangle,
quad, ...) are ignored with a warning (`UnstructuredGrid.warnings`), and the points are renumbered to
those the volume cells use, so ignored cells stretch neither the camera box nor the scalar range.
Array names are decoded (legacy files write a space as %20).  Cell validity is checked elsewhere.
"""
from __future__ import annotations

import contextlib
import io
import warnings
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from host.errors import DzsimError
from host.geometry.grid import CELL_NODES, UnstructuredGrid, as_float64, first_nonfinite_row

MESHIO_SUFFIXES = (".vtk", ".vtu")
VTK_ONLY_SUFFIXES = (".pvtu", ".vts", ".vtr", ".vti")
SUFFIXES = MESHIO_SUFFIXES + VTK_ONLY_SUFFIXES
VTK_EXTRA = "pip install 'dzsim[vtk]'"
_LOWER_DIMENSIONAL = ("vertex", "line", "triangle", "quad", "polygon", "pixel")
# VTK cell type numbers (vtkCellType.h) -> meshio's names, for files read through VTK.
_VTK_TYPES = {1: "vertex", 2: "polyvertex", 3: "line", 4: "polyline", 5: "triangle", 6: "triangle_strip",
              7: "polygon", 8: "pixel", 9: "quad", 10: "tetra", 11: "voxel", 12: "hexahedron", 13: "wedge",
              14: "pyramid", 15: "pentagonal_prism", 16: "hexagonal_prism", 21: "line3", 22: "triangle6",
              23: "quad8", 24: "tetra10", 25: "hexahedron20", 26: "wedge15", 27: "pyramid13", 42: "polyhedron"}
_VOXEL_AS_HEX = [0, 1, 3, 2, 4, 5, 7, 6]
# Data type names of legacy 5.1 arrays.  meshio 5.3's table maps "int" to numpy's int (64-bit) and lacks
# the other classic names, so binary 5.1 files with such arrays fail; these are the sizes VTK writes.
# (bit arrays and the platform-sized long types are left to VTK's reader.)
_LEGACY_TYPES = {"unsigned_char": "uint8", "char": "int8", "unsigned_short": "uint16", "short": "int16",
                 "unsigned_int": "uint32", "int": "int32", "vtkidtype": "int64"}


@dataclass
class _Raw:
    """A mesh as read: blocks of one cell type in file order; per-cell data over all cells in file order."""

    points: np.ndarray
    blocks: list            # [(type name, (M, n) connectivity)]
    point_data: dict
    cell_data: dict


class _Unreadable(Exception):
    """meshio could not parse the file; the message is meshio's."""


def _meshio(path: Path) -> _Raw:
    """meshio's reader for the extension, with its console output silenced.

    The format readers are called directly: meshio.read prints and calls sys.exit(1) on a parse failure.
    """
    import meshio
    import meshio.vtk
    import meshio.vtu
    try:
        from meshio.vtk import _vtk_51
        _vtk_51.vtk_to_numpy_dtype_name.update(_LEGACY_TYPES)
    except (ImportError, AttributeError):
        pass                    # another meshio layout: its own table, and VTK's reader as the fallback
    reader = meshio.vtk.read if path.suffix.lower() == ".vtk" else meshio.vtu.read
    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()), \
            contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        try:
            mesh = reader(str(path))
        except Exception as e:   # noqa: BLE001 - meshio raises many kinds (ReadError, ValueError, KeyError, AssertionError ...)
            raise _Unreadable(" ".join(str(e).split()) or f"meshio {type(e).__name__} while parsing") from None
    decode = unquote if path.suffix.lower() == ".vtk" else str        # XML names are not encoded
    cell_data = {}
    for name, parts in mesh.cell_data.items():
        if len(parts) == len(mesh.cells) and all(np.asarray(p).dtype.kind in "biuf" for p in parts):
            try:
                cell_data[decode(name)] = np.concatenate([np.asarray(p).reshape(len(p), -1) for p in parts])
            except ValueError:
                continue        # blocks with different component counts: not a usable scalar
    return _Raw(np.asarray(mesh.points), [(b.type, np.asarray(b.data)) for b in mesh.cells],
                {decode(k): v for k, v in mesh.point_data.items()}, cell_data)


def _vtk(path: Path, why: str) -> _Raw:
    """VTK's own reader for the file (the `dzsim[vtk]` extra); `why` says why meshio did not do."""
    try:
        from vtkmodules.util.numpy_support import vtk_to_numpy
        from vtkmodules.vtkCommonCore import vtkLogger, vtkObject
        from vtkmodules.vtkFiltersCore import vtkAppendFilter
        from vtkmodules.vtkIOLegacy import vtkDataSetReader
        from vtkmodules.vtkIOXML import (vtkXMLImageDataReader, vtkXMLPUnstructuredGridReader,
                                         vtkXMLRectilinearGridReader, vtkXMLStructuredGridReader,
                                         vtkXMLUnstructuredGridReader)
    except ImportError:
        raise DzsimError(f"{path}: {why}; VTK's own reader can read it: {VTK_EXTRA}") from None
    readers = {".vtk": vtkDataSetReader, ".vtu": vtkXMLUnstructuredGridReader,
               ".pvtu": vtkXMLPUnstructuredGridReader, ".vts": vtkXMLStructuredGridReader,
               ".vtr": vtkXMLRectilinearGridReader, ".vti": vtkXMLImageDataReader}
    vtkObject.GlobalWarningDisplayOff()                  # VTK's console chatter: our messages say it all
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
    reader = readers[path.suffix.lower()]()
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutputDataObject(0)
    if data is None or not data.IsA("vtkDataSet") or reader.GetErrorCode() != 0 or data.GetNumberOfPoints() == 0:
        raise DzsimError(f"{path}: not a readable VTK {path.suffix} volume mesh ({why}, and VTK's reader found "
                         f"no points in it)")
    if not data.IsA("vtkUnstructuredGrid"):
        append = vtkAppendFilter()
        append.SetInputData(data)
        append.Update()
        data = append.GetOutput()
    points = as_float64(vtk_to_numpy(data.GetPoints().GetData()))
    cells = data.GetCells()
    conn = vtk_to_numpy(cells.GetConnectivityArray()).astype(np.int64)
    offsets = vtk_to_numpy(cells.GetOffsetsArray()).astype(np.int64)
    try:
        types = vtk_to_numpy(data.GetCellTypes()).astype(np.int64)          # VTK 9.6 and later
    except TypeError:
        types = vtk_to_numpy(data.GetCellTypesArray()).astype(np.int64)
    blocks = []
    start = 0
    change = np.flatnonzero(np.diff(types)) + 1
    for end in [*change.tolist(), len(types)]:
        name = _VTK_TYPES.get(int(types[start]), f"VTK cell type {int(types[start])}")
        lengths = np.diff(offsets[start:end + 1])
        if name in CELL_NODES or name == "voxel":
            if np.any(lengths != lengths[0]):
                raise DzsimError(f"{path}: {name} cells with {int(lengths.min())} to {int(lengths.max())} nodes")
            block = conn[offsets[start]:offsets[end]].reshape(end - start, -1)
            blocks.append(("hexahedron", block[:, _VOXEL_AS_HEX]) if name == "voxel" else (name, block))
        else:
            blocks.append((name, np.zeros((end - start, 0), np.int64)))
        start = end

    def arrays(attrs):
        out = {}
        for n in range(attrs.GetNumberOfArrays()):
            a = attrs.GetArray(n)          # None for string and other non-numeric arrays
            if a is not None and a.GetName():
                out[a.GetName()] = vtk_to_numpy(a)
        return out
    return _Raw(points, blocks, arrays(data.GetPointData()), arrays(data.GetCellData()))


def _scalar_arrays(arrays: dict, n: int, keep=None) -> dict:
    """Numeric arrays of n rows -> (n,) float64 (multi-component arrays as their magnitude), rows `keep`."""
    out = {}
    for name, values in arrays.items():
        values = np.asarray(values)
        if values.dtype.kind not in "biuf" or len(values) != n:
            continue
        values = as_float64(values).reshape(n, -1)
        if keep is not None:
            values = values[keep]
        with np.errstate(over="ignore"):        # an overflowing magnitude is inf: the scalar's finite check names it
            out[name] = values[:, 0].copy() if values.shape[1] == 1 else np.linalg.norm(values, axis=1)
    return out


def load_vtk(path) -> UnstructuredGrid:
    """Read a VTK mesh: points (N, 3) float64 (those the volume cells use), linear volume cells,
    1-component point and cell data (cell data for the kept cells, in their order)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise DzsimError(f"{path}: unknown mesh extension '{path.suffix}', expected {', '.join(SUFFIXES)}")
    if not path.is_file():
        raise DzsimError(f"{path}: no such file (expected a VTK {' or '.join(SUFFIXES)} mesh)")
    if suffix in VTK_ONLY_SUFFIXES:
        raw = _vtk(path, f"meshio does not read {suffix} files")
    else:
        try:
            raw = _meshio(path)
        except _Unreadable as e:
            raw = _vtk(path, f"meshio cannot read it ({e})")

    points = as_float64(raw.points)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise DzsimError(f"{path}: points have shape {points.shape}, expected (N, 3)")
    if points.shape[1] == 2:
        points = np.column_stack([points, np.zeros(len(points))])
    bad = first_nonfinite_row(points)
    if bad >= 0:
        raise DzsimError(f"{path}: point {bad} (0-based) has a non-finite coordinate, "
                         "expected finite coordinates")

    cells, kept_rows, ignored = [], [], {}
    first = 0
    for kind, data in raw.blocks:
        if kind.lower().removeprefix("vtk_lagrange_").startswith(_LOWER_DIMENSIONAL) or kind == "polyvertex":
            ignored[kind] = ignored.get(kind, 0) + len(data)
            first += len(data)
            continue
        if kind not in CELL_NODES:
            raise DzsimError(f"{path}: has cells of type '{kind}', expected only linear "
                             f"3-D cells ({', '.join(CELL_NODES)})")
        conn = np.asarray(data, dtype=np.int64).reshape(-1, CELL_NODES[kind])
        out = (conn < 0) | (conn >= len(points))
        if out.any():
            c = int(np.argmax(out.any(axis=1)))
            raise DzsimError(f"{path}: {kind} cell {first + c} (0-based, in file order) refers to "
                             f"point {int(conn[c][out[c]][0])}, expected indices 0 to {len(points) - 1}")
        cells.append((kind, conn))
        kept_rows.append(np.arange(first, first + len(conn)))
        first += len(conn)
    if not cells:
        types = ", ".join(sorted({k for k, _ in raw.blocks})) or "none"
        raise DzsimError(f"{path}: has no 3-D cells (cell types: {types}), expected "
                         f"{', '.join(CELL_NODES)} cells")

    used = np.zeros(len(points), bool)
    for _, conn in cells:
        used[conn.ravel()] = True
    used = np.flatnonzero(used)                          # the points the volume cells use, in increasing order
    if len(used) < len(points):
        renumber = np.full(len(points), -1, np.int64)
        renumber[used] = np.arange(len(used))
        cells = [(kind, renumber[conn]) for kind, conn in cells]
    every = len(used) == len(points)                     # then used is 0 .. N - 1: nothing to renumber or copy
    notes = []
    if ignored:
        what = ", ".join(f"{n:,} {k}" for k, n in ignored.items())
        notes.append(f"{path}: ignored {what} cell(s), which are not volume cells; the camera box and the "
                     f"scalar range use only the {len(used):,} nodes of the volume cells")
    point_data = _scalar_arrays(raw.point_data, len(points), None if every else used)
    cell_data = _scalar_arrays(raw.cell_data, first, np.concatenate(kept_rows))
    return UnstructuredGrid(points if every else points[used], tuple(cells), point_data, str(path), cell_data,
                            tuple(notes))
