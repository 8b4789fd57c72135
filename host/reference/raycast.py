"""Reference ray caster in the style of Garrity 1990 ("Raytracing Irregular Volume Data"):
`dzsim render --method raycast` (docs/conventions.md: how closely it agrees with the peel).

This is the baseline the Double Z Item Buffer is measured against (the paper's Background
section): per pixel, the first face comes from ONE classic item-buffer pass (`first_ids`);
after that every ray walks from cell to cell by connectivity.  In the current cell the ray is
intersected with the cell's faces; the face it leaves by is the exit face, and the cell on
the other side of that face is the next cell.  A global search is needed only where the ray
leaves every grid (a boundary face, or a hole): then the nearest boundary face beyond the exit
point re-enters the grid.  That search uses a per-pixel candidate list of boundary faces built
once per image from their screen-space bounding boxes (`Camera.project`), followed by exact
ray-triangle tests, so no peel pass is used.

Shared with the peel (by definition, so both render the same image):
  - the face tables (`host.faces.table.FaceTable`: ids, triangles, cells, normals, seams, blanking),
  - the camera and its rays (`host.render.camera`; the ray parameter t is the SPEC §4 depth because
    dot(direction, view) = 1),
  - the optical model (`host.render.composite`: `ray_triangle`, `far_cell`, `segment` with its
    `transfer` and `blend`; `face_hit` for a first face the exact ray just misses).  Each cell
    segment gets the mean of its two end values, length L = |t_exit - t_entry| |direction| in
    world units, alpha = 1 - exp(-sigma L / D) with D = 2 camera.radius the bounding-box
    diagonal (SPEC §5).
Independent of the peel: the ORDERING.  Which faces a ray crosses, and in what order, comes from
the cell walk here and from the Z compares there; agreement of the two images is the check.

Units: node coordinates and lengths in world units, t in depth units (= world units along the
view vector), barycentric tolerances dimensionless.  The image is premultiplied RGBA, float64,
on transparent black; row 0 at the top.

Robustness: faces are handled triangle by triangle (a non-planar quad is two triangles and a ray
can cross both, leaving a cell through the face it entered by).  A triangle is hit when all three
barycentric weights are >= -tol (tol = 1e-9, dimensionless, hence relative to the triangle).
Among the triangles of the current cell's faces, except the entry triangle (and the entry face's
seam twin), the exit is the nearest hit with t > t_entry + eps (eps = 1e-9 D); hits within eps
of t_entry (the ray enters at an edge or vertex, or across a quad's diagonal) are used only when
nothing lies beyond, as a zero-length step.  If no triangle passes, the one beyond t_entry that
the ray misses by the least is taken when its weights are >= -1e-3 (`loose_exits`); failing that
the cell is `lost`.  A ray exactly along an edge or through a vertex can circle the cells around it
in zero-length steps (each cell's exit lies at its entry depth); after STALL_STEPS such steps in a
row, or in a lost cell, the ray is degenerate: it is cast again from the start, its origin and
direction moved 1e-4 of a pixel on the screen (then 1e-3; `nudged`), its first face found by the
re-entry search.  A ray still degenerate after both goes on by re-entry search beyond that point
(`degenerate`).  The next cell is the exit face's other cell (topology, not the normal), or, across
a non-conforming seam (`FaceTable.partners`), the cell of the partner face the exit point lies in.
The first face and re-entry faces decide the cell they lead into with the normal of the triangle
actually hit (oriented like the face normal), which is `far_cell` for planar faces.  Every walk is
capped at `max_steps` steps (default 4 * cells + 16; `gave_up`).  Overlapping grids are not
interleaved: the walk stays in the grid it is in until it leaves it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from host.faces.rays import face_hit, far_cell, far_cell_of_triangle, ray_triangle, seam_partner, segment
from host.faces.table import equal_rows, face_corners, sorted_corners
from hwsim.kernels import parallel_kernel

TOL = 1e-9          # barycentric tolerance of the bounded ray-face test (dimensionless)
LOOSE_TOL = 1e-3    # rescue tolerance when no face of a cell passes the strict test
EPS_REL = 1e-9      # t tolerance, as a fraction of the bounding-box diagonal

STALL_STEPS = 64     # zero-length steps in a row that mark a ray circling an edge or a vertex
NUDGE_PIXELS = (1e-4, 1e-3)           # restart offsets of a degenerate ray, in pixels
NUDGE_X, NUDGE_Y = 0.7548776662, 0.5698402910   # the offset's direction on screen (no lattice aligns with it)

COUNTERS = ("rays", "rays_hit", "cells_stepped", "exit_tests", "reentry_searches", "reentry_tests",
            "interpolations", "segments", "empty_segments", "gave_up", "lost", "loose_exits", "nudged",
            "degenerate")
(_RAYS, _HIT, _CELLS, _EXIT_TESTS, _RE_SEARCH, _RE_TESTS, _INTERP, _SEGS, _EMPTY, _GAVE_UP, _LOST,
 _LOOSE, _NUDGED, _DEGENERATE) = range(len(COUNTERS))


# ---------------------------------------------------------------- tables (numpy, once per grid / image)


def seam_twins(faces) -> np.ndarray:
    """(n_ids,) the coincident partner of each seam-joined face, -1 for none.

    Seam joining (SPEC §5) leaves both faces of a coincident pair with the same two cells; a cell
    walk must treat them as one face.  Partners are faces with the same corner coordinates (bit for
    bit) and the same pair of cells.
    """
    twin = np.full(faces.n_ids, -1, np.int64)
    cells = faces.cells
    cand = np.flatnonzero(faces.valid & (cells[:, 0] >= 0) & (cells[:, 1] >= 0))
    if faces.seam_faces == 0 or len(cand) < 2:
        return twin
    corners = sorted_corners(faces.nodes, face_corners(faces.tri_nodes)[cand])
    keyed = np.concatenate([corners, np.sort(cells[cand], axis=1).astype(np.float64)], axis=1)
    order, first = equal_rows(keyed)
    pair = first[:-1][np.diff(first) == 2]           # each pair group's first row in `order`
    a, b = cand[order[pair]], cand[order[pair + 1]]
    twin[a], twin[b] = b, a
    return twin


def cell_faces(faces, twin: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """CSR cell -> faces table: (ptr (n_cells + 1,), face ids); a seam pair is listed once (the lower id)."""
    if twin is None:
        twin = seam_twins(faces)
    n_cells = len(faces.cell_active)
    ids = np.flatnonzero(faces.valid)
    ids = ids[(twin[ids] < 0) | (ids < twin[ids])]
    c = faces.cells[ids]
    cell = np.concatenate([c[:, 0], c[:, 1]])
    fid = np.concatenate([ids, ids])
    keep = cell >= 0
    # A face whose two sides are the same cell (never in a sane grid) is listed once.
    dup = np.concatenate([np.zeros(len(ids), bool), c[:, 1] == c[:, 0]])
    keep &= ~dup
    cell, fid = cell[keep], fid[keep]
    order = np.lexsort((fid, cell))
    ptr = np.zeros(n_cells + 1, np.int64)
    np.cumsum(np.bincount(cell, minlength=n_cells), out=ptr[1:])
    return ptr, fid[order].astype(np.int64)


def boundary_face_ids(faces) -> np.ndarray:
    """Ids of boundary faces: valid faces with -1 on one side (after seam joining)."""
    return np.flatnonzero(faces.valid & ((faces.cells[:, 0] < 0) | (faces.cells[:, 1] < 0))).astype(np.int64)


@njit(cache=True)
def _bin_faces(ids, x0, x1, y0, y1, width, height):
    """CSR pixel -> candidate faces from per-face pixel bounding boxes [x0, x1] x [y0, y1] (inclusive)."""
    n_pix = width * height
    ptr = np.zeros(n_pix + 1, np.int64)
    for f in range(len(ids)):
        for py in range(y0[f], y1[f] + 1):
            for px in range(x0[f], x1[f] + 1):
                ptr[py * width + px + 1] += 1
    for p in range(n_pix):
        ptr[p + 1] += ptr[p]
    fill = ptr[:-1].copy()
    out = np.empty(ptr[n_pix], np.int64)
    for f in range(len(ids)):
        for py in range(y0[f], y1[f] + 1):
            for px in range(x0[f], x1[f] + 1):
                p = py * width + px
                out[fill[p]] = ids[f]
                fill[p] += 1
    return ptr, out


def boundary_candidates(faces, camera, pad: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel candidate boundary faces, CSR over pixel index py * width + px.

    A face is a candidate at every pixel whose centre lies in the screen bounding box of its
    projected corners widened by `pad` pixels (the projection of a planar triangle is the triangle
    of its projected corners in both projections, so the box is conservative).
    """
    ids = boundary_face_ids(faces)
    width, height = camera.width, camera.height
    if len(ids) == 0:
        return np.zeros(width * height + 1, np.int64), np.zeros(0, np.int64)
    q = face_corners(faces.tri_nodes)[ids]
    sx, sy, _ = camera.project(faces.nodes)
    cx = np.where(q >= 0, sx[np.maximum(q, 0)], np.nan)
    cy = np.where(q >= 0, sy[np.maximum(q, 0)], np.nan)
    xmin, xmax = np.nanmin(cx, axis=1), np.nanmax(cx, axis=1)
    ymin, ymax = np.nanmin(cy, axis=1), np.nanmax(cy, axis=1)
    # pixel px's centre is px + 1/2: px in [ceil(xmin - pad - 1/2), floor(xmax + pad - 1/2)]
    x0 = np.clip(np.ceil(xmin - pad - 0.5), 0, width).astype(np.int64)
    x1 = np.clip(np.floor(xmax + pad - 0.5), -1, width - 1).astype(np.int64)
    y0 = np.clip(np.ceil(ymin - pad - 0.5), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(ymax + pad - 0.5), -1, height - 1).astype(np.int64)
    return _bin_faces(ids, x0, x1, y0, y1, width, height)


# ---------------------------------------------------------------- kernels

@njit(cache=True)
def ray_tri_bounded(o, dvec, face, k, tri_nodes, nodes):
    """The ray against triangle k of a face: (t, inside, u, v); t = nan when parallel or no such triangle.

    P = (1-u-v) a + u b + v c; inside = min(1-u-v, u, v) (the hit is in the triangle when
    inside >= -tol).
    """
    a = tri_nodes[face, k, 0]
    if a < 0:
        return np.nan, -np.inf, 0.0, 0.0
    t, u, v = ray_triangle(o, dvec, nodes[a], nodes[tri_nodes[face, k, 1]], nodes[tri_nodes[face, k, 2]])
    if np.isnan(t):
        return np.nan, -np.inf, 0.0, 0.0
    return t, min(1.0 - u - v, min(u, v)), u, v


@njit(cache=True)
def ray_face_bounded(o, dvec, face, tri_nodes, nodes, tol=TOL, t_min=-np.inf):
    """Nearest bounded hit of the ray on a face beyond t_min: (t, k, u, v); t = nan when it misses.

    Both triangles are tested (a folded quad can be crossed twice); a triangle is hit when all three
    barycentric weights are >= -tol.
    """
    best_t, best_k, best_u, best_v = np.nan, -1, 0.0, 0.0
    for k in range(2):
        t, inside, u, v = ray_tri_bounded(o, dvec, face, k, tri_nodes, nodes)
        if not np.isnan(t) and inside >= -tol and t > t_min and not (t >= best_t):
            best_t, best_k, best_u, best_v = t, k, u, v
    return best_t, best_k, best_u, best_v


@njit(cache=True, inline="always")
def _face_scalar(face, k, u, v, tri_nodes, scalar):
    """Scalar at barycentric (u, v) of triangle k of a face, weights clamped to the triangle (as `face_hit`)."""
    uu, vv, ww = max(u, 0.0), max(v, 0.0), max(1.0 - u - v, 0.0)
    tot = uu + vv + ww
    a, b, c = tri_nodes[face, k, 0], tri_nodes[face, k, 1], tri_nodes[face, k, 2]
    return (ww * scalar[a] + uu * scalar[b] + vv * scalar[c]) / tot


@njit(cache=True)
def _find_exit(o, dv, cur, entry, entry_k, t_in, cell_ptr, cell_face, twin, tri_nodes, nodes, tol, loose, eps,
               counts):
    """Exit triangle of cell `cur` for a ray that entered through triangle entry_k of face `entry` at t_in.

    Returns (face, k, t, u, v), face = -1 when none.  Nearest bounded hit beyond t_in + eps; else the
    most-inside hit within eps of t_in (a zero-length pass at an edge or vertex); else the hit beyond
    t_in that misses by the least, if by less than `loose` (counted in loose_exits).
    """
    entry_twin = twin[entry] if entry >= 0 else -1
    far_f, far_k, far_t, far_u, far_v = -1, -1, np.inf, 0.0, 0.0
    near_f, near_k, near_t, near_in, near_u, near_v = -1, -1, np.nan, -np.inf, 0.0, 0.0
    res_f, res_k, res_t, res_in, res_u, res_v = -1, -1, np.nan, -np.inf, 0.0, 0.0
    for q in range(cell_ptr[cur], cell_ptr[cur + 1]):
        g = cell_face[q]
        if g == entry_twin:
            continue
        for k in range(2):
            if tri_nodes[g, k, 0] < 0 or (g == entry and k == entry_k):
                continue
            t, inside, u, v = ray_tri_bounded(o, dv, g, k, tri_nodes, nodes)
            counts[_EXIT_TESTS] += 1
            if np.isnan(t) or t < t_in - eps:
                continue
            if inside >= -tol:
                if t > t_in + eps:
                    if t < far_t:
                        far_f, far_k, far_t, far_u, far_v = g, k, t, u, v
                elif inside > near_in:
                    near_f, near_k, near_t, near_in, near_u, near_v = g, k, t, inside, u, v
            elif t > t_in + eps and inside > res_in:
                res_f, res_k, res_t, res_in, res_u, res_v = g, k, t, inside, u, v
    if far_f >= 0:
        return far_f, far_k, far_t, far_u, far_v
    if near_f >= 0:
        return near_f, near_k, near_t, near_u, near_v
    if res_f >= 0 and res_in >= -loose:
        counts[_LOOSE] += 1
        return res_f, res_k, res_t, res_u, res_v
    return -1, -1, np.nan, 0.0, 0.0


@njit(cache=True)
def _find_reentry(o, dv, pix, left, left_k, t_out, cand_ptr, cand_face, tri_nodes, cells, normal, nodes, tol, eps,
                  counts):
    """Nearest boundary triangle beyond t_out - eps through which the ray enters a cell: (face, k, t, u, v, cell).

    (left, left_k) is the triangle the ray just left by (skipped), and triangles the ray would leave
    through are skipped too, so an entering triangle at the exit depth itself is found: a boundary
    face overlapping the exit face in its plane (a seam whose diagonals differ, SPEC §5's mesh defect).
    Candidates come from the pixel's list; face = -1 when none.
    """
    best_f, best_k, best_t, best_u, best_v, best_c = -1, -1, np.inf, 0.0, 0.0, -1
    for q in range(cand_ptr[pix], cand_ptr[pix + 1]):
        g = cand_face[q]
        for k in range(2):
            if tri_nodes[g, k, 0] < 0 or (g == left and k == left_k):
                continue
            t, inside, u, v = ray_tri_bounded(o, dv, g, k, tri_nodes, nodes)
            counts[_RE_TESTS] += 1
            if np.isnan(t) or inside < -tol or not (t > t_out - eps) or t >= best_t:
                continue
            c = far_cell_of_triangle(g, k, dv, cells, normal, tri_nodes, nodes)
            if c < 0:
                continue                  # a triangle the ray would leave through: not a re-entry
            best_f, best_k, best_t, best_u, best_v, best_c = g, k, t, u, v, c
    return best_f, best_k, best_t, best_u, best_v, best_c


@njit(cache=True)
def _walk(o, dv, face, pix, tri_nodes, cells, normal, nodes, cell_active, scalar, cell_scalar, cell_ptr, cell_face,
          twin, partner_ptr, partner_face, cand_ptr, cand_face, max_steps, tol, loose, eps, restart, seg_s0, seg_s1,
          seg_len, counts):
    """One ray's cell walk from its first face; fills seg_* and returns (segments, degenerate).

    degenerate: the walk met a configuration it cannot step through: a cell with no exit face, or
    STALL_STEPS zero-length steps in a row (a ray running exactly along an edge or through a vertex,
    circling the cells around it).  With `restart` the walk stops there (the caller restarts the ray
    nudged, `_cast`); without, it goes on by re-entry search beyond that point.
    """
    norm = math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
    # The first face: its nearest bounded triangle hit; else (the rasterizer covered a pixel the
    # exact ray just misses) `face_hit`'s clamped hit on the triangle it is most inside of.  A nudged
    # ray (face = -1) finds its first face by the re-entry search instead.
    entry, entry_k = face, -1
    s = 0.0
    cur = -1
    t = -np.inf
    if face >= 0:
        counts[_INTERP] += 1
        t, k, u, v = ray_face_bounded(o, dv, face, tri_nodes, nodes, tol, -np.inf)
        if not np.isnan(t):
            entry_k = k
            s = _face_scalar(face, k, u, v, tri_nodes, scalar)
            cur = far_cell_of_triangle(face, k, dv, cells, normal, tri_nodes, nodes)
        else:
            t, s, _ = face_hit(o, dv, face, tri_nodes, nodes, scalar)
            cur = far_cell(face, dv, cells, normal)
            if np.isnan(t):           # parallel to the first face: find the grid by search
                cur = -1
                t = -np.inf
    n_seg = 0
    steps = 0
    stall = 0
    degenerate = False
    while True:
        if steps >= max_steps:
            counts[_GAVE_UP] += 1
            break
        steps += 1
        if cur < 0:
            counts[_RE_SEARCH] += 1
            g, gk, tg, ug, vg, cg = _find_reentry(o, dv, pix, entry, entry_k, t, cand_ptr, cand_face,
                                                  tri_nodes, cells, normal, nodes, tol, eps, counts)
            if g < 0:
                break
            if not np.isinf(t):
                counts[_EMPTY] += 1   # the gap between the grids
            counts[_INTERP] += 1
            t, s, entry, entry_k, cur = tg, _face_scalar(g, gk, ug, vg, tri_nodes, scalar), g, gk, cg
            continue
        counts[_CELLS] += 1
        x, xk, tx, ux, vx = _find_exit(o, dv, cur, entry, entry_k, t, cell_ptr, cell_face, twin,
                                       tri_nodes, nodes, tol, loose, eps, counts)
        stall = stall + 1 if x >= 0 and tx <= t + eps else 0
        if x < 0 or stall > STALL_STEPS:
            if x < 0:
                counts[_LOST] += 1
            if restart:
                return n_seg, True
            degenerate = True
            stall = 0
            cur = -1                  # go on by re-entry search beyond the entry point
            continue
        sx = _face_scalar(x, xk, ux, vx, tri_nodes, scalar)
        counts[_INTERP] += 1
        if cell_active[cur]:
            seg_s0[n_seg] = s if len(cell_scalar) == 0 else cell_scalar[cur]
            seg_s1[n_seg] = sx if len(cell_scalar) == 0 else cell_scalar[cur]
            seg_len[n_seg] = abs(tx - t) * norm
            n_seg += 1
        else:
            counts[_EMPTY] += 1
        nxt = cells[x, 1] if cells[x, 0] == cur else cells[x, 0]
        if nxt == cur:
            nxt = -1
        if nxt < 0 and partner_ptr[x + 1] > partner_ptr[x]:      # across a non-conforming seam
            g, gk, c = seam_partner(o, dv, x, partner_ptr, partner_face, cells, tri_nodes, nodes)
            if c >= 0:
                x, xk, nxt = g, gk, c
        t, s, entry, entry_k, cur = tx, sx, x, xk, nxt
    return n_seg, degenerate


@njit(cache=True)
def _cast(origin, direction, first_ids, tri_nodes, cells, normal, nodes, cell_active, scalar, cell_scalar, points,
          lo, hi, diagonal, cell_ptr, cell_face, twin, partner_ptr, partner_face, cand_ptr, cand_face, front_to_back,
          max_steps, tol, loose, eps, rgba, counts, row0, row1):
    """Cast the rays of image rows row0 .. row1 - 1 (the arrays hold the whole image: a degenerate ray is
    nudged towards its neighbours on the next row and column)."""
    height, width = first_ids.shape
    seg_s0 = np.empty(max_steps + 1)
    seg_s1 = np.empty(max_steps + 1)
    seg_len = np.empty(max_steps + 1)
    o = np.empty(3)
    dv = np.empty(3)
    for py in range(row0, row1):
        for px in range(width):
            counts[_RAYS] += 1
            face = np.int64(first_ids[py, px])
            if face == 0:
                continue
            counts[_HIT] += 1
            # Screen steps of the ray (one pixel right, one down) for nudging a degenerate ray.
            qx = px + 1 if px + 1 < width else px - 1
            qy = py + 1 if py + 1 < height else py - 1
            n_nudges = len(NUDGE_PIXELS) if width * height > 1 else 0
            for attempt in range(n_nudges + 1):
                f = 0.0 if attempt == 0 else NUDGE_PIXELS[attempt - 1]
                for c in range(3):
                    o[c] = origin[py, px, c] + f * (NUDGE_X * (origin[py, qx, c] - origin[py, px, c])
                                                    + NUDGE_Y * (origin[qy, px, c] - origin[py, px, c]))
                    dv[c] = direction[py, px, c] + f * (NUDGE_X * (direction[py, qx, c] - direction[py, px, c])
                                                        + NUDGE_Y * (direction[qy, px, c] - direction[py, px, c]))
                first = face if attempt == 0 else -1
                n_seg, degenerate = _walk(o, dv, first, py * width + px, tri_nodes, cells, normal, nodes, cell_active,
                                          scalar, cell_scalar, cell_ptr, cell_face, twin, partner_ptr, partner_face,
                                          cand_ptr, cand_face, max_steps, tol, loose, eps, attempt < n_nudges,
                                          seg_s0, seg_s1, seg_len, counts)
                if not degenerate:
                    break
                if attempt < n_nudges:
                    counts[_NUDGED] += 1
            if degenerate:
                counts[_DEGENERATE] += 1
            counts[_SEGS] += n_seg
            # composite the ray's segments: in order front to back, or reversed with the over operator
            for i in range(n_seg):
                j = i if front_to_back else n_seg - 1 - i
                segment(rgba, py, px, seg_s0[j], seg_s1[j], seg_len[j], lo, hi, points, diagonal, front_to_back)


@parallel_kernel
def _cast_rows(origin, direction, first_ids, tri_nodes, cells, normal, nodes, cell_active, scalar, cell_scalar,
               points, lo, hi, diagonal, cell_ptr, cell_face, twin, partner_ptr, partner_face, cand_ptr, cand_face,
               front_to_back, max_steps, tol, loose, eps, rgba, counts):
    """`_cast` over all rows in parallel (numba prange), one row per call; counters summed at the end."""
    height = first_ids.shape[0]
    row_counts = np.zeros((height, counts.shape[0]), np.int64)
    for py in prange(height):
        _cast(origin, direction, first_ids, tri_nodes, cells, normal, nodes, cell_active, scalar, cell_scalar, points,
              lo, hi, diagonal, cell_ptr, cell_face, twin, partner_ptr, partner_face, cand_ptr, cand_face,
              front_to_back, max_steps, tol, loose, eps, rgba, row_counts[py], py, py + 1)
    for j in range(counts.shape[0]):
        counts[j] += row_counts[:, j].sum()


@parallel_kernel
def _first_hits(origin, direction, tri_nodes, nodes, cand_ptr, cand_face, tol, out):
    """Nearest boundary face per pixel (bounded test), for scenes where no item buffer is at hand."""
    height, width = out.shape
    for py in prange(height):
        for px in range(width):
            o = origin[py, px]
            dv = direction[py, px]
            pix = py * width + px
            best, best_t = 0, np.inf
            for q in range(cand_ptr[pix], cand_ptr[pix + 1]):
                g = cand_face[q]
                t, k, u, v = ray_face_bounded(o, dv, g, tri_nodes, nodes, tol, -np.inf)
                if not np.isnan(t) and t < best_t:
                    best, best_t = g, t
            out[py, px] = best


# ---------------------------------------------------------------- API

def first_hits(faces, camera, tol: float = TOL) -> np.ndarray:
    """(H, W) uint32: the nearest boundary face per pixel by exact ray tests (0 = none).

    A stand-in for the classic item-buffer pass where the simulated unit is not used (tests,
    timing scripts).  For grids that do not overlap the nearest face is always a boundary face;
    pixel-edge decisions can differ from the rasterizer's watertight rule.
    """
    origin, direction = camera.rays()
    cand_ptr, cand_face = boundary_candidates(faces, camera)
    out = np.zeros((camera.height, camera.width), np.uint32)
    _first_hits(origin, direction, faces.tri_nodes, faces.nodes, cand_ptr, cand_face, tol, out)
    return out


def raycast(faces, camera, scalar: np.ndarray, points: np.ndarray, lo: float, hi: float,
            first_ids: np.ndarray | None, front_to_back: bool = True, max_steps: int | None = None,
            tol: float = TOL, cell_scalar: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Ray cast one image by cell stepping (Garrity 1990); returns ((H, W, 4) premultiplied RGBA, counters).

    faces: `host.faces.table.FaceTable`; camera: `host.render.camera.Camera`; scalar: (N,) node values;
    points: (P, 5) transfer points (t, r, g, b, sigma) over [lo, hi]; first_ids: (H, W) uint32,
    the item buffer of one classic item-buffer pass (nearest face id per pixel, 0 = background),
    or None to find it with `first_hits`.  front_to_back=False composites the same segments back
    to front with the over operator (equal to front-to-back within rounding).  cell_scalar: (n_cells,)
    a constant value per cell (a VTK cell array) that replaces the segments' mean node values.

    Counters (ints):
      rays             pixels processed (H * W)
      rays_hit         pixels with a first face (first_ids != 0)
      cells_stepped    cells entered (each cell visit of each ray, blanked cells included)
      exit_tests       ray-triangle tests made while looking for exit faces (all faces of the current
                       cell but the entry face, 1 or 2 triangles each): the per-cell "ray stepping" work
      reentry_searches searches for a boundary face after the ray left every grid (one per exit to
                       the outside, including the final one that finds nothing)
      reentry_tests    ray-triangle tests made by those searches (over the pixel's candidate list)
      interpolations   scalar interpolations at hit points: the first face, every exit face and every
                       re-entry face
      segments         segments composited (active cells): the shading / compositing work
      empty_segments   segments in blanked cells plus gaps crossed between grids (nothing composited)
      gave_up          rays abandoned after `max_steps` steps (default 4 * cells + 16)
      lost             cells in which no exit face was found even with the loose tolerance
      loose_exits      exits found only with the loose tolerance (barycentric weights >= -1e-3)
      nudged           restarts of degenerate rays (a lost cell, or STALL_STEPS zero-length steps in a
                       row), each moved by NUDGE_PIXELS on the screen
      degenerate       rays still degenerate after every nudge (they go on by re-entry search)
    Stepping work = exit_tests + reentry_tests; interpolation + shading work = interpolations +
    segments.  (The first face's own two triangle tests belong to the item-buffer pass and are in
    neither.)  These feed the paper's "ordering < 1/10 of stepping" comparison.
    """
    if first_ids is None:
        first_ids = first_hits(faces, camera, tol)
    first_ids = np.ascontiguousarray(first_ids, dtype=np.uint32)
    if first_ids.shape != (camera.height, camera.width):
        raise ValueError(f"first_ids has shape {first_ids.shape}, expected {(camera.height, camera.width)}")
    scalar = np.ascontiguousarray(scalar, dtype=np.float64)
    points = np.ascontiguousarray(points, dtype=np.float64)
    n_cells = len(faces.cell_active)
    if max_steps is None:
        max_steps = 4 * n_cells + 16
    origin, direction = camera.rays()
    diagonal = 2.0 * camera.radius
    twin = seam_twins(faces)
    cell_ptr, cell_face = cell_faces(faces, twin)
    cand_ptr, cand_face = boundary_candidates(faces, camera)
    partner_ptr, partner_face = faces.partners()
    cell_scalar = np.zeros(0) if cell_scalar is None else np.ascontiguousarray(cell_scalar, dtype=np.float64)
    rgba = np.zeros((camera.height, camera.width, 4))
    counts = np.zeros(len(COUNTERS), np.int64)
    _cast_rows(origin, direction, first_ids, faces.tri_nodes, faces.cells, faces.normal, faces.nodes,
               np.ascontiguousarray(faces.cell_active), scalar, cell_scalar, points, float(lo), float(hi), diagonal,
               cell_ptr, cell_face, twin, partner_ptr, partner_face, cand_ptr, cand_face, bool(front_to_back),
               int(max_steps), float(tol), LOOSE_TOL, EPS_REL * diagonal, rgba, counts)
    return rgba, dict(zip(COUNTERS, map(int, counts)))
