"""Compositing (SPEC §5): turn each new layer of face ids and depths into segments and blend them.

Layer k at a pixel gives face f_k and hit point P_k = origin + d_k * direction.  The segment
between two consecutive layers lies in the cell on the far side of the nearer face (judged by
the normal of the face's triangle the ray hit); it is
empty space when that side is outside every grid or the cell is blanked.  Its value is the
mean of the two end values (each interpolated with the 3-D barycentric weights of the ray's
hit on the face's triangle), its length L = |d_a - d_b| |direction|, its opacity
alpha = 1 - exp(-sigma L / D), D the bounding-box diagonal.

Thickness "zbuffer" takes d_k from the decoded stored depth (the paper); "exact" from the ray's
intersection with the face.  Values s(P_k) always come from the ray's hit on the face (the
barycentric weights of a point on the ray do not depend on its depth).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numba import njit, prange

from host.faces.rays import face_hit, far_cell_across, far_normals, segment
from hwsim.kernels import parallel_kernel


@njit(cache=True, inline="always")
def fold(rgba, py, px, face, depth, o, dv, norm, tri_nodes, cells, far_normal, nodes, cell_active, scalar,
         cell_scalar, partner_ptr, partner_face, points, lo, hi, diagonal, exact, front_to_back, last, last_d, last_s,
         last_k, counts):
    """One layer at one pixel: face `face` (> 0) at decoded world depth `depth`, after the pixel's previous
    layer (last = its face, 0 for none; last_d, last_s, last_k its depth, value and triangle).  Composites
    the segment between the two and returns this layer's (d, s, k); norm = |dv| (`ray_norm`).  A segment's value
    is the mean of its end values, or its cell's value when `cell_scalar` (n_cells,) is given (length 0: node
    values); a face that leads out of the grid continues across a non-conforming seam (`far_cell_across`).  counts as
    `composite_layer`'s."""
    t, s, k = face_hit(o, dv, face, tri_nodes, nodes, scalar)
    d = t if (exact or np.isnan(depth)) else depth
    if np.isnan(d):
        d = depth
    counts[0] += 1
    counts[3] += 1
    if last != 0:
        if front_to_back:
            cell = far_cell_across(last, last_k, o, dv, cells, far_normal, tri_nodes, nodes, partner_ptr, partner_face)
        else:
            cell = far_cell_across(face, k, o, dv, cells, far_normal, tri_nodes, nodes, partner_ptr, partner_face)
        if cell >= 0 and cell_active[cell]:
            s0, s1 = (last_s, s) if len(cell_scalar) == 0 else (cell_scalar[cell], cell_scalar[cell])
            segment(rgba, py, px, s0, s1, abs(d - last_d) * norm, lo, hi, points, diagonal, front_to_back)
            counts[1] += 1
        else:
            counts[2] += 1
    return d, s, k


@njit(cache=True, inline="always")
def ray_norm(dv):
    """|dv|, the world length of a unit of ray parameter."""
    return math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])


@parallel_kernel
def composite_layer(ids, depth, origin, direction, tri_nodes, cells, far_normal, nodes, cell_active, scalar,
                    cell_scalar, partner_ptr, partner_face, points, lo, hi, diagonal, exact, front_to_back,
                    prev_id, prev_d, prev_s, prev_k, rgba, counts):
    """Fold one layer (ids (H, W) uint32, depth (H, W) from the decoded stored z) into the image.

    Segments as `fold`'s.  prev_* hold each pixel's previous layer; counts[0..3] += layers, segments
    composited, empty segments, interpolations.  Parallel over rows; each pixel's arithmetic is sequential.
    """
    height, width = ids.shape
    row_counts = np.zeros((height, 4), np.int64)
    for py in prange(height):
        rc = row_counts[py]
        for px in range(width):
            face = ids[py, px]
            if face == 0:
                continue
            dv = direction[py, px]
            d, s, k = fold(rgba, py, px, face, depth[py, px], origin[py, px], dv, ray_norm(dv), tri_nodes, cells,
                           far_normal, nodes, cell_active, scalar, cell_scalar, partner_ptr, partner_face, points, lo,
                           hi, diagonal, exact, front_to_back, prev_id[py, px], prev_d[py, px], prev_s[py, px],
                           prev_k[py, px], rc)
            prev_id[py, px] = face
            prev_d[py, px] = d
            prev_s[py, px] = s
            prev_k[py, px] = k
    for j in range(4):
        counts[j] += row_counts[:, j].sum()


@parallel_kernel
def composite_lists(start, layers, face, stored, depth_coefficients, origin, direction, tri_nodes, cells, far_normal,
                    nodes, cell_active, scalar, cell_scalar, partner_ptr, partner_face, points, lo, hi, diagonal, exact,
                    front_to_back, rgba, counts):
    """Every layer of every pixel at once: pixel p = py * W + px has layers face/stored[start[p] :
    start[p] + layers[p]] in peel order (hwsim.layers.layer_lists), each stored depth decoded by `world_depth`
    (`depth_coefficients` = `LayerDepth.coefficients()`).  The same `fold`s in the same order as one
    `composite_layer` per pass, so the same image bit for bit."""
    height, width = origin.shape[:2]
    scale, perspective, a, b = depth_coefficients
    row_counts = np.zeros((height, 4), np.int64)
    for py in prange(height):
        rc = row_counts[py]
        for px in range(width):
            p = py * width + px
            if layers[p] == 0:
                continue
            o, dv = origin[py, px], direction[py, px]
            norm = ray_norm(dv)
            last, last_d, last_s, last_k = 0, 0.0, 0.0, 0
            for q in range(start[p], start[p] + layers[p]):
                depth = world_depth(stored[q], scale, perspective, a, b)
                last_d, last_s, last_k = fold(rgba, py, px, face[q], depth, o, dv, norm, tri_nodes, cells, far_normal,
                                              nodes, cell_active, scalar, cell_scalar, partner_ptr, partner_face,
                                              points, lo, hi, diagonal, exact, front_to_back, last, last_d, last_s,
                                              last_k, rc)
                last = face[q]
    for j in range(4):
        counts[j] += row_counts[:, j].sum()


@dataclass(frozen=True)
class LayerDepth:
    """Read-back stored depths -> world depth along the ray (the compositors' d_k)."""

    depth_format: object     # hwsim.zunit.DepthFormat of the unit's z_bits
    camera: object           # host.render.camera.Camera

    def __call__(self, ids: np.ndarray, stored: np.ndarray) -> np.ndarray:
        """One layer: world depth of each pixel's stored z (the yon plane's where no face)."""
        return self.camera.denormalize(np.where(ids > 0, self.depth_format.decode(stored), 1.0))

    def coefficients(self) -> tuple[float, bool, float, float]:
        """(scale, perspective, a, b) for `world_depth`: the float operations of `__call__`, one fragment at a time."""
        n, f = self.camera.hither, self.camera.yon
        perspective = self.camera.projection == "perspective"
        a, b = (1.0 / n, 1.0 / n - 1.0 / f) if perspective else (n, f - n)
        return self.depth_format.scale, perspective, a, b


@njit(cache=True, inline="always")
def world_depth(stored, scale, perspective, a, b):
    """A fragment's stored depth -> world depth, as `LayerDepth` (`DepthFormat.decode`, scale 0 the float mode,
    then `Camera.denormalize`) with (scale, perspective, a, b) = `LayerDepth.coefficients()`."""
    z = stored
    if scale != 0.0:
        z = min(max((z - 0.5) / scale, 0.0), 1.0)
    return 1.0 / (a - z * b) if perspective else a + z * b


class Compositor(Protocol):
    """What `host.render.driver.run_peel` hands the layers to: `GridCompositor` (a scene of one grid,
    SPEC §5) and `host.render.mixed.MixedCompositor` (mixed scenes, README "Additional uses")."""

    def add_layer(self, ids: np.ndarray, stored: np.ndarray) -> None:
        """One written layer, in peel order: ids (H, W) uint32 (0 = none), stored (H, W) read-back z_buffer."""

    def finish(self) -> np.ndarray:
        """The image: premultiplied RGBA (H, W, 4)."""

    def stats(self) -> dict:
        """The compositing counters (the stats' `composite`)."""


@dataclass
class GridCompositor:
    """The single-grid compositor (SPEC §5, a `Compositor`): per-pixel compositing state for one image."""

    faces: object            # host.faces.table.FaceTable
    scalar: np.ndarray       # (N,) node values
    points: np.ndarray       # (P, 5) transfer points
    lo: float
    hi: float
    diagonal: float
    origin: np.ndarray
    direction: np.ndarray
    exact: bool
    front_to_back: bool
    depth: LayerDepth        # stored depths -> world depth
    cell_scalar: np.ndarray | None = None    # (n_cells,) a constant per cell (a VTK cell array), or None
    rgba: np.ndarray = field(init=False)
    counts: np.ndarray = field(init=False)

    def __post_init__(self):
        h, w = self.origin.shape[:2]
        self.rgba = np.zeros((h, w, 4))
        self.counts = np.zeros(4, np.int64)
        self._prev = None           # add_layer's per-pixel previous layer (id, d, s, k), made on its first call
        f = self.faces
        self._far_normal = far_normals(f.tri_nodes, f.normal, f.nodes)

    def add_layer(self, ids: np.ndarray, stored: np.ndarray) -> None:
        """ids (H, W) uint32 (0 = none); stored (H, W) the unit's read-back z_buffer."""
        f = self.faces
        cell_scalar = np.zeros(0) if self.cell_scalar is None else self.cell_scalar
        partner_ptr, partner_face = f.partners()
        if self._prev is None:
            shape = ids.shape
            self._prev = (np.zeros(shape, np.uint32), np.zeros(shape), np.zeros(shape), np.zeros(shape, np.int64))
        composite_layer(ids, self.depth(ids, stored), self.origin, self.direction, f.tri_nodes, f.cells,
                        self._far_normal, f.nodes, f.cell_active, self.scalar, cell_scalar, partner_ptr, partner_face,
                        self.points, self.lo, self.hi, self.diagonal, self.exact, self.front_to_back, *self._prev,
                        self.rgba, self.counts)

    def add_lists(self, start: np.ndarray, layers: np.ndarray, face: np.ndarray, stored: np.ndarray) -> None:
        """Every layer at once, on a fresh compositor: `composite_lists` (stored: the fragments' stored z)."""
        if self.counts[0]:
            raise ValueError("add_lists needs a compositor that has no layers yet")
        f = self.faces
        cell_scalar = np.zeros(0) if self.cell_scalar is None else self.cell_scalar
        partner_ptr, partner_face = f.partners()
        composite_lists(start, layers, face, stored, self.depth.coefficients(), self.origin, self.direction,
                        f.tri_nodes, f.cells, self._far_normal, f.nodes, f.cell_active, self.scalar, cell_scalar,
                        partner_ptr, partner_face, self.points, self.lo, self.hi, self.diagonal, self.exact,
                        self.front_to_back, self.rgba, self.counts)

    def finish(self) -> np.ndarray:
        return self.rgba

    def stats(self) -> dict:
        return dict(zip(("layers", "segments", "empty_segments", "interpolations"), map(int, self.counts)))
