"""The Garrity-style reference ray caster (host/reference/raycast.py) against analytic images and an
independent brute-force ordering (every ray-triangle hit over all faces, sorted by depth)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from host.render.camera import make_camera
from host.faces.table import face_table
from host.geometry.grid import StructuredBlock, StructuredGrid, UnstructuredGrid
from host.reference.raycast import COUNTERS, first_hits, raycast

W = H = 24


# ---------------------------------------------------------------- grids

def box_block(xs, ys, zs) -> StructuredBlock:
    """A rectilinear block with node coordinates xs, ys, zs (i fastest)."""
    z, y, x = np.meshgrid(zs, ys, xs, indexing="ij")
    xyz = np.column_stack([x.ravel(), y.ravel(), z.ravel()]).astype(np.float64)
    return StructuredBlock((len(xs), len(ys), len(zs)), xyz)


def structured(*blocks) -> StructuredGrid:
    return StructuredGrid(tuple(blocks))


def cube_tets() -> UnstructuredGrid:
    """The unit cube split into 6 tetrahedra around the diagonal from (0,0,0) to (1,1,1)."""
    corners = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
                       np.float64)
    tets = np.array([(0, 1, 2, 6), (0, 1, 5, 6), (0, 3, 2, 6), (0, 3, 7, 6), (0, 4, 5, 6), (0, 4, 7, 6)], np.int64)
    # VTK tetra orientation does not matter to the face tables; keep it positive anyway.
    for t in tets:
        a, b, c, d = corners[t]
        if np.dot(np.cross(b - a, c - a), d - a) < 0:
            t[[1, 2]] = t[[2, 1]]
    return UnstructuredGrid(corners, (("tetra", tets),))


XS = np.array([0.0, 0.3, 1.0])
YS = np.array([0.0, 0.45, 1.0])
ZS = np.array([0.0, 0.6, 1.0])


# ---------------------------------------------------------------- independent references (numpy / python)

def all_hits(faces, o, d, tol=1e-9):
    """Every bounded ray-triangle hit over all faces: list of (t, face, k, u, v), sorted by t."""
    ids = np.flatnonzero(faces.valid)
    tri = faces.tri_nodes[ids]                                # (F, 2, 3)
    out = []
    for k in range(2):
        ok = tri[:, k, 0] >= 0
        f = ids[ok]
        p0, p1, p2 = (faces.nodes[tri[ok, k, m]] for m in range(3))
        e1, e2 = p1 - p0, p2 - p0
        h = np.cross(d, e2)
        a = np.einsum("ij,ij->i", e1, h)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / a
            s = o - p0
            u = inv * np.einsum("ij,ij->i", s, h)
            q = np.cross(s, e1)
            v = inv * (q @ d)
            t = inv * np.einsum("ij,ij->i", e2, q)
            good = (a != 0) & (u >= -tol) & (v >= -tol) & (1 - u - v >= -tol)
        out += [(t[i], int(f[i]), k, u[i], v[i]) for i in np.flatnonzero(good)]
    out.sort()
    return out


def brute_first_ids(faces, cam):
    """The nearest face per pixel over all faces (a brute-force classic item buffer)."""
    origin, direction = cam.rays()
    ids = np.zeros((cam.height, cam.width), np.uint32)
    for py in range(cam.height):
        for px in range(cam.width):
            hits = all_hits(faces, origin[py, px], direction[py, px])
            if hits:
                ids[py, px] = hits[0][1]
    return ids


def hit_scalar(faces, scalar, f, k, u, v):
    a, b, c = faces.tri_nodes[f, k]
    return (1 - u - v) * scalar[a] + u * scalar[b] + v * scalar[c]


def brute_image(faces, cam, scalar, points, lo, hi):
    """Sort all hits by depth; each gap between consecutive hits lies in the far cell of the nearer face."""
    origin, direction = cam.rays()
    diag = 2 * cam.radius
    img = np.zeros((cam.height, cam.width, 4))
    for py in range(cam.height):
        for px in range(cam.width):
            o, d = origin[py, px], direction[py, px]
            hits = all_hits(faces, o, d)
            C, A = np.zeros(3), 0.0
            for (t0, f0, k0, u0, v0), (t1, f1, k1, u1, v1) in zip(hits, hits[1:]):
                cell = faces.cells[f0, 1] if np.dot(faces.normal[f0], d) > 0 else faces.cells[f0, 0]
                if cell < 0 or not faces.cell_active[cell]:
                    continue
                s = 0.5 * (hit_scalar(faces, scalar, f0, k0, u0, v0) + hit_scalar(faces, scalar, f1, k1, u1, v1))
                r, g, b, sigma = transfer_np(s, lo, hi, points)
                alpha = 1 - math.exp(-sigma * (t1 - t0) * np.linalg.norm(d) / diag)
                C += (1 - A) * alpha * np.array([r, g, b])
                A += (1 - A) * alpha
            img[py, px, :3], img[py, px, 3] = C, A
    return img


def transfer_np(s, lo, hi, points):
    t = 0.0 if hi == lo else min(max((s - lo) / (hi - lo), 0.0), 1.0)
    return tuple(np.interp(t, points[:, 0], points[:, c]) for c in range(1, 5))


def setup(grids, azimuth=0.0, elevation=0.0, projection="orthographic", size=W):
    faces = face_table(grids)
    cam = make_camera(faces.nodes, projection, azimuth, elevation, 30.0, size, size)
    return faces, cam


CONST = np.array([[0.0, 0.2, 0.4, 0.6, 5.0], [1.0, 0.2, 0.4, 0.6, 5.0]])
RAMP = np.array([[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.25, 10.0]])


# ---------------------------------------------------------------- tests

def test_homogeneous_slab_matches_beer_lambert():
    grid = structured(box_block([0.0, 0.13, 0.4], YS, ZS))
    faces, cam = setup([grid])                       # azimuth 0, elevation 0: rays along -x
    ids = brute_first_ids(faces, cam)
    scalar = np.full(len(faces.nodes), 0.5)
    img, c = raycast(faces, cam, scalar, CONST, 0.0, 1.0, ids)
    covered = ids > 0
    # the slab's 1 x 1 face, centred, covers the pixel centres within +-0.5 of the centre in u and w
    u = (np.arange(W) + 0.5 - W / 2) * cam.pixel_size
    inside = np.abs(u) < 0.5
    assert covered.sum() == inside.sum() ** 2 > 0
    D = 2 * cam.radius
    alpha = 1 - math.exp(-5.0 * 0.4 / D)
    np.testing.assert_allclose(img[covered, 3], alpha, rtol=0, atol=1e-12)
    np.testing.assert_allclose(img[covered, :3], np.broadcast_to(alpha * np.array([0.2, 0.4, 0.6]), (covered.sum(), 3)),
                               rtol=0, atol=1e-12)
    assert np.all(img[~covered] == 0)
    assert c["rays"] == W * H and c["rays_hit"] == covered.sum()
    assert c["gave_up"] == 0 and c["lost"] == 0


def test_linear_field_matches_piecewise_integral():
    grid = structured(box_block(XS, YS, ZS))
    faces, cam = setup([grid])
    scalar = faces.nodes[:, 0].copy()                # f = x
    ids = brute_first_ids(faces, cam)
    img, _ = raycast(faces, cam, scalar, RAMP, 0.0, 1.0, ids)
    # rays run along -x: cell [0.3, 1] then [0, 0.3]; each segment takes the mean of its end values
    D = 2 * cam.radius
    C, A = np.zeros(3), 0.0
    for x0, x1 in ((1.0, 0.3), (0.3, 0.0)):
        s = 0.5 * (x0 + x1)
        alpha = 1 - math.exp(-10.0 * s * (x0 - x1) / D)
        C += (1 - A) * alpha * np.array([s, s / 2, s / 4])
        A += (1 - A) * alpha
    covered = ids > 0
    assert covered.sum() > 0
    np.testing.assert_allclose(img[covered, :3], np.broadcast_to(C, (covered.sum(), 3)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(img[covered, 3], A, rtol=0, atol=1e-12)


@pytest.mark.parametrize("projection, azimuth, elevation", [("orthographic", 33.0, 21.0),
                                                            ("perspective", 200.0, -37.0)])
def test_oblique_views_match_brute_force_ordering(projection, azimuth, elevation):
    grids = {"hex": [structured(box_block(XS, YS, ZS))],
             "hole": [structured(box_block([0.0, 0.3], YS, ZS), box_block([0.7, 1.0], YS, ZS))],
             "tets": [cube_tets()]}
    for name, g in grids.items():
        faces, cam = setup(g, azimuth, elevation, projection, 16)
        scalar = faces.nodes @ np.array([0.7, -0.2, 0.4]) + 0.2
        ids = brute_first_ids(faces, cam)
        img, c = raycast(faces, cam, scalar, RAMP, 0.0, 1.0, ids)
        ref = brute_image(faces, cam, scalar, RAMP, 0.0, 1.0)
        assert (ref[..., 3] > 0).sum() > 20, name
        np.testing.assert_allclose(img, ref, rtol=0, atol=1e-12, err_msg=name)
        assert c["gave_up"] == 0 and c["lost"] == 0 and c["loose_exits"] == 0, name
        np.testing.assert_array_equal(first_hits(faces, cam), ids, err_msg=name)


def test_hole_composites_both_blocks_and_not_the_gap():
    grid = structured(box_block([0.0, 0.1, 0.3], YS, ZS), box_block([0.7, 1.0], YS, ZS))
    faces, cam = setup([grid])
    ids = brute_first_ids(faces, cam)
    img, c = raycast(faces, cam, np.full(len(faces.nodes), 0.5), CONST, 0.0, 1.0, ids)
    covered = ids > 0
    D = 2 * cam.radius
    two_slabs = 1 - math.exp(-5.0 * 0.3 / D) * math.exp(-5.0 * 0.3 / D)
    one_gap_wide = 1 - math.exp(-5.0 * 0.7 / D)      # what a caster that filled the gap would give
    assert covered.sum() > 0
    np.testing.assert_allclose(img[covered, 3], two_slabs, rtol=0, atol=1e-12)
    assert abs(two_slabs - one_gap_wide) > 1e-3
    # every hit ray re-enters once (the gap) and searches once more at the far side
    assert c["reentry_searches"] == 2 * c["rays_hit"] > 0
    assert c["empty_segments"] == c["rays_hit"]
    assert c["cells_stepped"] == 3 * c["rays_hit"]
    assert c["reentry_tests"] > 0


def test_seam_between_blocks_is_an_interior_face():
    joined = structured(box_block([0.0, 0.3], YS, ZS), box_block([0.3, 1.0], YS, ZS))
    single = structured(box_block(XS, YS, ZS))
    for az, el in ((0.0, 0.0), (33.0, 21.0), (120.0, -50.0)):
        fa, cam_a = setup([joined], az, el)
        fb, cam_b = setup([single], az, el)
        assert fa.seam_faces > 0
        sa, sb = fa.nodes[:, 0].copy(), fb.nodes[:, 0].copy()
        ia, ca = raycast(fa, cam_a, sa, RAMP, 0.0, 1.0, first_hits(fa, cam_a))
        ib, cb = raycast(fb, cam_b, sb, RAMP, 0.0, 1.0, first_hits(fb, cam_b))
        np.testing.assert_allclose(ia, ib, rtol=0, atol=1e-12)
        assert ca["reentry_searches"] == ca["rays_hit"]        # never leaves the grid at the seam
        assert ca["cells_stepped"] == cb["cells_stepped"]


def test_tet_cube_equals_hex_cube():
    hexes = structured(box_block([0.0, 1.0], [0.0, 1.0], [0.0, 1.0]))
    for az, el, field in ((0.0, 0.0, (0.0, 1.0, 2.0)),     # f = y + 2z is constant along rays along -x
                          (37.0, 23.0, (0.0, 0.0, 0.0))):  # constant field, oblique view
        fh, cam_h = setup([hexes], az, el)
        ft, cam_t = setup([cube_tets()], az, el)
        sh = fh.nodes @ np.array(field) * 0.3 + 0.1
        st = ft.nodes @ np.array(field) * 0.3 + 0.1
        ih, ch = raycast(fh, cam_h, sh, RAMP, 0.0, 1.0, brute_first_ids(fh, cam_h))
        it, ct = raycast(ft, cam_t, st, RAMP, 0.0, 1.0, brute_first_ids(ft, cam_t))
        assert (ih[..., 3] > 0).sum() > 50
        np.testing.assert_allclose(it, ih, rtol=0, atol=1e-12)
        assert ct["cells_stepped"] > ch["cells_stepped"]      # the tets split each ray into pieces


def test_back_to_front_equals_front_to_back():
    grid = structured(box_block([0.0, 0.1, 0.3], YS, ZS), box_block([0.7, 0.8, 1.0], YS, ZS))
    faces, cam = setup([grid], 27.0, 31.0, "perspective", 20)
    scalar = faces.nodes[:, 0] + 0.3 * faces.nodes[:, 2]
    ids = first_hits(faces, cam)
    a, ca = raycast(faces, cam, scalar, RAMP, 0.0, 1.3, ids, front_to_back=True)
    b, cb = raycast(faces, cam, scalar, RAMP, 0.0, 1.3, ids, front_to_back=False)
    assert (a[..., 3] > 0).sum() > 50
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    assert ca == cb


def test_counters_for_an_axis_aligned_view():
    grid = structured(box_block(XS, YS, ZS))          # 2 cells deep along x
    faces, cam = setup([grid])
    ids = brute_first_ids(faces, cam)
    _, c = raycast(faces, cam, faces.nodes[:, 0].copy(), RAMP, 0.0, 1.0, ids)
    n = int((ids > 0).sum())
    assert set(c) == set(COUNTERS) and all(isinstance(v, int) for v in c.values())
    assert n > 0 and c["rays_hit"] == n and c["rays"] == W * H
    assert c["cells_stepped"] == 2 * n
    assert c["exit_tests"] == 11 * c["cells_stepped"]  # 6 quads = 12 triangles, less the entry triangle
    assert c["segments"] == 2 * n and c["empty_segments"] == 0
    assert c["interpolations"] == 3 * n                 # first face + two exits
    assert c["reentry_searches"] == n and c["reentry_tests"] > 0
    assert c["gave_up"] == c["lost"] == c["loose_exits"] == 0
    # the step cap gives up instead of hanging
    _, c1 = raycast(faces, cam, faces.nodes[:, 0].copy(), RAMP, 0.0, 1.0, ids, max_steps=1)
    assert c1["gave_up"] == n and c1["cells_stepped"] == n


def test_blanked_cells_contribute_nothing():
    blk = box_block(XS, YS, ZS)
    iblank = np.ones(blk.n_nodes, np.int32)
    iblank[0] = 0                                       # blanks cell (0, 0, 0)
    blanked = StructuredBlock(blk.dims, blk.xyz, iblank)
    faces, cam = setup([structured(blanked)])
    ids = brute_first_ids(faces, cam)
    scalar = np.full(len(faces.nodes), 0.5)
    img, c = raycast(faces, cam, scalar, CONST, 0.0, 1.0, ids)
    D = 2 * cam.radius
    covered = ids > 0
    through_blank = covered & (img[..., 3] < 1 - math.exp(-5.0 * 0.8 / D))
    assert through_blank.sum() > 0 and c["empty_segments"] == through_blank.sum()
    np.testing.assert_allclose(img[through_blank, 3], 1 - math.exp(-5.0 * 0.7 / D), rtol=0, atol=1e-12)
    np.testing.assert_allclose(img[covered & ~through_blank, 3], 1 - math.exp(-5.0 / D), rtol=0, atol=1e-12)
