"""Layers level of the unit: every layer from one rasterization, sorted per pixel.

The frame's fragments are gathered per pixel in draw order and each pixel's list is sorted by
stored depth (a stable sort, so equal depths stay in draw order).  For the double-Z programs a
pass writes, at each pixel, the nearest fragment strictly behind previous_z (front to back;
farthest strictly in front for back to front), and among fragments of equal stored depth the
first drawn (a later equal one fails the strict compare).  So layer k is the k-th distinct depth
of the pixel's sorted list, with the first-drawn face: the same item buffer and z_buffer as the
peel, bit for bit, in one sort instead of one rasterization per pass.

The work runs in parallel over image rows (numba prange): each row walks, in draw order, the
triangles that touch it (a row -> triangles table) once, groups its fragments by pixel and sorts
its pixels' lists while they are in cache, so every pixel's list depends only on its row, never on the
thread count.  Coverage and stored depths are those of hwsim.functional (`edge_setup`, `row_span`,
`stored_depth`): the same integers and float ops.

Not modeled: the z and id writes a pass spends on fragments that a nearer one later overwrites;
`z_writes` and `id_writes` here count the pixels written (the peel's counts are >= these).
Fragments tied with a layer's depth that the strict compare drops are counted (`dropped_ties`).
Only the built-in double-Z function is supported: another program is an error.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from hwsim.base import PassResult, Unit, register
from hwsim.functional import NARROW, edge_setup, stored_depth
from hwsim.kernels import parallel_kernel
from hwsim.setup import ITEM_BLOCK
from hwsim.span_generator import row_span
from microcode.assembler import Program, builtin_program
from microcode.errors import UserError
from microcode.execute import truth_table

RUN = 16        # pixel lists up to this long are insertion-sorted


@njit(cache=True, inline="always")
def _drawn_rows(rows, cols, area2, t, width, height):
    """The image rows triangle t is walked on, (first, last), empty when first > last (degenerate, or off
    the image)."""
    first, last = max(rows[t, 0], 0), min(rows[t, 1], height - 1)
    if area2[t] == 0 or max(cols[t, 0], 0) > min(cols[t, 1], width - 1):
        return 1, 0
    return first, last


@parallel_kernel
def row_triangles(rows, cols, area2, width, height):
    """CSR image row -> triangles drawn on it, in draw order: (ptr (height + 1,), triangle indices).

    Built in parallel over blocks of ITEM_BLOCK triangles: each block counts its triangles per row, a
    block's entries in a row go after those of the blocks before it, so every row keeps draw order."""
    T = rows.shape[0]
    n_blocks = (T + ITEM_BLOCK - 1) // ITEM_BLOCK
    count = np.empty((n_blocks, height), np.int64)
    for blk in prange(n_blocks):
        count[blk] = 0
        for t in range(blk * ITEM_BLOCK, min(T, (blk + 1) * ITEM_BLOCK)):
            first, last = _drawn_rows(rows, cols, area2, t, width, height)
            for r in range(first, last + 1):
                count[blk, r] += 1
    ptr = np.empty(height + 1, np.int64)
    ptr[0] = 0
    for r in range(height):                 # count -> each block's first slot in the row
        at = ptr[r]
        for blk in range(n_blocks):
            c = count[blk, r]
            count[blk, r] = at
            at += c
        ptr[r + 1] = at
    tri = np.empty(ptr[height], np.int64)
    for blk in prange(n_blocks):
        for t in range(blk * ITEM_BLOCK, min(T, (blk + 1) * ITEM_BLOCK)):
            first, last = _drawn_rows(rows, cols, area2, t, width, height)
            for r in range(first, last + 1):
                tri[count[blk, r]] = t
                count[blk, r] += 1
    return ptr, tri


@parallel_kernel
def _row_room(row_ptr, row_tri, cols, width):
    """Per row, the sum of its triangles' clipped column extents: at least the row's fragments."""
    height = row_ptr.shape[0] - 1
    room = np.empty(height, np.int64)
    for py in prange(height):
        total = 0
        for j in range(row_ptr[py], row_ptr[py + 1]):
            t = row_tri[j]
            total += min(cols[t, 1], width - 1) - max(cols[t, 0], 0) + 1
        room[py] = total
    return room


@parallel_kernel
def _walk_rows(X, Y, Z, ids, area2, bias, cols, one, scale, width, height, row_ptr, row_tri, row_base, start,
               depth, face, layers, descending):
    """Every covered pixel of every row, triangles in draw order (a narrow one over its bounding box, a wide
    one over its covered columns, `row_span`), in one walk: a row's fragments go in draw order to scratch
    arrays, then by pixel (keeping draw order) to its room depth/face[row_base[py] : row_base[py + 1]], pixel
    p's at start[p] : start[p + 1] (the last pixel's up to the room's end), and each pixel's list is put in
    peel order (`_peel_order`, layers[p] = distinct depths).  Returns the fragments."""
    total = 0
    for py in prange(height):
        C = np.empty(3, np.int64)
        A = np.empty(3, np.int64)
        B = np.empty(3, np.int64)
        room = row_base[py + 1] - row_base[py]
        at = np.empty(room, np.int32)
        d_row = np.empty(room, depth.dtype)
        f_row = np.empty(room, face.dtype)
        count = np.zeros(width, np.int64)
        n = 0
        for j in range(row_ptr[py], row_ptr[py + 1]):
            t = row_tri[j]
            lo, hi = max(cols[t, 0], 0), min(cols[t, 1], width - 1)
            if hi - lo >= NARROW:
                lo, hi = row_span(X, Y, bias, t, py, one, width)
            edge_setup(X, Y, t, one, C, A, B)
            b0, b1, b2 = bias[t, 0], bias[t, 1], bias[t, 2]
            e0 = C[0] + B[0] * py + A[0] * lo - b0
            e1 = C[1] + B[1] * py + A[1] * lo - b1
            e2 = C[2] + B[2] * py + A[2] * lo - b2
            a0, a1, a2 = A[0], A[1], A[2]
            z0, z1, z2, area = Z[t, 0], Z[t, 1], Z[t, 2], float(area2[t])
            f = ids[t]
            for px in range(lo, hi + 1):
                if (e0 | e1 | e2) >= 0:
                    at[n] = px
                    d_row[n] = stored_depth(e0, e1, e2, b0, b1, b2, z0, z1, z2, area, scale)
                    f_row[n] = f
                    count[px] += 1
                    n += 1
                e0 += a0
                e1 += a1
                e2 += a2
        base = py * width
        q = row_base[py]
        longest = 0
        for px in range(width):
            start[base + px] = q
            q += count[px]
            longest = max(longest, count[px])
        k = np.zeros(width, np.int64)
        for i in range(n):
            px = at[i]
            slot = start[base + px] + k[px]
            depth[slot] = d_row[i]
            face[slot] = f_row[i]
            k[px] += 1
        tmp_d, tmp_f = np.empty(longest, depth.dtype), np.empty(longest, face.dtype)
        runs = np.empty(longest + 1, np.int64)
        for px in range(width):
            p = base + px
            layers[p] = _peel_order(depth, face, start[p], start[p] + count[px], descending, tmp_d, tmp_f, runs)
        total += n
    return total


@njit(cache=True, inline="always")
def _before(a, b, descending):
    return a > b if descending else a < b


@njit(cache=True, inline="always")
def _insertion(depth, face, a, b, descending):
    for i in range(a + 1, b):
        d, f = depth[i], face[i]
        j = i - 1
        while j >= a and _before(d, depth[j], descending):
            depth[j + 1] = depth[j]
            face[j + 1] = face[j]
            j -= 1
        depth[j + 1] = d
        face[j + 1] = f


@njit(cache=True, inline="always")
def _sort_pixel(depth, face, a, b, descending, tmp_d, tmp_f, runs):
    """depth[a:b] into peel order, stably (equal depths keep draw order), face[a:b] alike.

    A natural merge sort: a pixel's list in draw order is a few monotonic runs (faces of one
    orientation family), so strictly reversed runs are turned round (stable, as they hold no equal
    depths), then neighbouring runs are merged through the scratch arrays tmp_d, tmp_f (at least
    b - a long); runs holds the run bounds (at least b - a + 1 long).  Short lists: insertion.
    """
    n = b - a
    if n <= RUN:
        _insertion(depth, face, a, b, descending)
        return
    m = 0
    i = a
    while i < b:
        runs[m] = i - a
        m += 1
        j = i + 1
        if j < b and _before(depth[j], depth[j - 1], descending):
            while j < b and _before(depth[j], depth[j - 1], descending):
                j += 1
            lo, hi = i, j - 1
            while lo < hi:
                depth[lo], depth[hi] = depth[hi], depth[lo]
                face[lo], face[hi] = face[hi], face[lo]
                lo += 1
                hi -= 1
        else:
            while j < b and not _before(depth[j], depth[j - 1], descending):
                j += 1
        i = j
    runs[m] = n
    src_d, src_f, dst_d, dst_f = depth[a:b], face[a:b], tmp_d[:n], tmp_f[:n]
    in_tmp = False
    while m > 1:
        out = 0
        for r in range(0, m, 2):
            lo, mid = runs[r], runs[r + 1]
            hi = runs[r + 2] if r + 2 <= m else mid
            i, j = lo, mid
            for k in range(lo, hi):
                if j >= hi or (i < mid and not _before(src_d[j], src_d[i], descending)):
                    dst_d[k], dst_f[k] = src_d[i], src_f[i]
                    i += 1
                else:
                    dst_d[k], dst_f[k] = src_d[j], src_f[j]
                    j += 1
            runs[out] = lo
            out += 1
        runs[out] = n
        m = out
        src_d, src_f, dst_d, dst_f = dst_d, dst_f, src_d, src_f
        in_tmp = not in_tmp
    if in_tmp:
        for i in range(n):          # not depth[a:b] = src_d: slice assignment compiles numba's shape-error text
            depth[a + i] = src_d[i]
            face[a + i] = src_f[i]


@njit(cache=True, inline="always")
def _peel_order(depth, face, a, b, descending, tmp_d, tmp_f, runs):
    """Sort one pixel's list, then keep the first of each run of equal depths at the list's front;
    returns the distinct depths kept."""
    _sort_pixel(depth, face, a, b, descending, tmp_d, tmp_f, runs)
    m = a
    for q in range(a, b):
        if q == a or depth[q] != depth[q - 1]:
            depth[m] = depth[q]
            face[m] = face[q]
            m += 1
    return m - a


@njit(cache=True)
def _lists(room, depth_like):
    """The lists' depth (depth_like's dtype) and face arrays, `room` long, allocated by numba, so on the
    system's ordinary pages: a row touches only the head of its room (its fragments), and numpy's huge
    pages would be faulted, and zeroed, whole."""
    depth = np.empty(room, depth_like.dtype)
    return depth, np.empty(room, np.uint32)


def layer_lists(tris, width: int, height: int, depth_format, descending: bool, memory_check=None):
    """Every pixel's layers in peel order, from one rasterization of `tris` (hwsim.setup.Setup), stored
    depths in `depth_format` (hwsim.zunit.DepthFormat).

    Returns (start, layers, depth, face, fragments): pixel p's layers are depth/face[start[p] :
    start[p] + layers[p]] (stored depths, in the format's `exact_dtype`; ids); after them lie the fragments
    the strict compare drops, and after a row's last pixel, unread room up to the next row's start
    (start[p + 1]); `fragments` = every covered pixel of every triangle.  `memory_check(what, bytes)`, if
    given, sees the lists' size (their room: each row's triangles' column spans) before they are allocated.
    """
    one = 1 << tris.subpixel_bits
    row_ptr, row_tri = row_triangles(tris.rows, tris.cols, tris.area2, width, height)
    row_base = np.zeros(height + 1, np.int64)
    np.cumsum(_row_room(row_ptr, row_tri, tris.cols, width), out=row_base[1:])
    if memory_check is not None:
        room = int(row_base[height])
        memory_check(f"{room:,} fragment slots of the layer lists",
                     room * (np.dtype(depth_format.exact_dtype).itemsize + np.dtype(np.uint32).itemsize))
    n_pixels = width * height
    start = np.empty(n_pixels + 1, np.int64)
    start[n_pixels] = row_base[height]
    layers = np.empty(n_pixels, np.int64)
    depth, face = _lists(int(row_base[height]), np.empty(0, depth_format.exact_dtype))
    n = _walk_rows(tris.X, tris.Y, tris.Z, tris.ids, tris.area2, tris.bias, tris.cols, one, depth_format.scale,
                   width, height, row_ptr, row_tri, row_base, start, depth, face, layers, descending)
    return start, layers, depth, face, int(n)


@parallel_kernel
def _fill_layer(k, start, layers, depth, face, z_buffer, item_buffer):
    written = 0
    for blk in prange((layers.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK):
        for p in range(blk * ITEM_BLOCK, min(layers.shape[0], (blk + 1) * ITEM_BLOCK)):
            if k < layers[p]:
                z_buffer[p] = depth[start[p] + k]
                item_buffer[p] = face[start[p] + k]
                written += 1
    return written


def supports(program: Program) -> bool:
    """Whether the layers level can run `program`: the built-in double-Z function of its order."""
    return np.array_equal(truth_table(program), truth_table(builtin_program(f"double_z_{program.order}")))


@register("layers")
class LayersUnit(Unit):
    """Images exact (the peel's layers), counts of fragments exact, writes counted per pixel."""

    fidelity = "layers"
    sorts = True

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        if not supports(program):
            raise UserError(f"{program.source}: fidelity 'layers' needs the double-Z function "
                            f"({builtin_program(f'double_z_{program.order}').source}); use functional, analytic "
                            f"or cycle for this program")

    def load_faces(self, triangles: np.ndarray) -> None:
        super().load_faces(triangles)
        self._start, self._layers, self._depth, self._face, n = layer_lists(
            self.tris, self.width, self.height, self.depth, self.program.order == "back_to_front", self.memory_check)
        self.fragments_per_pass = n
        self.dropped_ties = int(n - self._layers.sum())
        self.max_layers = int(self._layers.max(initial=0))

    def layer_lists(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(start, layers, stored depth, face) of `hwsim.layers.layer_lists`, for a host compositing them directly."""
        return self._start, self._layers, self._depth, self._face

    def pass_results(self) -> list[PassResult]:
        """Every pass's counters, as `start_pass` would return them, without filling the buffers."""
        written = np.bincount(self._layers, minlength=self.max_layers + 2)[::-1].cumsum()[::-1][1:]
        return [self._result(k, int(written[k])) for k in range(self.max_layers + 1)]

    def _result(self, index: int, written: int) -> PassResult:
        return PassResult(index, self.fragments_per_pass, written, written, written > 0, self.tris.count,
                          counters={"layers.dropped_ties": self.dropped_ties})

    def _draw(self, index: int) -> PassResult:
        written = _fill_layer(index, self._start, self._layers, self._depth, self._face, self.z_buffer.reshape(-1),
                              self.item_buffer.reshape(-1))
        return self._result(index, written)
