"""Analytic level (hwsim.analytic): functional images, cycles from the event-time recurrences, against
the cycle level.

The stated bound (hwsim/fidelity.toml) is 2 % for passes the level marks in range; where each bank
serves one raster unit the recurrence is the cycle level's schedule, so the cycles are equal.
"""
from __future__ import annotations

import os

import numpy as np
import pytest
from analytic_cases import PRESETS, cases, project, run_case

from host.render.driver import run_peel
from host.geometry.synthetic import triangle_soup, warped_box
from hwsim.config import load_config
from hwsim.unit import make_unit
from microcode.assembler import builtin_program

FTB = builtin_program("double_z_front_to_back")
CLASSIC = builtin_program("classic")


def grid_triangles(dims=(9, 9, 9), size=96, azimuth=30.0, elevation=20.0):
    """A real multi-layer scene: every face of a warped box, projected as the host would."""
    return project(warped_box(dims), azimuth, elevation, size)


def both(preset, program, tris, w, h, sets=(), passes=None):
    cfg = load_config(preset, list(sets))
    out = {}
    for fid in ("analytic", "cycle"):
        u = make_unit(fid, cfg, program, w, h, 24)
        run_peel(u, tris, stop_after=passes, repeat=True)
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


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("program", [CLASSIC, FTB])
def test_analytic_cycles_equal_the_cycle_level_on_calibration_soup(preset, program):
    w = h = 512
    tris = triangle_soup(count=20000, pixels=50, width=w, height=h)
    a, c = both(preset, program, tris, w, h, passes=2)
    assert a.timing_summary()["analytic_in_range"]
    assert [p.cycles for p in a.passes] == [p.cycles for p in c.passes]
    for k in ("zunit.stall_cycles.fifo_empty", "zunit.stall_cycles.memory_bandwidth",
              "zunit.stall_cycles.rmw_turnaround"):
        assert [p.counters[k] for p in a.passes] == [p.counters[k] for p in c.passes], k


@pytest.mark.parametrize("preset", PRESETS)
def test_analytic_cycles_equal_the_cycle_level_on_a_grid_peel(preset):
    tris = grid_triangles((9, 9, 9), 96)
    a, c = both(preset, FTB, tris, 96, 96)
    assert [p.cycles for p in a.passes] == [p.cycles for p in c.passes]


def test_analytic_over_the_fragment_cache_limit_is_the_same():
    """Frames too big to keep their spans are timed from spans recomputed each pass: same cycles."""
    case = cases(3, seed=5)[1]
    kept = run_case(case, "analytic")
    again = run_case(case, "analytic", fragment_cache_limit=0)
    assert again._spans is None and again._stream is None
    assert [p.cycles for p in again.passes] == [p.cycles for p in kept.passes]
    assert np.array_equal(again.item_buffer, kept.item_buffer)


@pytest.mark.parametrize("case", [
    "--hw ws1991_microcoded --set memory.banks_x=1", "--set zunit.raster_units=4", "modern"])
def test_the_issues_examples_are_timed_or_refused(case):
    """Issue 9's cases: --set banks_x=1 on the microcoded preset (-52 % before), raster_units=4 (-29 %),
    modern (85 %)."""
    preset, sets = {"--hw ws1991_microcoded --set memory.banks_x=1": ("ws1991_microcoded", ["memory.banks_x=1"]),
                    "--set zunit.raster_units=4": ("ws1991", ["zunit.raster_units=4"]),
                    "modern": ("modern", [])}[case]
    tris = grid_triangles((7, 7, 7), 64)
    a, c = both(preset, FTB, tris, 64, 64, sets=sets)
    summary = a.timing_summary()
    if summary["analytic_in_range"]:
        assert abs(rel_err(a, c)) <= 0.02
    else:
        assert summary["analytic_out_of_range"] and all(p.counters["analytic.in_range"] in (0, 1) for p in a.passes)
        assert any(p.counters["analytic.in_range"] == 0 for p in a.passes)


def _check_cases(selected):
    """Every case: analytic within 2 % of the cycle level or out of range; auto within its tolerance."""
    worst = {}
    refused = 0
    for case in selected:
        cycle = run_case(case, "cycle").timing_summary()["cycles"]
        ana = run_case(case, "analytic").timing_summary()
        err = abs(ana["cycles"] - cycle) / cycle
        cfg = load_config(case.preset, list(case.sets))
        if int(cfg.get("memory.banks_x")) % int(cfg.get("zunit.raster_units")) == 0:
            # each bank serves one raster unit: the recurrence is the cycle level's schedule
            assert ana["analytic_in_range"] and ana["cycles"] == cycle, f"{case}: {ana['cycles']} vs {cycle}"
        if ana["analytic_in_range"]:
            assert err <= 0.02, f"{case}: analytic {ana['cycles']} vs cycle {cycle} ({err:.2%}) in range"
            worst[case.preset] = max(worst.get(case.preset, 0.0), err)
        else:
            assert ana["analytic_out_of_range"], case
            refused += 1
        for tol in (0.02, 0.05):
            auto = run_case(case, f"auto:{tol}").timing_summary()
            assert abs(auto["cycles"] - cycle) <= tol * cycle, f"{case}: auto:{tol} {auto['cycles']} vs {cycle}"
            assert auto["fidelity"] == auto["auto"]["level"]
            if not ana["analytic_in_range"]:
                assert auto["fidelity"] == "cycle"
    assert set(worst) == set(PRESETS)         # every preset has cases the level times
    assert refused < len(selected) / 4
    return worst


def test_analytic_within_its_bound_or_refusing_on_generated_cases():
    """120 generated workload x preset x knob cases (tests/analytic_cases.py, seed 9)."""
    _check_cases(cases(120, seed=9))


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("DZSIM_SLOW") != "1", reason="long sweep: set DZSIM_SLOW=1")
def test_analytic_within_its_bound_or_refusing_on_a_long_sweep():
    _check_cases(cases(900, seed=1991))


def test_analytic_follows_the_config():
    """The analytic level moves with the config the way the cycle level does."""
    w = h = 256
    tris = triangle_soup(count=4000, pixels=50, width=w, height=h)
    base_a, base_c = both("ws1991", FTB, tris, w, h, passes=2)
    slow_a, slow_c = both("ws1991", FTB, tris, w, h, sets=["zunit.pixels_per_clock=0.5"], passes=2)
    ra = slow_a.timing_summary()["cycles"] / base_a.timing_summary()["cycles"]
    rc = slow_c.timing_summary()["cycles"] / base_c.timing_summary()["cycles"]
    assert ra == pytest.approx(rc, rel=0.05) and ra > 1.5
    bus_a, bus_c = both("ws1991", FTB, tris, w, h, sets=["host.bus_bytes_per_s=4e6"], passes=1)
    assert abs(rel_err(bus_a, bus_c)) < 0.02
    assert (bus_a.passes[0].counters["analytic.stage_cycles.bus"]
            >= bus_a.passes[0].counters["analytic.stage_cycles.fragment"])
