"""Span generator: exact integer coverage, the top-left rule and watertightness (SPEC §4)."""
import numpy as np
import pytest

from host.geometry import synthetic
from host.render.camera import make_camera
from host.render.driver import screen_triangles
from host.faces.table import face_table
from hwsim.setup import TRIANGLE_DTYPE, setup_triangles
from hwsim.span_generator import coverage, fragment_depth, span_counts


def _tris(xy, z=None):
    xy = np.asarray(xy, float)
    t = np.zeros(len(xy), TRIANGLE_DTYPE)
    t["x"], t["y"] = xy[..., 0], xy[..., 1]
    t["z"] = 0.5 if z is None else z
    t["id"] = np.arange(1, len(xy) + 1)
    return t


def _cov(tris, w, h, bits=16):
    s = setup_triangles(tris, bits)
    return coverage(s.X, s.Y, s.bias, s.area2, w, h, 1 << bits)


def test_brute_force_edge_tests_agree():
    rng = np.random.default_rng(3)
    tris = _tris(rng.uniform(-2, 18, (200, 3, 2)))
    s = setup_triangles(tris, 8)
    one = 1 << 8
    cov = np.zeros((16, 16), int)
    for t in range(len(tris)):
        X, Y = s.X[t], s.Y[t]
        for py in range(16):
            for px in range(16):
                P = (px * one + one // 2, py * one + one // 2)
                ok = True
                for i in range(3):
                    a, b = (i + 1) % 3, (i + 2) % 3
                    e = (X[b] - X[a]) * (P[1] - Y[a]) - (Y[b] - Y[a]) * (P[0] - X[a])
                    ok &= e >= s.bias[t, i]
                cov[py, px] += ok and s.area2[t] > 0
    assert (cov == coverage(s.X, s.Y, s.bias, s.area2, 16, 16, one)).all()


def test_top_left_rule_on_pixel_centres():
    # A square through pixel centres split along its diagonal: every centre covered exactly once,
    # the centres on its top and left edges included, those on the bottom and right excluded.
    a, b, c, d = (1.5, 1.5), (5.5, 1.5), (5.5, 5.5), (1.5, 5.5)
    cov = _cov(_tris([[a, b, c], [a, c, d]]), 8, 8)
    expect = np.zeros((8, 8), int)
    expect[1:5, 1:5] = 1
    assert (cov == expect).all()


@pytest.mark.parametrize("seed", range(6))
def test_watertight_planar_mesh(seed):
    # a jittered triangulated square shared-edge mesh covers each centre inside it exactly once
    rng = np.random.default_rng(seed)
    n = 9
    g = np.stack(np.meshgrid(np.linspace(3, 60, n), np.linspace(3, 60, n)), -1)
    g[1:-1, 1:-1] += rng.uniform(-1.2, 1.2, (n - 2, n - 2, 2))
    tris = []
    for y in range(n - 1):
        for x in range(n - 1):
            p, q, r, s = g[y, x], g[y, x + 1], g[y + 1, x + 1], g[y + 1, x]
            tris += [[p, q, r], [p, r, s]] if rng.random() < 0.5 else [[p, q, s], [q, r, s]]
    cov = _cov(_tris(tris), 64, 64)
    assert cov.max() == 1
    assert cov[4:59, 4:59].min() == 1


def _front_back(warp, view):
    """Coverage by boundary triangles facing the eye and facing away (by outward normal)."""
    rng = np.random.default_rng(100 + view)
    grid = synthetic.warped_box(dims=(5, 6, 7), warp=warp)
    faces = face_table([grid])
    cam = make_camera(faces.nodes, "perspective" if view % 2 else "orthographic",
                      azimuth=rng.uniform(0, 360), elevation=rng.uniform(-80, 80), width=96, height=80)
    tris = screen_triangles(faces, cam)
    tri_nodes, ids = faces.triangles()
    boundary = (faces.cells[ids, 0] < 0) ^ (faces.cells[ids, 1] < 0)
    outward = faces.normal[ids] * np.where(faces.cells[ids, 1] < 0, 1.0, -1.0)[:, None]
    p = faces.nodes[tri_nodes]
    toward_eye = p.mean(axis=1) - cam.eye
    facing = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]) *
                       np.sign(np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), outward))[:, None],
                       toward_eye if view % 2 else np.broadcast_to(cam.view, toward_eye.shape))
    front = _cov(tris[boundary & (facing < 0)], 96, 80)
    back = _cov(tris[boundary & (facing > 0)], 96, 80)
    return front, back


@pytest.mark.parametrize("view", range(8))
def test_watertight_convex_closed_surface_at_random_views(view):
    # The boundary of a box: every covered pixel is covered exactly once from the front and once from the back.
    front, back = _front_back(0.0, view)
    assert front.max() == 1 and back.max() == 1
    assert ((front > 0) == (back > 0)).all() and front.sum() > 500


@pytest.mark.parametrize("view", range(8))
def test_watertight_warped_closed_surface_at_random_views(view):
    # A non-convex closed surface: each ray enters as often as it leaves, at every pixel.
    front, back = _front_back(0.2, view)
    assert (front == back).all() and front.sum() > 500


def test_depth_is_barycentric_and_exact_at_vertices():
    tris = _tris([[(0.5, 0.5), (10.5, 0.5), (0.5, 10.5)]], z=np.array([[0.1, 0.6, 0.9]]))
    s = setup_triangles(tris, 16)
    one = 1 << 16
    assert fragment_depth(s.X, s.Y, s.Z, s.area2, 0, 0, 0, one) == pytest.approx(0.1, abs=1e-15)
    assert fragment_depth(s.X, s.Y, s.Z, s.area2, 0, 5, 0, one) == pytest.approx(0.35, abs=1e-12)
    assert fragment_depth(s.X, s.Y, s.Z, s.area2, 0, 0, 5, one) == pytest.approx(0.5, abs=1e-12)
    spans, frags = span_counts(s.X, s.Y, s.bias, s.area2, 16, 16, one)
    assert frags[0] == _cov(tris, 16, 16).sum() and spans[0] == 10
