"""Functional level of the unit: one pass of the peel, no timing.

Per fragment it looks the program's write flags up in its truth table (microcode.execute),
which is the program's function exactly; the cycle level executes the program itself.

Coverage and depths are those of hwsim.span_generator, computed incrementally: row and
column ranges come from setup (hwsim.setup.Setup.rows / cols, equal to `row_range`), the edge
values are the same exact integers (E_i(px, py) = C_i + A_i px + B_i py), narrow triangles
test the pixels of their bounding box directly instead of solving each row's span, and the
depth is the same floating-point expression as `fragment_depth`, so results are bit-identical.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from hwsim.kernels import parallel_kernel
from hwsim.span_generator import row_span
from hwsim.zunit import SET_MODIFIED, WRITE_ID, WRITE_Z, quantize, relation_index

NARROW = 8      # bounding boxes at most this many pixels wide are tested pixel by pixel


@njit(cache=True, inline="always")
def edge_setup(X, Y, t, one, C, A, B):
    """Triangle t's exact integer edge functions over pixel indices: E_i(px, py) = C_i + A_i px + B_i py."""
    half = one >> 1
    for i in range(3):
        a = (i + 1) % 3
        b = (i + 2) % 3
        dx = X[t, b] - X[t, a]
        dy = Y[t, b] - Y[t, a]
        C[i] = dx * (half - Y[t, a]) - dy * (half - X[t, a])
        A[i] = -dy * one
        B[i] = dx * one


@njit(cache=True, inline="always")
def stored_depth(e0, e1, e2, b0, b1, b2, z0, z1, z2, area, scale):
    """The stored depth of a covered pixel from its biased edge values e_i - b_i (`fragment_depth`, quantized)."""
    acc = 0.0
    acc += float(e0 + b0) * z0
    acc += float(e1 + b1) * z1
    acc += float(e2 + b2) * z2
    return quantize(acc / area, scale)


@njit(cache=True)
def draw_pass(X, Y, Z, ids, area2, bias, rows, cols, one, table, scale, z_buffer, previous_z, item_buffer):
    """Draw every triangle once; returns (fragments, z writes, id writes, modified)."""
    none_i = np.empty(0, np.int64)
    return _walk(X, Y, Z, ids, area2, bias, rows, cols, one, table, scale, z_buffer, previous_z, item_buffer,
                 False, none_i, np.empty(0), np.empty(0, np.uint32))


@njit(cache=True)
def rasterize(X, Y, Z, ids, area2, bias, rows, cols, one, scale, width, height, pixel, depth, face):
    """Fill the frame's fragment stream in draw order (pixel index py * width + px, stored depth, id)
    instead of comparing: the same walk as `draw_pass`.  Returns the fragment count."""
    dummy = np.empty((height, width))
    n, _, _, _ = _walk(X, Y, Z, ids, area2, bias, rows, cols, one, np.zeros(27, np.uint8), scale, dummy, dummy,
                       np.empty((height, width), np.uint32), True, pixel, depth, face)
    return n


@njit(cache=True)
def _walk(X, Y, Z, ids, area2, bias, rows, cols, one, table, scale, z_buffer, previous_z, item_buffer,
          record, pixel, depth, face_out):
    """Every covered pixel of every triangle, in draw order: compare and write, or record the fragment."""
    height, width = z_buffer.shape
    fragments = 0
    z_writes = 0
    id_writes = 0
    modified = False
    C = np.empty(3, np.int64)
    A = np.empty(3, np.int64)
    B = np.empty(3, np.int64)
    for t in range(X.shape[0]):
        if area2[t] == 0:
            continue
        first = max(rows[t, 0], 0)
        last = min(rows[t, 1], height - 1)
        x_first = max(cols[t, 0], 0)
        x_last = min(cols[t, 1], width - 1)
        if first > last or x_first > x_last:
            continue
        edge_setup(X, Y, t, one, C, A, B)
        b0, b1, b2 = bias[t, 0], bias[t, 1], bias[t, 2]
        z0, z1, z2 = Z[t, 0], Z[t, 1], Z[t, 2]
        area = float(area2[t])
        narrow = x_last - x_first < NARROW
        face = ids[t]
        for py in range(first, last + 1):
            if narrow:
                lo, hi = x_first, x_last
            else:
                lo, hi = row_span(X, Y, bias, t, py, one, width)
            # e_i - b_i: a centre is covered when all three are >= 0, i.e. their OR has no sign bit
            e0 = C[0] + B[0] * py + A[0] * lo - b0
            e1 = C[1] + B[1] * py + A[1] * lo - b1
            e2 = C[2] + B[2] * py + A[2] * lo - b2
            for px in range(lo, hi + 1):
                if (e0 | e1 | e2) >= 0:
                    z = stored_depth(e0, e1, e2, b0, b1, b2, z0, z1, z2, area, scale)
                    if record:
                        pixel[fragments] = py * width + px
                        depth[fragments] = z
                        face_out[fragments] = face
                        fragments += 1
                        e0 += A[0]
                        e1 += A[1]
                        e2 += A[2]
                        continue
                    flags = table[relation_index(z, z_buffer[py, px], previous_z[py, px])]
                    fragments += 1
                    if flags & WRITE_Z:
                        z_buffer[py, px] = z
                        z_writes += 1
                    if flags & WRITE_ID:
                        item_buffer[py, px] = face
                        id_writes += 1
                    if flags & SET_MODIFIED:
                        modified = True
                e0 += A[0]
                e1 += A[1]
                e2 += A[2]
    return fragments, z_writes, id_writes, modified


# The functional unit keeps the frame's fragment stream (column, stored depth, id: 14 bytes each, 10 with
# z_bits <= 24, whose codes float32 holds exactly)
# when it fits this many fragments, and replays it every pass instead of rasterizing again.
FRAGMENT_CACHE_LIMIT = 40_000_000


@njit(cache=True, inline="always")
def apply_fragment(table, p, z, face, n, z_buffer, previous_z, item_buffer, select):
    """The program's write flags for fragment n (pixel p, stored depth z, id face[n]) from its order
    relation (`table`: microcode.execute.truth_table), with its writes applied to the flat buffers.

    `p` and `n` are unsigned (np.uint64), as is the table index, so numba skips its negative-index
    wraparound.  `select` (a constant at each call) stores each pixel's Z and id back, new or kept, instead
    of branching on the flags: the faster way in draw order, where the pixels jump about and soon repeat
    (`replay_pass_in_order`); within a row of the by-rows stream, held in L1, the branches are (the id is
    then read only when it is written).
    """
    zb = z_buffer[p]
    flags = table[np.uint64(relation_index(z, zb, previous_z[p]))]
    if select:
        z_buffer[p] = z if flags & WRITE_Z else zb
        kept = item_buffer[p]
        item_buffer[p] = face[n] if flags & WRITE_ID else kept
    else:
        if flags & WRITE_Z:
            z_buffer[p] = z
        if flags & WRITE_ID:
            item_buffer[p] = face[n]
    return flags


@parallel_kernel
def replay_pass(row_ptr, col, depth, face, width, table, z_buffer, previous_z, item_buffer):
    """One pass over a cached fragment stream (flat buffers); returns like `draw_pass`.

    The stream is grouped by image row (`by_rows`: row r's fragments are [row_ptr[r], row_ptr[r + 1]),
    in draw order within the row, at pixel r * width + col), so rows replay in parallel and every pixel
    sees its fragments in draw order: the same buffers and counts as one sequential replay, for any
    thread count.
    """
    height = row_ptr.shape[0] - 1
    z_writes = 0
    id_writes = 0
    modified = 0
    for r in prange(height):
        zw = 0
        iw = 0
        mod = 0
        base = np.uint64(r * width)
        for n in range(np.uint64(row_ptr[r]), np.uint64(row_ptr[r + 1])):
            flags = apply_fragment(table, base + col[n], depth[n], face, n, z_buffer, previous_z, item_buffer,
                                   False)
            zw += flags & WRITE_Z
            iw += flags & WRITE_ID
            mod |= flags
        z_writes += zw
        id_writes += iw // WRITE_ID
        modified += (mod & SET_MODIFIED) != 0
    return row_ptr[height], z_writes, id_writes, modified > 0


@njit(cache=True)
def by_rows(pixel, depth, face, width, height):
    """A fragment stream grouped by image row, draw order kept within each row (a counting sort):
    (row_ptr, column as uint16, depth, face): 2 + 8 bytes a fragment that every pass reads (2 + 4 with
    float32 depths), the id only where it writes."""
    row_ptr = np.zeros(height + 1, np.int64)
    for n in range(pixel.shape[0]):
        row_ptr[pixel[n] // width + 1] += 1
    for r in range(height):
        row_ptr[r + 1] += row_ptr[r]
    fill = row_ptr[:-1].copy()
    c_out, d_out, f_out = np.empty(pixel.shape[0], np.uint16), np.empty_like(depth), np.empty_like(face)
    for n in range(pixel.shape[0]):
        r = pixel[n] // width
        q = fill[r]
        c_out[q], d_out[q], f_out[q] = pixel[n] - r * width, depth[n], face[n]
        fill[r] = q + 1
    return row_ptr, c_out, d_out, f_out
@njit(cache=True)
def replay_pass_in_order(pixel, depth, face, table, z_buffer, previous_z, item_buffer, flags_out):
    """One pass over a fragment stream in its original draw order (flat buffers), sequentially;
    returns like `draw_pass`.

    `flags_out`: an array as long as the stream receives each fragment's write flags in stream
    order (the analytic level's timing needs them); an empty array records nothing. The buffers
    and counts equal `replay_pass` over the same stream grouped `by_rows`.
    """
    z_writes = 0
    id_writes = 0
    record = flags_out.shape[0] == pixel.shape[0]
    mod = 0
    for n in range(np.uint64(pixel.shape[0])):
        flags = apply_fragment(table, np.uint64(pixel[n]), depth[n], face, n, z_buffer, previous_z, item_buffer, True)
        if record:
            flags_out[n] = flags
        z_writes += flags & WRITE_Z
        id_writes += flags & WRITE_ID
        mod |= flags
    return pixel.shape[0], z_writes, id_writes // WRITE_ID, (mod & SET_MODIFIED) != 0
