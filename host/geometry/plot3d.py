"""PLOT3D grid (xyz) and solution (q) readers with automatic layout detection (why not NASA's
`plot3d` package: README, "Dependencies").

A file's layout is never declared, so every candidate is tried and the one whose
computed size equals the file size exactly is taken:

- whole (one block, no count) or multi-block (leading int32 block count),
- with or without Fortran unformatted record markers (4-byte lengths),
- big- or little-endian, 4- or 8-byte reals,
- xyz only: with or without an int32 IBLANK array after z.

q files may end in zero padding (Blunt Fin's has 484 zero bytes); xyz files may
not.  Arrays are i fastest: node n = i + ni * (j + nj * k).  Coordinates are
returned as float64 in the file's units.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from pathlib import Path

import numpy as np

from host import budget
from host.errors import DzsimError
from host.geometry.grid import StructuredBlock, StructuredGrid, as_float64, first_nonfinite_row
from microcode.textfile import regular_file_size

Dims = tuple[int, int, int]
QHeader = tuple[float, float, float, float]

_MAX_BLOCKS = 1_000_000
_HEADER_BYTES = 4 + 8 + 12 * _MAX_BLOCKS + 8     # the longest header: count, markers, 3 ints per block


@dataclass(frozen=True)
class Layout:
    """One way a PLOT3D file can be laid out."""

    endian: str      # ">" big or "<" little
    markers: bool    # Fortran record markers around every record
    multi: bool      # leading block count
    real: int        # bytes per real: 4 or 8
    iblank: bool     # int32 IBLANK after z (xyz files only)

    def describe(self, kind: str) -> str:
        parts = [
            "big-endian" if self.endian == ">" else "little-endian",
            "record markers" if self.markers else "no record markers",
            f"{self.real}-byte reals",
        ]
        if kind == "xyz":
            parts.append("IBLANK" if self.iblank else "no IBLANK")
        return ", ".join(parts)


def _layouts(kind: str) -> list[Layout]:
    blanks = (False, True) if kind == "xyz" else (False,)
    return [Layout(e, m, mb, r, b)
            for e, m, mb, r, b in product((">", "<"), (False, True), (False, True), (4, 8), blanks)]


class _Mismatch(Exception):
    """The layout does not describe the file; `expected` is the size it implies, if known."""

    def __init__(self, expected: int | None = None, dims: list[Dims] | None = None):
        super().__init__()
        self.expected = expected
        self.dims = dims


class _Cursor:
    """Reads records in order from a byte buffer, checking record markers if present."""

    def __init__(self, buf: bytes, layout: Layout):
        self.buf = buf
        self.layout = layout
        self.pos = 0

    def _int_at(self, pos: int) -> int:
        if pos + 4 > len(self.buf):
            raise _Mismatch()
        return int(np.frombuffer(self.buf, self.layout.endian + "i4", 1, pos)[0])

    def record(self, nbytes: int) -> int:
        """Skip one record of `nbytes` payload bytes; return the payload's offset."""
        if self.layout.markers:
            if self._int_at(self.pos) != nbytes:
                raise _Mismatch()
            self.pos += 4
        start = self.pos
        self.pos += nbytes
        if self.pos > len(self.buf):
            raise _Mismatch()
        if self.layout.markers:
            if self._int_at(self.pos) != nbytes:
                raise _Mismatch()
            self.pos += 4
        return start

    def ints(self, count: int) -> list[int]:
        start = self.record(4 * count)
        return [int(v) for v in np.frombuffer(self.buf, self.layout.endian + "i4", count, start)]

    def reals(self, count: int) -> np.ndarray:
        start = self.record(self.layout.real * count)
        return np.frombuffer(self.buf, f"{self.layout.endian}f{self.layout.real}", count, start)


def _header(cur: _Cursor) -> list[Dims]:
    nblocks = cur.ints(1)[0] if cur.layout.multi else 1
    if not 1 <= nblocks <= _MAX_BLOCKS:
        raise _Mismatch()
    flat = cur.ints(3 * nblocks)
    if min(flat) < 0:
        raise _Mismatch()
    return [tuple(flat[3 * b:3 * b + 3]) for b in range(nblocks)]


def _data_bytes(dims: list[Dims], layout: Layout, kind: str) -> int:
    marks = 8 if layout.markers else 0
    total = 0
    for ni, nj, nk in dims:
        n = ni * nj * nk
        if kind == "xyz":
            total += n * (3 * layout.real + (4 if layout.iblank else 0)) + marks
        else:
            total += 4 * layout.real + marks + 5 * n * layout.real + marks
    return total


def _parse(buf: bytes, layout: Layout, kind: str, padded: bool) -> list[tuple]:
    cur = _Cursor(buf, layout)
    dims = _header(cur)
    expected = cur.pos + _data_bytes(dims, layout, kind)
    if expected != len(buf) and not (padded and expected < len(buf) and not any(buf[expected:])):
        raise _Mismatch(expected, dims)
    blocks = []
    for d in dims:
        n = d[0] * d[1] * d[2]
        if kind == "xyz":
            start = cur.record(n * (3 * layout.real + (4 if layout.iblank else 0)))
            values = np.frombuffer(buf, f"{layout.endian}f{layout.real}", 3 * n, start)
            xyz = as_float64(values.reshape(3, n).T)
            iblank = None
            if layout.iblank:
                iblank = np.frombuffer(buf, layout.endian + "i4", n, start + 3 * n * layout.real)
                iblank = iblank.astype(np.int32)
            blocks.append((d, xyz, iblank))
        else:
            header = tuple(float(v) for v in cur.reals(4))
            q = as_float64(cur.reals(5 * n).reshape(5, n).T)
            blocks.append((d, q, header))
    return blocks


def _describe_dims(dims: list[Dims], multi: bool) -> str:
    shown = ", ".join(" x ".join(map(str, d)) for d in dims[:3]) + (", ..." if len(dims) > 3 else "")
    if not multi:
        return f"a whole {shown} single-block grid"
    return f"a multi-block grid of {len(dims)} blocks ({shown})"


def _read(path: Path, kind: str, nbytes: int | None = None) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read() if nbytes is None else f.read(nbytes)
    except FileNotFoundError:
        raise DzsimError(f"{path}: no such file (expected a PLOT3D {kind} file)") from None
    except OSError as e:
        raise DzsimError(f"{path}: cannot read the file ({e.strerror or e})") from None


def _check_size(path: Path, kind: str) -> None:
    """Before reading a whole file: some layout's header must give the file's size, and its nodes (3 face ids
    each) must fit the memory budget (host.budget)."""
    size = regular_file_size(path, f"PLOT3D {kind} file", DzsimError,
                             missing=f"no such file (expected a PLOT3D {kind} file)")
    head = _read(path, kind, min(size, _HEADER_BYTES))
    too_big = closest = None
    for layout in _layouts(kind):
        cur = _Cursor(head, layout)
        try:
            dims = _header(cur)
        except _Mismatch:
            continue
        expected = cur.pos + _data_bytes(dims, layout, kind)
        if expected == size or (kind == "q" and expected < size):
            nodes = sum(a * b * c for a, b, c in dims)
            too_big = nodes if too_big is None else min(too_big, nodes)
        elif closest is None or abs(expected - size) < abs(closest[0] - size):
            closest = (expected, f"{_describe_dims(dims, layout.multi)}, {layout.describe(kind)}")
    if too_big is not None:         # the layout of fewest nodes that gives the file's size
        budget.check(path, f"the header's {too_big:,} nodes", 3 * too_big * budget.BYTES_PER_FACE_ID)
        return
    if size > 64 << 20:             # not read whole to say so (small files: _detect's full check says the same)
        if closest is None:
            raise DzsimError(f"{path}: file is {size} bytes and its header fits no PLOT3D {kind} layout")
        raise DzsimError(f"{path}: file is {size} bytes, expected {closest[0]} for {closest[1]} "
                         f"(no PLOT3D {kind} layout matches the size)")


def _detect(path: Path, kind: str) -> list[tuple]:
    _check_size(path, kind)
    buf = _read(path, kind)
    closest: tuple[int, str] | None = None
    for padded in ((False, True) if kind == "q" else (False,)):
        for layout in _layouts(kind):
            try:
                return _parse(buf, layout, kind, padded)
            except _Mismatch as m:
                if m.expected is not None and (
                        closest is None or abs(m.expected - len(buf)) < abs(closest[0] - len(buf))):
                    closest = (m.expected, f"{_describe_dims(m.dims, layout.multi)}, {layout.describe(kind)}")
    tried = ("tried whole and multi-block, with and without record markers, big and little endian, "
             "4- and 8-byte reals" + (", with and without IBLANK" if kind == "xyz" else ""))
    if closest is None:
        raise DzsimError(f"{path}: file is {len(buf)} bytes and its header fits no PLOT3D {kind} layout ({tried})")
    raise DzsimError(f"{path}: file is {len(buf)} bytes, expected {closest[0]} for {closest[1]} "
                     f"(no PLOT3D {kind} layout matches the size; {tried})")


def _check_block(path: Path, b: int, nblocks: int, dims: Dims, values: np.ndarray, what: str) -> None:
    name = f"block {b + 1} of {nblocks}" if nblocks > 1 else "grid"
    if min(dims) < 2:
        raise DzsimError(f"{path}: {name} has dims {' x '.join(map(str, dims))}; "
                         "expected every dimension to be at least 2")
    n = first_nonfinite_row(values)
    if n >= 0:
        ni, nj, _ = dims
        ijk = (n % ni, n // ni % nj, n // (ni * nj))
        raise DzsimError(f"{path}: {name} has a non-finite {what} at node (i, j, k) = {ijk} (0-based); "
                         f"expected finite {what}s")


def read_xyz(path) -> list[tuple[Dims, np.ndarray, np.ndarray | None]]:
    """Read a PLOT3D grid file: per block (dims, xyz (N, 3) float64, iblank (N,) int32 or None)."""
    path = Path(path)
    blocks = _detect(path, "xyz")
    for b, (dims, xyz, _) in enumerate(blocks):
        _check_block(path, b, len(blocks), dims, xyz, "coordinate")
    return blocks


def read_q(path) -> list[tuple[Dims, np.ndarray, QHeader]]:
    """Read a PLOT3D solution file: per block (dims, q (N, 5) float64, (mach, alpha, re, time))."""
    path = Path(path)
    blocks = _detect(path, "q")
    for b, (dims, q, _) in enumerate(blocks):
        _check_block(path, b, len(blocks), dims, q, "solution value")
    return blocks


def load_plot3d(xyz_path, q_path=None) -> StructuredGrid:
    """Load a grid file and optionally its solution file; q blocks must match the grid's blocks."""
    grid = read_xyz(xyz_path)
    if q_path is None:
        blocks = tuple(StructuredBlock(dims, xyz, iblank) for dims, xyz, iblank in grid)
        return StructuredGrid(blocks, str(xyz_path))
    sol = read_q(q_path)
    if len(sol) != len(grid):
        raise DzsimError(f"{q_path}: has {len(sol)} blocks, expected {len(grid)} like its grid file {xyz_path}")
    for b, ((gd, _, _), (qd, _, _)) in enumerate(zip(grid, sol)):
        if gd != qd:
            raise DzsimError(f"{q_path}: block {b + 1} has dims {' x '.join(map(str, qd))}, expected "
                             f"{' x '.join(map(str, gd))} like its grid file {xyz_path}")
    blocks = tuple(StructuredBlock(dims, xyz, iblank, q, header)
                   for (dims, xyz, iblank), (_, q, header) in zip(grid, sol))
    return StructuredGrid(blocks, str(xyz_path))


def write_plot3d(path, xyz: np.ndarray, dims, iblank=None) -> None:
    """A whole-file, big-endian, 4-byte PLOT3D grid (the shared data's layout) from (N, 3) nodes, i fastest."""
    with open(path, "wb") as f:
        np.array(dims, ">i4").tofile(f)
        for c in range(3):
            np.asarray(xyz[:, c], ">f4").tofile(f)
        if iblank is not None:
            np.asarray(iblank, ">i4").tofile(f)
