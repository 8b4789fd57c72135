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

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def transfer(s, lo, hi, points):
    """Piecewise-linear transfer function: s -> (r, g, b, sigma); points (P, 5) rows t, r, g, b, sigma."""
    t = 0.0 if hi == lo else min(max((s - lo) / (hi - lo), 0.0), 1.0)
    n = points.shape[0]
    if t <= points[0, 0]:
        return points[0, 1], points[0, 2], points[0, 3], points[0, 4]
    for k in range(1, n):
        if t <= points[k, 0]:
            t0, t1 = points[k - 1, 0], points[k, 0]
            w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            return (points[k - 1, 1] + w * (points[k, 1] - points[k - 1, 1]),
                    points[k - 1, 2] + w * (points[k, 2] - points[k - 1, 2]),
                    points[k - 1, 3] + w * (points[k, 3] - points[k - 1, 3]),
                    points[k - 1, 4] + w * (points[k, 4] - points[k - 1, 4]))
    return points[n - 1, 1], points[n - 1, 2], points[n - 1, 3], points[n - 1, 4]


@njit(cache=True, inline="always")
def blend(rgba, py, px, r, g, b, alpha, front_to_back):
    """Front-to-back: C += (1 - A) alpha rgb, A += (1 - A) alpha; back-to-front: the over operator."""
    if front_to_back:
        k = (1.0 - rgba[py, px, 3]) * alpha
        rgba[py, px, 0] += k * r
        rgba[py, px, 1] += k * g
        rgba[py, px, 2] += k * b
        rgba[py, px, 3] += k
    else:
        k = 1.0 - alpha
        rgba[py, px, 0] = alpha * r + k * rgba[py, px, 0]
        rgba[py, px, 1] = alpha * g + k * rgba[py, px, 1]
        rgba[py, px, 2] = alpha * b + k * rgba[py, px, 2]
        rgba[py, px, 3] = alpha + k * rgba[py, px, 3]


@njit(cache=True, inline="always")
def segment(rgba, py, px, s0, s1, length, lo, hi, points, diagonal, front_to_back):
    """Composite one segment of value (s0 + s1) / 2 and world length `length`."""
    r, g, b, sigma = transfer(0.5 * (s0 + s1), lo, hi, points)
    alpha = 1.0 - math.exp(-sigma * length / diagonal)
    blend(rgba, py, px, r, g, b, alpha, front_to_back)


@njit(cache=True, inline="always")
def ray_triangle(o, dvec, p0, p1, p2):
    """Moller-Trumbore without bounds: (t, u, v) of the ray's plane hit; t = nan if parallel.

    P = o + t dvec = (1 - u - v) p0 + u p1 + v p2.
    """
    e1x, e1y, e1z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    e2x, e2y, e2z = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
    hx = dvec[1] * e2z - dvec[2] * e2y
    hy = dvec[2] * e2x - dvec[0] * e2z
    hz = dvec[0] * e2y - dvec[1] * e2x
    a = e1x * hx + e1y * hy + e1z * hz
    if a == 0.0:
        return np.nan, 0.0, 0.0
    f = 1.0 / a
    sx, sy, sz = o[0] - p0[0], o[1] - p0[1], o[2] - p0[2]
    u = f * (sx * hx + sy * hy + sz * hz)
    qx = sy * e1z - sz * e1y
    qy = sz * e1x - sx * e1z
    qz = sx * e1y - sy * e1x
    v = f * (dvec[0] * qx + dvec[1] * qy + dvec[2] * qz)
    t = f * (e2x * qx + e2y * qy + e2z * qz)
    return t, u, v


@njit(cache=True, inline="always")
def face_hit(o, dvec, face, tri_nodes, nodes, scalar):
    """The ray's hit on a face: (depth t, scalar there, triangle 0 or 1).  Picks the face triangle the hit
    is most inside of; weights are clamped to the triangle so a ray grazing an edge never extrapolates."""
    best_t, best_s, best_in, best_k = np.nan, 0.0, -np.inf, 0
    for k in range(2):
        a = tri_nodes[face, k, 0]
        if a < 0:
            continue
        b = tri_nodes[face, k, 1]
        c = tri_nodes[face, k, 2]
        t, u, v = ray_triangle(o, dvec, nodes[a], nodes[b], nodes[c])
        if np.isnan(t):
            continue
        w = 1.0 - u - v
        inside = min(w, min(u, v))
        if inside > best_in:
            uu, vv, ww = max(u, 0.0), max(v, 0.0), max(w, 0.0)
            tot = uu + vv + ww
            best_in, best_t, best_k = inside, t, k
            best_s = (ww * scalar[a] + uu * scalar[b] + vv * scalar[c]) / tot
    return best_t, best_s, best_k


@njit(cache=True, inline="always")
def far_cell(face, dvec, cells, normal):
    """The cell on the far side of a face for a ray of direction dvec (-1: outside every grid)."""
    d = normal[face, 0] * dvec[0] + normal[face, 1] * dvec[1] + normal[face, 2] * dvec[2]
    return cells[face, 1] if d > 0.0 else cells[face, 0]


@njit(cache=True)
def far_cell_of_triangle(face, k, dvec, cells, normal, tri_nodes, nodes):
    """Like `far_cell`, but by the normal of the face's triangle k that the ray hit, oriented like the
    face's normal: on a folded (non-planar) quad the two triangles can face the ray differently."""
    a, b, c = tri_nodes[face, k, 0], tri_nodes[face, k, 1], tri_nodes[face, k, 2]
    ux, uy, uz = nodes[b, 0] - nodes[a, 0], nodes[b, 1] - nodes[a, 1], nodes[b, 2] - nodes[a, 2]
    vx, vy, vz = nodes[c, 0] - nodes[a, 0], nodes[c, 1] - nodes[a, 1], nodes[c, 2] - nodes[a, 2]
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    along = nx * normal[face, 0] + ny * normal[face, 1] + nz * normal[face, 2]
    if along == 0.0:
        return far_cell(face, dvec, cells, normal)
    d = (nx * dvec[0] + ny * dvec[1] + nz * dvec[2]) * (1.0 if along > 0.0 else -1.0)
    return cells[face, 1] if d > 0.0 else cells[face, 0]


@njit(cache=True, parallel=True)
def far_normals(tri_nodes, normal, nodes):
    """(n_ids, 2, 3): for each face triangle, the normal by which `far_cell_of_triangle` picks its side,
    oriented once: the triangle's normal signed like the face's, or the face's normal where the two are
    perpendicular.  dot(far_normal, dvec) has the sign `far_cell_of_triangle` tests, exactly (a negation
    commutes with rounding), so `far_cell_by` picks the same cell."""
    out = np.zeros((tri_nodes.shape[0], 2, 3))
    for face in prange(tri_nodes.shape[0]):
        for k in range(2):
            a, b, c = tri_nodes[face, k, 0], tri_nodes[face, k, 1], tri_nodes[face, k, 2]
            if a < 0:
                continue
            ux, uy, uz = nodes[b, 0] - nodes[a, 0], nodes[b, 1] - nodes[a, 1], nodes[b, 2] - nodes[a, 2]
            vx, vy, vz = nodes[c, 0] - nodes[a, 0], nodes[c, 1] - nodes[a, 1], nodes[c, 2] - nodes[a, 2]
            nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            along = nx * normal[face, 0] + ny * normal[face, 1] + nz * normal[face, 2]
            if along == 0.0:
                out[face, k, 0], out[face, k, 1], out[face, k, 2] = normal[face, 0], normal[face, 1], normal[face, 2]
            else:
                sign = 1.0 if along > 0.0 else -1.0
                out[face, k, 0], out[face, k, 1], out[face, k, 2] = nx * sign, ny * sign, nz * sign
    return out


@njit(cache=True, inline="always")
def far_cell_by(face, k, dvec, cells, far_normal):
    """`far_cell_of_triangle` from the table of `far_normals`."""
    d = far_normal[face, k, 0] * dvec[0] + far_normal[face, k, 1] * dvec[1] + far_normal[face, k, 2] * dvec[2]
    return cells[face, 1] if d > 0.0 else cells[face, 0]


@njit(cache=True)
def seam_partner(o, dvec, face, partner_ptr, partner_face, cells, tri_nodes, nodes):
    """Across a non-conforming seam: the partner face triangle the ray's hit on `face` lies in.

    Returns (face g, triangle k, g's cell), g = -1 when `face` has no partners.  The triangle is the one
    the hit is most inside of (barycentric weights of the ray's hit on its plane), so a hit on a
    partner's edge still picks one.
    """
    best_g, best_k, best_in = -1, -1, -np.inf
    for q in range(partner_ptr[face], partner_ptr[face + 1]):
        g = partner_face[q]
        for k in range(2):
            a = tri_nodes[g, k, 0]
            if a < 0:
                continue
            t, u, v = ray_triangle(o, dvec, nodes[a], nodes[tri_nodes[g, k, 1]], nodes[tri_nodes[g, k, 2]])
            if np.isnan(t):
                continue
            inside = min(1.0 - u - v, min(u, v))
            if inside > best_in:
                best_g, best_k, best_in = g, k, inside
    if best_g < 0:
        return -1, -1, -1
    return best_g, best_k, cells[best_g, 0] if cells[best_g, 0] >= 0 else cells[best_g, 1]


@njit(cache=True, inline="always")
def far_cell_across(face, k, o, dvec, cells, far_normal, tri_nodes, nodes, partner_ptr, partner_face):
    """`far_cell_of_triangle` (by the `far_normals` table), continued across a non-conforming seam when the
    face leads out of the grid."""
    cell = far_cell_by(face, k, dvec, cells, far_normal)
    if cell < 0 and partner_ptr[face + 1] > partner_ptr[face]:
        cell = seam_partner(o, dvec, face, partner_ptr, partner_face, cells, tri_nodes, nodes)[2]
    return cell


@njit(cache=True, inline="always")
def fold(rgba, py, px, face, depth, o, dv, tri_nodes, cells, far_normal, nodes, cell_active, scalar, cell_scalar,
         partner_ptr, partner_face, points, lo, hi, diagonal, exact, front_to_back, last, last_d, last_s, last_k,
         counts):
    """One layer at one pixel: face `face` (> 0) at decoded world depth `depth`, after the pixel's previous
    layer (last = its face, 0 for none; last_d, last_s, last_k its depth, value and triangle).  Composites
    the segment between the two and returns this layer's (d, s, k).  A segment's value is the mean of its
    end values, or its cell's value when `cell_scalar` (n_cells,) is given (length 0: node values); a face
    that leads out of the grid continues across a non-conforming seam (`far_cell_across`).  counts as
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
            norm = math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
            s0, s1 = (last_s, s) if len(cell_scalar) == 0 else (cell_scalar[cell], cell_scalar[cell])
            segment(rgba, py, px, s0, s1, abs(d - last_d) * norm, lo, hi, points, diagonal, front_to_back)
            counts[1] += 1
        else:
            counts[2] += 1
    return d, s, k


@njit(cache=True, parallel=True)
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
            d, s, k = fold(rgba, py, px, face, depth[py, px], origin[py, px], direction[py, px], tri_nodes, cells,
                           far_normal, nodes, cell_active, scalar, cell_scalar, partner_ptr, partner_face, points, lo,
                           hi, diagonal, exact, front_to_back, prev_id[py, px], prev_d[py, px], prev_s[py, px],
                           prev_k[py, px], rc)
            prev_id[py, px] = face
            prev_d[py, px] = d
            prev_s[py, px] = s
            prev_k[py, px] = k
    for j in range(4):
        counts[j] += row_counts[:, j].sum()


@njit(cache=True, parallel=True)
def composite_lists(start, layers, face, depth, origin, direction, tri_nodes, cells, far_normal, nodes, cell_active,
                    scalar, cell_scalar, partner_ptr, partner_face, points, lo, hi, diagonal, exact, front_to_back,
                    rgba, counts):
    """Every layer of every pixel at once: pixel p = py * W + px has layers face/depth[start[p] :
    start[p] + layers[p]] in peel order (hwsim.layers.layer_lists; depth decoded to world depth).  The
    same `fold`s in the same order as one `composite_layer` per pass, so the same image bit for bit."""
    height, width = origin.shape[:2]
    row_counts = np.zeros((height, 4), np.int64)
    for py in prange(height):
        rc = row_counts[py]
        for px in range(width):
            p = py * width + px
            last, last_d, last_s, last_k = 0, 0.0, 0.0, 0
            for q in range(start[p], start[p] + layers[p]):
                last_d, last_s, last_k = fold(rgba, py, px, face[q], depth[q], origin[py, px], direction[py, px],
                                              tri_nodes, cells, far_normal, nodes, cell_active, scalar, cell_scalar,
                                              partner_ptr, partner_face, points, lo, hi, diagonal, exact,
                                              front_to_back, last, last_d, last_s, last_k, rc)
                last = face[q]
    for j in range(4):
        counts[j] += row_counts[:, j].sum()


@dataclass
class Compositor:
    """Per-pixel compositing state for one image; `add_layer` once per pass, in peel order."""

    faces: object            # host.faces.FaceTable
    scalar: np.ndarray       # (N,) node values
    points: np.ndarray       # (P, 5) transfer points
    lo: float
    hi: float
    diagonal: float
    origin: np.ndarray
    direction: np.ndarray
    exact: bool
    front_to_back: bool
    cell_scalar: np.ndarray | None = None    # (n_cells,) a constant per cell (a VTK cell array), or None
    rgba: np.ndarray = field(init=False)
    counts: np.ndarray = field(init=False)

    def __post_init__(self):
        h, w = self.origin.shape[:2]
        self.rgba = np.zeros((h, w, 4))
        self.counts = np.zeros(4, np.int64)
        self._id = np.zeros((h, w), np.uint32)
        self._d = np.zeros((h, w))
        self._s = np.zeros((h, w))
        self._k = np.zeros((h, w), np.int64)
        f = self.faces
        self._far_normal = far_normals(f.tri_nodes, f.normal, f.nodes)

    def add_layer(self, ids: np.ndarray, depth: np.ndarray) -> None:
        """ids (H, W) uint32 (0 = none); depth (H, W) world depth of the stored z."""
        f = self.faces
        cell_scalar = np.zeros(0) if self.cell_scalar is None else self.cell_scalar
        partner_ptr, partner_face = f.partners()
        composite_layer(ids, depth, self.origin, self.direction, f.tri_nodes, f.cells, self._far_normal, f.nodes,
                        f.cell_active, self.scalar, cell_scalar, partner_ptr, partner_face, self.points, self.lo,
                        self.hi, self.diagonal, self.exact, self.front_to_back, self._id, self._d, self._s, self._k,
                        self.rgba, self.counts)

    def add_lists(self, start: np.ndarray, layers: np.ndarray, face: np.ndarray, depth: np.ndarray) -> None:
        """Every layer at once, on a fresh compositor: `composite_lists` (depth: world depth of the stored z)."""
        if self.counts[0]:
            raise ValueError("add_lists needs a compositor that has no layers yet")
        f = self.faces
        cell_scalar = np.zeros(0) if self.cell_scalar is None else self.cell_scalar
        partner_ptr, partner_face = f.partners()
        composite_lists(start, layers, face, depth, self.origin, self.direction, f.tri_nodes, f.cells, self._far_normal,
                        f.nodes, f.cell_active, self.scalar, cell_scalar, partner_ptr, partner_face, self.points,
                        self.lo, self.hi, self.diagonal, self.exact, self.front_to_back, self.rgba, self.counts)

    def stats(self) -> dict:
        return dict(zip(("layers", "segments", "empty_segments", "interpolations"), map(int, self.counts)))
