"""Functional level of the unit: one pass of the peel, no timing.

Per fragment it looks the program's write flags up in its truth table (microcode.execute),
which is the program's function exactly; the cycle level executes the program itself.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hwsim.span_generator import fragment_depth, row_range, row_span
from hwsim.zunit import SET_MODIFIED, WRITE_ID, WRITE_Z, quantize, relation_index


@njit(cache=True)
def draw_pass(X, Y, Z, ids, area2, bias, one, table, scale, z_buffer, previous_z, item_buffer):
    """Draw every triangle once; returns (fragments, z writes, id writes, modified)."""
    height, width = z_buffer.shape
    fragments = 0
    z_writes = 0
    id_writes = 0
    modified = False
    for t in range(X.shape[0]):
        if area2[t] == 0:
            continue
        first, last = row_range(Y, t, one, height)
        face = ids[t]
        for py in range(first, last + 1):
            lo, hi = row_span(X, Y, bias, t, py, one, width)
            for px in range(lo, hi + 1):
                z = quantize(fragment_depth(X, Y, Z, area2, t, px, py, one), scale)
                zb = z_buffer[py, px]
                flags = table[relation_index(z, zb, previous_z[py, px])]
                fragments += 1
                if flags & WRITE_Z:
                    z_buffer[py, px] = z
                    z_writes += 1
                if flags & WRITE_ID:
                    item_buffer[py, px] = face
                    id_writes += 1
                if flags & SET_MODIFIED:
                    modified = True
    return fragments, z_writes, id_writes, modified
