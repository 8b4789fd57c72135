"""Rays through the face table (SPEC §5): where a ray hits a face's triangle and its scalar there, the cell
beyond a face (seams and non-conforming seams included), and one segment's transfer-function colour
blended into a pixel.  The kernels the compositors (host.render) and the reference ray caster
(host.reference) share.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from host.scene.transfer import transfer
from hwsim.kernels import parallel_kernel
from hwsim.setup import ITEM_BLOCK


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
    is most inside of; weights are clamped to the triangle so a ray grazing an edge never extrapolates.

    Both triangles are evaluated and the pick is a select, not a branch (the two are about equally likely,
    so a branch mispredicts): the same result as trying them in turn, bit for bit."""
    t0, s0, in0 = _triangle_hit(o, dvec, 0, face, tri_nodes, nodes, scalar)
    pick0 = not np.isnan(t0) and in0 > -np.inf
    best_t, best_s, best_in = (t0, s0, in0) if pick0 else (np.nan, 0.0, -np.inf)
    t1, s1, in1 = _triangle_hit(o, dvec, 1, face, tri_nodes, nodes, scalar)
    pick1 = not np.isnan(t1) and in1 > best_in
    return (t1, s1, 1) if pick1 else (best_t, best_s, 0)


@njit(cache=True, inline="always")
def _triangle_hit(o, dvec, k, face, tri_nodes, nodes, scalar):
    """(t, scalar, how far inside) of the ray's hit on the plane of face triangle k; t = nan when the face has
    no triangle k or the ray is parallel to it.  The scalar uses barycentric weights clamped at 0."""
    a = tri_nodes[face, k, 0]
    if a < 0:
        return np.nan, 0.0, -np.inf
    b, c = tri_nodes[face, k, 1], tri_nodes[face, k, 2]
    t, u, v = ray_triangle(o, dvec, nodes[a], nodes[b], nodes[c])
    w = 1.0 - u - v
    uu, vv, ww = max(u, 0.0), max(v, 0.0), max(w, 0.0)
    tot = uu + vv + ww          # > 0 unless the weights are nan (a degenerate triangle, never picked then)
    s = (ww * scalar[a] + uu * scalar[b] + vv * scalar[c]) / tot if tot != 0.0 else np.nan
    return t, s, min(w, min(u, v))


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


@parallel_kernel
def far_normals(tri_nodes, normal, nodes):
    """(n_ids, 2, 3): for each face triangle, the normal by which `far_cell_of_triangle` picks its side,
    oriented once: the triangle's normal signed like the face's, or the face's normal where the two are
    perpendicular.  dot(far_normal, dvec) has the sign `far_cell_of_triangle` tests, exactly (a negation
    commutes with rounding), so `far_cell_by` picks the same cell."""
    out = np.empty((tri_nodes.shape[0], 2, 3))      # not np.zeros: a parallel array expression, chunked for rows
    for blk in prange((tri_nodes.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK):
        for face in range(blk * ITEM_BLOCK, min(tri_nodes.shape[0], (blk + 1) * ITEM_BLOCK)):
            for k in range(2):
                a, b, c = tri_nodes[face, k, 0], tri_nodes[face, k, 1], tri_nodes[face, k, 2]
                if a < 0:
                    for i in range(3):
                        out[face, k, i] = 0.0
                    continue
                ux, uy, uz = nodes[b, 0] - nodes[a, 0], nodes[b, 1] - nodes[a, 1], nodes[b, 2] - nodes[a, 2]
                vx, vy, vz = nodes[c, 0] - nodes[a, 0], nodes[c, 1] - nodes[a, 1], nodes[c, 2] - nodes[a, 2]
                nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
                along = nx * normal[face, 0] + ny * normal[face, 1] + nz * normal[face, 2]
                if along == 0.0:
                    for i in range(3):
                        out[face, k, i] = normal[face, i]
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
        cell = seam_partner(o, dvec, np.int64(face), partner_ptr, partner_face, cells, tri_nodes, nodes)[2]
    return cell
