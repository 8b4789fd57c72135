"""Layers level of the unit: every layer from one rasterization, sorted per pixel.

The frame's fragment stream (hwsim.functional.rasterize) is sorted once by (pixel, depth, draw
order).  For the double-Z programs a pass writes, at each pixel, the nearest fragment strictly
behind previous_z (front to back; farthest strictly in front for back to front), and among
fragments of equal stored depth the first drawn (a later equal one fails the strict compare).
So layer k is the k-th distinct depth of the pixel's sorted list, with the first-drawn face:
the same item buffer and z_buffer as the peel, bit for bit, in one sort instead of one
rasterization per pass.

Not modeled: the z and id writes a pass spends on fragments that a nearer one later overwrites;
`z_writes` and `id_writes` here count the pixels written (the peel's counts are >= these).
Fragments tied with a layer's depth that the strict compare drops are counted (`dropped_ties`).
Only the built-in double-Z function is supported: another program is an error.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hwsim.functional import rasterize
from hwsim.span_generator import span_counts
from hwsim.unit import PassResult, Unit
from microcode.assembler import builtin_program
from microcode.errors import UserError
from microcode.execute import truth_table


@njit(cache=True)
def _layer_lists(pixel_sorted, depth_sorted, face_sorted, n_pixels):
    """CSR lists of each pixel's distinct depths in peel order: (ptr, depth, face, dropped ties)."""
    ptr = np.zeros(n_pixels + 1, np.int64)
    n = pixel_sorted.shape[0]
    keep = np.zeros(n, np.bool_)
    dropped = 0
    for q in range(n):
        if q > 0 and pixel_sorted[q] == pixel_sorted[q - 1] and depth_sorted[q] == depth_sorted[q - 1]:
            dropped += 1
            continue
        keep[q] = True
        ptr[pixel_sorted[q] + 1] += 1
    for p in range(n_pixels):
        ptr[p + 1] += ptr[p]
    return ptr, depth_sorted[keep], face_sorted[keep], dropped


@njit(cache=True)
def _fill_layer(k, ptr, depth, face, z_buffer, item_buffer):
    written = 0
    for p in range(ptr.shape[0] - 1):
        q = ptr[p] + k
        if q < ptr[p + 1]:
            z_buffer[p] = depth[q]
            item_buffer[p] = face[q]
            written += 1
    return written


class LayersUnit(Unit):
    """Images exact (the peel's layers), counts of fragments exact, writes counted per pixel."""

    fidelity = "layers"

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        reference = builtin_program(f"double_z_{program.order}")
        if not np.array_equal(self.table, truth_table(reference)):
            raise UserError(f"{program.source}: fidelity 'layers' needs the double-Z function "
                            f"({reference.source}); use functional, analytic or cycle for this program")

    def load_faces(self, triangles: np.ndarray) -> None:
        super().load_faces(triangles)
        t = self.tris
        n = int(span_counts(t.X, t.Y, t.bias, t.area2, self.width, self.height, self.one)[1].sum())
        pixel, depth, face = np.empty(n, np.int64), np.empty(n), np.empty(n, np.uint32)
        rasterize(t.X, t.Y, t.Z, t.ids, t.area2, t.bias, t.rows, t.cols, self.one, self.depth.scale,
                  self.width, self.height, pixel, depth, face)
        key = depth if self.program.order == "front_to_back" else -depth
        order = np.lexsort((np.arange(n), key, pixel))          # pixel, then depth, then draw order
        self.fragments_per_pass = n
        self._ptr, self._depth, self._face, self.dropped_ties = _layer_lists(
            pixel[order], depth[order], face[order], self.width * self.height)
        self.max_layers = int(np.diff(self._ptr).max(initial=0))

    def _draw(self, index: int) -> PassResult:
        written = _fill_layer(index, self._ptr, self._depth, self._face, self.z_buffer.reshape(-1),
                              self.item_buffer.reshape(-1))
        return PassResult(index, self.fragments_per_pass, written, written, written > 0, self.tris.count,
                          counters={"layers.dropped_ties": self.dropped_ties})
