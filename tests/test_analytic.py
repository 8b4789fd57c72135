"""Analytic level (hwsim.analytic): functional images, cycles from the closed form, against the cycle level.

Tolerances are what the model achieves (hwsim/README.md): the closed form leaves out short-term
stalls (bank conflicts between neighbouring rows, FIFO hiccups), so it is optimistic by a few
percent where those exist.
"""
from __future__ import annotations

import numpy as np
import pytest

from host.camera import make_camera
from host.faces import face_table
from host.synthetic import triangle_soup, warped_box
from hwsim.config import load_config
from hwsim.setup import TRIANGLE_DTYPE
from hwsim.unit import make_unit
from microcode.assembler import builtin_program

FTB = builtin_program("double_z_front_to_back")
CLASSIC = builtin_program("classic")


def grid_triangles(dims=(9, 9, 9), width=96, height=96, azimuth=30.0, elevation=20.0):
    """A real multi-layer scene: every face of a warped box, projected as the host would."""
    table = face_table([warped_box(dims)])
    cam = make_camera(table.nodes, width=width, height=height, azimuth=azimuth, elevation=elevation)
    x, y, z = cam.project(table.nodes)
    nodes, ids = table.triangles()
    tris = np.empty(len(ids), TRIANGLE_DTYPE)
    tris["x"], tris["y"], tris["z"], tris["id"] = x[nodes], y[nodes], z[nodes], ids
    return tris


def both(preset, program, tris, w, h, sets=(), passes=None):
    cfg = load_config(preset, list(sets))
    out = {}
    for fid in ("analytic", "cycle"):
        u = make_unit(fid, cfg, program, w, h, 24)
        u.load_faces(tris)
        while True:
            r = u.start_pass()
            if not r.modified or (passes and len(u.passes) >= passes):
                break
        out[fid] = u
    return out["analytic"], out["cycle"]


def rel_err(a, c):
    return (a.timing_summary()["cycles"] - c.timing_summary()["cycles"]) / c.timing_summary()["cycles"]


def test_analytic_images_and_counts_are_the_functional_ones():
    tris = grid_triangles()
    a, c = both("ws1991", FTB, tris, 96, 96)
    assert len(a.passes) == len(c.passes) > 5
    assert np.array_equal(a.item_buffer, c.item_buffer) and np.array_equal(a.z_buffer, c.z_buffer)
    for pa, pc in zip(a.passes, c.passes):
        assert (pa.fragments, pa.z_writes, pa.id_writes) == (pc.fragments, pc.z_writes, pc.id_writes)
        for k in ("memory.z_buffer.bytes_read", "memory.previous_z.bytes_read", "memory.z_buffer.bytes_written",
                  "memory.item_buffer.bytes_written", "readback.bytes", "bus.bytes", "span_gen.spans",
                  "span_gen.rows", "setup.triangles", "zunit.compares"):
            assert pa.counters[k] == pc.counters[k], k


@pytest.mark.parametrize("preset, program, tol", [
    ("ws1991", CLASSIC, 0.05), ("ws1991", FTB, 0.05),
    ("ws1991_microcoded", CLASSIC, 0.05), ("ws1991_microcoded", FTB, 0.05),
])
def test_analytic_cycles_near_cycle_level_on_calibration_soup(preset, program, tol):
    w = h = 512
    tris = triangle_soup(count=20000, pixels=50, width=w, height=h)
    a, c = both(preset, program, tris, w, h, passes=1)
    err = rel_err(a, c)
    assert -tol <= err <= 0.01                     # optimistic: no short-term stalls in the closed form


@pytest.mark.parametrize("preset, tol", [("ws1991", 0.05), ("ws1991_microcoded", 0.08)])
def test_analytic_cycles_near_cycle_level_on_a_grid_peel(preset, tol):
    tris = grid_triangles((9, 9, 9), 96, 96)
    a, c = both(preset, FTB, tris, 96, 96)
    assert abs(rel_err(a, c)) <= tol


def test_analytic_follows_the_config():
    """The closed form moves with the config the way the cycle level does."""
    w = h = 256
    tris = triangle_soup(count=4000, pixels=50, width=w, height=h)
    base_a, base_c = both("ws1991", FTB, tris, w, h, passes=2)
    slow_a, slow_c = both("ws1991", FTB, tris, w, h, sets=["zunit.pixels_per_clock=0.5"], passes=2)
    ra = slow_a.timing_summary()["cycles"] / base_a.timing_summary()["cycles"]
    rc = slow_c.timing_summary()["cycles"] / base_c.timing_summary()["cycles"]
    assert ra == pytest.approx(rc, rel=0.05) and ra > 1.5
    bus_a, bus_c = both("ws1991", FTB, tris, w, h, sets=["host.bus_bytes_per_s=4e6"], passes=1)
    assert abs(rel_err(bus_a, bus_c)) < 0.02
    assert bus_a.passes[0].counters["analytic.stage_cycles.bus"] >= bus_a.passes[0].counters["analytic.stage_cycles.fragment"]
