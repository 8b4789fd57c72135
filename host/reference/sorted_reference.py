"""The independent reference for mixed scenes: per pixel, every triangle intersected and sorted.

No rasterizer, no depth codes, no peel: each pixel's ray is tested against every triangle of
every id (discarded or not) in double precision, the hits are sorted by distance, and the
rules of docs/additional-uses.md ("Compositing: the stated rules") are applied to the sorted list in a
different formulation from `host.render.mixed.composite_stack`: each grid's own segments (consecutive
hits touching the grid, far cell active) and each region's inside intervals are listed first, then every elementary
interval between consecutive hits takes the winning grid and region whose lists contain it.
`dzsim render --method raycast` renders this for a mixed scene.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from host.faces.ids import KIND_COLOUR, KIND_GRID, KIND_REGION, region_arrays
from host.scene.transfer import transfer
from hwsim.kernels import parallel_kernel


@njit(cache=True)
def _candidates(x0, x1, y0, y1, width, height):
    """Per-pixel lists (CSR) of the triangles whose padded screen bounding box holds the pixel centre."""
    count = np.zeros(width * height + 1, np.int64)
    for j in range(x0.shape[0]):
        for py in range(max(y0[j], 0), min(y1[j], height - 1) + 1):
            for px in range(max(x0[j], 0), min(x1[j], width - 1) + 1):
                count[py * width + px + 1] += 1
    for p in range(width * height):
        count[p + 1] += count[p]
    fill = count[:-1].copy()
    cand = np.empty(count[-1], np.int64)
    for j in range(x0.shape[0]):
        for py in range(max(y0[j], 0), min(y1[j], height - 1) + 1):
            for px in range(max(x0[j], 0), min(x1[j], width - 1) + 1):
                cand[fill[py * width + px]] = j
                fill[py * width + px] += 1
    return count, cand


@njit(cache=True)
def _hits(o, d, cand, start, stop, tri, nodes, tri_id, out_t, out_id, out_k, out_s, scalar, tri_k):
    """All hits along the ray (t > 0) of the candidate triangles cand[start:stop], unsorted; returns the
    count (capped at len(out_t))."""
    n = 0
    for q in range(start, stop):
        j = cand[q]
        p0, p1, p2 = nodes[tri[j, 0]], nodes[tri[j, 1]], nodes[tri[j, 2]]
        e1 = p1 - p0
        e2 = p2 - p0
        hx = d[1] * e2[2] - d[2] * e2[1]
        hy = d[2] * e2[0] - d[0] * e2[2]
        hz = d[0] * e2[1] - d[1] * e2[0]
        a = e1[0] * hx + e1[1] * hy + e1[2] * hz
        if a == 0.0:
            continue
        f = 1.0 / a
        sx, sy, sz = o[0] - p0[0], o[1] - p0[1], o[2] - p0[2]
        u = f * (sx * hx + sy * hy + sz * hz)
        if u < -1e-12 or u > 1.0 + 1e-12:
            continue
        qx = sy * e1[2] - sz * e1[1]
        qy = sz * e1[0] - sx * e1[2]
        qz = sx * e1[1] - sy * e1[0]
        v = f * (d[0] * qx + d[1] * qy + d[2] * qz)
        if v < -1e-12 or u + v > 1.0 + 1e-12:
            continue
        t = f * (e2[0] * qx + e2[1] * qy + e2[2] * qz)
        if t <= 0.0 or n >= out_t.shape[0]:
            continue
        w = 1.0 - u - v
        out_t[n] = t
        out_id[n] = tri_id[j]
        out_k[n] = tri_k[j]
        out_s[n] = w * scalar[tri[j, 0]] + u * scalar[tri[j, 1]] + v * scalar[tri[j, 2]]
        n += 1
    return n


@njit(cache=True)
def _tri_far(face, k, d, cells, normal, tri_nodes, nodes):
    a, b, c = tri_nodes[face, k, 0], tri_nodes[face, k, 1], tri_nodes[face, k, 2]
    n = np.cross(nodes[b] - nodes[a], nodes[c] - nodes[a])
    sign = 1.0 if (n[0] * normal[face, 0] + n[1] * normal[face, 1] + n[2] * normal[face, 2]) >= 0.0 else -1.0
    return cells[face, 1] if sign * (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) > 0.0 else cells[face, 0]


@parallel_kernel
def _reference(origin, direction, tri, tri_id, tri_k, nodes, scalar, kind, owner, tri_nodes, cells, normal,
               cell_active, cell_grid, win_order, colours, reg_points, reg_npoints, reg_lohi, reg_value, points,
               lo, hi, diagonal, cap, cand_ptr, cand, rgba):
    height, width = origin.shape[0], origin.shape[1]
    G = win_order.shape[0]
    R = reg_npoints.shape[0]
    for py in prange(height):
        ht = np.empty(cap)
        hid = np.empty(cap, np.int64)
        hk = np.empty(cap, np.int64)
        hs = np.empty(cap)
        seg_lo = np.empty((max(G, 1), cap))
        seg_hi = np.empty((max(G, 1), cap))
        seg_v = np.empty((max(G, 1), cap))
        nseg = np.zeros(max(G, 1), np.int64)
        reg_lo = np.empty((max(R, 1), cap))
        reg_hi = np.empty((max(R, 1), cap))
        nreg = np.zeros(max(R, 1), np.int64)
        for px in range(width):
            o = origin[py, px]
            d = direction[py, px]
            norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            pix = py * width + px
            n0 = _hits(o, d, cand, cand_ptr[pix], cand_ptr[pix + 1], tri, nodes, tri_id, ht, hid, hk, hs, scalar,
                       tri_k)
            order = np.argsort(ht[:n0], kind="mergesort")
            # drop the second hit of one face (a ray through a quad's diagonal hits both triangles)
            t_s = np.empty(n0)
            id_s = np.empty(n0, np.int64)
            k_s = np.empty(n0, np.int64)
            s_s = np.empty(n0)
            n = 0
            for q in range(n0):
                j = order[q]
                dup = False
                for b in range(n - 1, -1, -1):
                    if ht[j] - t_s[b] > 1e-9 * (1.0 + abs(ht[j])):
                        break
                    if id_s[b] == hid[j]:
                        dup = True
                if not dup:
                    t_s[n], id_s[n], k_s[n], s_s[n] = ht[j], hid[j], hk[j], hs[j]
                    n += 1
            # each grid's own segments
            for g in range(G):
                nseg[g] = 0
                prev = -1
                for q in range(n):
                    f = id_s[q]
                    if kind[f] != KIND_GRID:
                        continue
                    c0, c1 = cells[f, 0], cells[f, 1]
                    if not ((c0 >= 0 and cell_grid[c0] == g) or (c1 >= 0 and cell_grid[c1] == g)):
                        continue
                    if prev >= 0:
                        fp = id_s[prev]
                        c = _tri_far(fp, k_s[prev], d, cells, normal, tri_nodes, nodes)
                        if c >= 0 and cell_grid[c] == g and cell_active[c]:
                            seg_lo[g, nseg[g]] = t_s[prev]
                            seg_hi[g, nseg[g]] = t_s[q]
                            seg_v[g, nseg[g]] = 0.5 * (s_s[prev] + s_s[q])
                            nseg[g] += 1
                    prev = q
            # each region's inside intervals
            for r in range(R):
                nreg[r] = 0
                enter = np.nan
                for q in range(n):
                    f = id_s[q]
                    if kind[f] != KIND_REGION or owner[f] != r:
                        continue
                    dn = normal[f, 0] * d[0] + normal[f, 1] * d[1] + normal[f, 2] * d[2]
                    if dn < 0.0:
                        enter = t_s[q]
                    elif not np.isnan(enter):
                        reg_lo[r, nreg[r]] = enter
                        reg_hi[r, nreg[r]] = t_s[q]
                        nreg[r] += 1
                        enter = np.nan
            C0 = C1 = C2 = A = 0.0
            for q in range(n):
                if q > 0 and t_s[q] > t_s[q - 1]:
                    tm = 0.5 * (t_s[q] + t_s[q - 1])
                    length = (t_s[q] - t_s[q - 1]) * norm
                    val = np.nan
                    for gg in range(G):
                        g = win_order[gg]
                        for m in range(nseg[g]):
                            if seg_lo[g, m] <= tm <= seg_hi[g, m]:
                                val = seg_v[g, m]
                                break
                        if not np.isnan(val):
                            break
                    reg = -1
                    for r in range(R):
                        for m in range(nreg[r]):
                            if reg_lo[r, m] <= tm <= reg_hi[r, m]:
                                reg = r
                                break
                        if reg >= 0:
                            break
                    sigma = -1.0
                    if reg >= 0 and not np.isnan(reg_value[reg]):
                        cr, cg, cb, sigma = transfer(reg_value[reg], reg_lohi[reg, 0], reg_lohi[reg, 1],
                                                     reg_points[reg, :reg_npoints[reg]])
                    elif not np.isnan(val):
                        if reg >= 0:
                            cr, cg, cb, sigma = transfer(val, reg_lohi[reg, 0], reg_lohi[reg, 1],
                                                         reg_points[reg, :reg_npoints[reg]])
                        else:
                            cr, cg, cb, sigma = transfer(val, lo, hi, points)
                    if sigma >= 0.0:
                        a = (1.0 - A) * (1.0 - math.exp(-sigma * length / diagonal))
                        C0 += a * cr
                        C1 += a * cg
                        C2 += a * cb
                        A += a
                f = id_s[q]
                if kind[f] == KIND_COLOUR:
                    j = owner[f]
                    a = (1.0 - A) * colours[j, 3]
                    C0 += a * colours[j, 0]
                    C1 += a * colours[j, 1]
                    C2 += a * colours[j, 2]
                    A += a
            rgba[py, px, 0] = C0
            rgba[py, px, 1] = C1
            rgba[py, px, 2] = C2
            rgba[py, px, 3] = A


def reference_image(p, cap: int = 4096) -> np.ndarray:
    """The sorted reference of a prepared mixed scene (host.render.driver.Prepared): RGBA (H, W, 4)."""
    mt = p.ids
    t = mt.table
    ids = np.flatnonzero(t.valid)                      # every id, discarded ones included
    tri = t.tri_nodes[ids]                             # (F, 2, 3)
    tri_k = np.tile([0, 1], len(ids))
    tri_id = np.repeat(ids, 2)
    tri = tri.reshape(-1, 3)
    keep = tri[:, 0] >= 0
    origin, direction = p.camera.rays()
    pts, npts, lohi, value = region_arrays(mt.regions, p.transfer_lo, p.transfer_hi)
    rgba = np.zeros((p.height, p.width, 4))
    # Cull by screen-space bounding box (padded by a pixel); the hits themselves stay exact 3-D tests.
    x, y, _ = p.camera.project(t.nodes)
    tk = tri[keep]
    xs, ys = x[tk], y[tk]
    cand_ptr, cand = _candidates(np.floor(xs.min(axis=1) - 1.5).astype(np.int64),
                                 np.ceil(xs.max(axis=1) + 0.5).astype(np.int64),
                                 np.floor(ys.min(axis=1) - 1.5).astype(np.int64),
                                 np.ceil(ys.max(axis=1) + 0.5).astype(np.int64), p.width, p.height)
    _reference(origin, direction, tri[keep], tri_id[keep], tri_k[keep], t.nodes, p.scalar, mt.kind, mt.owner,
               t.tri_nodes, t.cells, t.normal, t.cell_active,
               mt.cell_grid if len(mt.cell_grid) else np.zeros(1, np.int32), mt.win_order,
               mt.colours if len(mt.colours) else np.zeros((1, 4)), pts, npts, lohi, value, p.transfer_points,
               p.transfer_lo, p.transfer_hi, p.diagonal, cap, cand_ptr, cand, rgba)
    return rgba
