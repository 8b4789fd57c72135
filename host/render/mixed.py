"""The mixed-scene compositor (README "Additional uses" §compositing): several grids with priorities,
polygon surfaces and primitive regions, all peeled by the unchanged unit.

The host keeps every layer of the peel (ids and depths) and composites each pixel's front-to-back
list (a back_to_front peel's list is reversed).  Per pixel it tracks, for every grid g, the cell of
g the ray is in (the far side of the last face that touched g, -1 outside g) and, for every region,
whether the ray is inside (by the outward normal of its last face).  Between two consecutive
layers, the piece [d_k, d_k+1] is composited with:
  - the winning grid w: the grid of highest precedence whose current cell is active;
  - w's segment value (s_a + s_b) / 2, s_a at the face through which the ray entered w's current
    cell and s_b at the next face that touches w (SPEC §5's value, unchanged for one grid);
  - the piece's own length, alpha = 1 - exp(-sigma L / D), D the grids' bounding-box diagonal;
  - the transfer function of the first listed region the ray is inside (with its constant `value`
    if given, which then applies even outside every grid), else the scene's.
A layer on a surface or boundary primitive blends its colour: C += (1 - A) a rgb, A += (1 - A) a.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from host.faces.ids import KIND_COLOUR, KIND_GRID, KIND_REGION, region_arrays
from host.faces.rays import blend, face_hit, far_cell_of_triangle
from host.scene.transfer import transfer


@njit(cache=True)
def _next_touch(m, n, w, faces, kind, cells, cell_grid, svals, fallback):
    for j in range(m, n):
        f = faces[j]
        if kind[f] != KIND_GRID:
            continue
        c0, c1 = cells[f, 0], cells[f, 1]
        if (c0 >= 0 and cell_grid[c0] == w) or (c1 >= 0 and cell_grid[c1] == w):
            return svals[j]
    return fallback


@njit(cache=True)
def composite_stack(ids, depth, reverse, origin, direction, kind, owner, tri_nodes, cells, normal, nodes, scalar,
                    cell_active, cell_grid, win_order, colours, reg_points, reg_npoints, reg_lohi, reg_value,
                    points, lo, hi, diagonal, exact, rgba, counts):
    """Composite every pixel's layer list (ids, depth: (L, H, W)) by the README's mixed-scene rules.

    counts += layers, grid pieces, surface blends, region pieces."""
    L, height, width = ids.shape
    G = win_order.shape[0]
    R = reg_npoints.shape[0]
    faces = np.zeros(L, np.int64)
    dd = np.zeros(L)
    svals = np.zeros(L)
    ks = np.zeros(L, np.int64)
    cur = np.full(max(G, 1), -1, np.int64)
    last_s = np.zeros(max(G, 1))
    inreg = np.zeros(max(R, 1), np.bool_)
    for py in range(height):
        for px in range(width):
            o = origin[py, px]
            dv = direction[py, px]
            norm = math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
            n = 0
            for ll in range(L):
                layer = L - 1 - ll if reverse else ll
                f = ids[layer, py, px]
                if f == 0:
                    continue
                t, s, k = face_hit(o, dv, f, tri_nodes, nodes, scalar)
                d = depth[layer, py, px]
                if exact and not np.isnan(t):
                    d = t
                faces[n] = f
                dd[n] = d
                svals[n] = s
                ks[n] = k
                n += 1
            if n == 0:
                continue
            counts[0] += n
            cur[:] = -1
            inreg[:] = False
            for m in range(n):
                if m > 0:
                    length = abs(dd[m] - dd[m - 1]) * norm
                    w = -1
                    for q in range(G):
                        g = win_order[q]
                        if cur[g] >= 0 and cell_active[cur[g]]:
                            w = g
                            break
                    r = -1
                    for q in range(R):
                        if inreg[q]:
                            r = q
                            break
                    if length > 0.0:
                        if r >= 0 and not np.isnan(reg_value[r]):
                            pts = reg_points[r, :reg_npoints[r]]
                            cr, cg, cb, sigma = transfer(reg_value[r], reg_lohi[r, 0], reg_lohi[r, 1], pts)
                            blend(rgba, py, px, cr, cg, cb, 1.0 - math.exp(-sigma * length / diagonal), True)
                            counts[3] += 1
                        elif w >= 0:
                            sv = 0.5 * (last_s[w] + _next_touch(m, n, w, faces, kind, cells, cell_grid, svals,
                                                                last_s[w]))
                            if r >= 0:
                                pts = reg_points[r, :reg_npoints[r]]
                                cr, cg, cb, sigma = transfer(sv, reg_lohi[r, 0], reg_lohi[r, 1], pts)
                                counts[3] += 1
                            else:
                                cr, cg, cb, sigma = transfer(sv, lo, hi, points)
                                counts[1] += 1
                            blend(rgba, py, px, cr, cg, cb, 1.0 - math.exp(-sigma * length / diagonal), True)
                f = faces[m]
                kd = kind[f]
                if kd == KIND_GRID:
                    far = far_cell_of_triangle(f, ks[m], dv, cells, normal, tri_nodes, nodes)
                    for side in range(2):
                        c = cells[f, side]
                        if c >= 0:
                            g = cell_grid[c]
                            cur[g] = far if (far >= 0 and cell_grid[far] == g) else -1
                            last_s[g] = svals[m]
                elif kd == KIND_COLOUR:
                    j = owner[f]
                    blend(rgba, py, px, colours[j, 0], colours[j, 1], colours[j, 2], colours[j, 3], True)
                    counts[2] += 1
                elif kd == KIND_REGION:
                    r = owner[f]
                    dn = normal[f, 0] * dv[0] + normal[f, 1] * dv[1] + normal[f, 2] * dv[2]
                    inreg[r] = dn < 0.0


@dataclass
class MixedCompositor:
    """The mixed-scene compositor (a `host.render.composite.Compositor`): keeps every layer, composites each
    pixel's list at the end (`finish`)."""

    prepared: object                 # host.render.driver.Prepared of a mixed scene
    depth: object                    # host.render.composite.LayerDepth
    reverse: bool                    # a back_to_front peel: each pixel's list is reversed
    ids: list = field(default_factory=list)
    world: list = field(default_factory=list)
    counts: np.ndarray = field(default_factory=lambda: np.zeros(4, np.int64))
    rgba: np.ndarray | None = None

    def add_layer(self, ids: np.ndarray, stored: np.ndarray) -> None:
        self.ids.append(ids.astype(np.uint32, copy=True))
        self.world.append(np.asarray(self.depth(ids, stored), np.float64).copy())

    def finish(self) -> np.ndarray:
        p = self.prepared
        self.rgba = np.zeros((p.height, p.width, 4))
        if not self.ids:
            return self.rgba
        origin, direction = p.camera.rays()
        t, mt = p.ids.table, p.ids
        pts, npts, lohi, value = region_arrays(mt.regions, p.transfer_lo, p.transfer_hi)
        composite_stack(np.stack(self.ids), np.stack(self.world), self.reverse, origin, direction, mt.kind,
                        mt.owner, t.tri_nodes, t.cells, t.normal, t.nodes, p.scalar, t.cell_active,
                        mt.cell_grid if len(mt.cell_grid) else np.zeros(1, np.int32), mt.win_order,
                        mt.colours if len(mt.colours) else np.zeros((1, 4)), pts, npts, lohi, value,
                        p.transfer_points, p.transfer_lo, p.transfer_hi, p.diagonal,
                        p.scene.render["thickness"] == "exact", self.rgba, self.counts)
        return self.rgba

    def stats(self) -> dict:
        return dict(zip(("layers", "grid_pieces", "surface_blends", "region_pieces"), map(int, self.counts)))
