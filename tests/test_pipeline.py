"""Cycle level of the unit (hwsim.pipeline): images, coverage, traffic, throughput, calibration.

Cases are written once as scenes; each is run on the cycle level and checked against the
functional level (images) or against counts derived from the scene (traffic), never against
numbers copied from an earlier run.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from host.render.driver import run_peel
from host.geometry.synthetic import triangle_soup
from hwsim.config import load_config
from hwsim.setup import TRIANGLE_DTYPE, setup_triangles
from hwsim.span_generator import coverage, span_counts
from hwsim.unit import make_unit
from hwsim.zunit import DepthFormat
from microcode.assembler import builtin_program

PROGRAMS = {"classic": builtin_program("classic"),
            "front_to_back": builtin_program("double_z_front_to_back"),
            "back_to_front": builtin_program("double_z_back_to_front")}
CALIBRATION = dict(count=100000, pixels=50, width=1024, height=1024)


def random_triangles(n, w, h, seed, max_size=14.0, layers=None):
    """Random triangles of mixed size and slope; `layers` quantizes depth to force ties."""
    rng = np.random.default_rng(seed)
    t = np.zeros(n, TRIANGLE_DTYPE)
    c = rng.uniform(-2, [w + 2, h + 2], (n, 2))
    s = rng.uniform(0.3, max_size, n)[:, None]
    t["x"] = c[:, :1] + rng.normal(0, 1, (n, 3)) * s
    t["y"] = c[:, 1:] + rng.normal(0, 1, (n, 3)) * s
    z = rng.uniform(0.0, 1.0, (n, 3))
    if layers:
        z = np.round(z * layers) / layers
    t["z"] = z
    t["id"] = np.arange(1, n + 1)
    return t


def peel(unit, tris, max_passes=200):
    """Every pass's read-back buffers: (item buffer RGB, stored depths)."""
    images = []
    run_peel(unit, tris, on_layer=lambda k, ids, z: images.append(unit.read_back()), stop_after=max_passes, repeat=True)
    return images


def run_once(preset, prog, tris, w, h, z_bits=24, sets=(), fidelity="cycle"):
    u = make_unit(fidelity, load_config(preset, list(sets)), PROGRAMS[prog], w, h, z_bits)
    u.load_faces(tris)
    r = u.start_pass()
    return u, r


# ---- images: bit-identical to the functional level ----------------------------------------------

@pytest.mark.parametrize("z_bits", [16, 24, 32, "float"])
@pytest.mark.parametrize("order", ["front_to_back", "back_to_front"])
def test_peel_images_bit_identical_to_functional(z_bits, order):
    w, h = 64, 48
    tris = random_triangles(250, w, h, seed=zlib.crc32(f"{z_bits} {order}".encode()) % 1000,
                            layers=40 if z_bits == 16 else None)
    prog = PROGRAMS[order]
    cfg = load_config("ws1991", ["zunit.raster_units=3"])
    ref = peel(make_unit("functional", cfg, prog, w, h, z_bits), tris)
    cyc_unit = make_unit("cycle", cfg, prog, w, h, z_bits)
    cyc = peel(cyc_unit, tris)
    assert len(cyc) == len(ref) >= 3
    for (a_rgb, a_z), (b_rgb, b_z) in zip(cyc, ref):
        assert np.array_equal(a_rgb, b_rgb)
        assert np.array_equal(a_z, b_z)            # stored codes, inf included
    start = DepthFormat.parse(z_bits).start_values(order)
    assert cyc_unit.passes[-1].modified is False
    assert cyc_unit.passes[-1].z_writes == 0
    assert np.all(cyc[-1][1] == start[1])          # the last pass writes nothing: Z_buffer stays clear


@pytest.mark.parametrize("preset", ["ws1991_microcoded", "modern"])
def test_other_presets_and_execute_every_fragment_match_functional(preset):
    w, h = 40, 40
    tris = random_triangles(150, w, h, seed=7)
    prog = PROGRAMS["front_to_back"]
    cfg = load_config(preset)
    ref = peel(make_unit("functional", cfg, prog, w, h, 24), tris)
    u = make_unit("cycle", cfg, prog, w, h, 24)
    u.execute_mode = "every"                      # microcode.execute.execute on every fragment
    cyc = peel(u, tris)
    assert len(cyc) == len(ref)
    for (a_rgb, a_z), (b_rgb, b_z) in zip(cyc, ref):
        assert np.array_equal(a_rgb, b_rgb) and np.array_equal(a_z, b_z)


def test_images_come_from_the_program():
    """A different program gives different images through the same kernel (nothing hard-wired)."""
    w = h = 32
    tris = random_triangles(120, w, h, seed=3)
    a, _ = run_once("ws1991", "classic", tris, w, h)
    b, _ = run_once("ws1991", "back_to_front", tris, w, h)
    assert not np.array_equal(a.item_buffer, b.item_buffer)


# ---- skipping quiet clocks is exact --------------------------------------------------------------

SKIP_CASES = [("ws1991", []), ("ws1991", ["zunit.raster_units=3", "zunit.pixels_per_clock=0.4"]),
              ("ws1991", ["host.display_list=false", "host.bus_bytes_per_s=3e6", "setup.cycles_per_triangle=2"]),
              ("ws1991", ["host.command_fifo_depth=1", "setup.fifo_depth=1", "span_gen.fifo_depth=1",
                          "zunit.fragment_fifo_depth=1", "span_gen.cycles_per_span=9"]),
              ("ws1991", ["memory.shared_banks=true", "memory.banks_x=1", "memory.banks_y=1"]),
              ("ws1991_microcoded", []), ("modern", ["zunit.raster_units=4", "span_gen.fifo_depth=2"])]


@pytest.mark.parametrize("prog", ["classic", "back_to_front"])
@pytest.mark.parametrize("preset, sets", SKIP_CASES)
def test_skipping_quiet_clocks_gives_the_clock_by_clock_counters_and_images(preset, sets, prog):
    """The kernel jumps over clocks in which every block only waits or counts down; every counter
    and every image equals evaluating each clock."""
    assert_skipping_is_stepping(preset, sets, prog, random_triangles(300, 64, 48, seed=13, layers=30), 4)


def assert_skipping_is_stepping(preset, sets, prog, tris, passes, w=64, h=48):
    """The first `passes` passes' counters and images with skip_quiet_clocks on equal those with it off."""
    results = []
    for skip in (False, True):
        u = make_unit("cycle", load_config(preset, sets), PROGRAMS[prog], w, h, 24)
        u.skip_quiet_clocks = skip
        images = peel(u, tris, max_passes=passes)
        results.append((images, [p.counters for p in u.passes]))
    (img_step, c_step), (img_skip, c_skip) = results
    assert c_skip == c_step
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(img_skip, img_step))


# Small triangles behind a slow setup (the setup-bound Blunt Fin): most of them take the clock loop's
# whole-triangle path (hwsim.pipeline.triangle_run), with bank stalls, full FIFOs, issue intervals over one
# clock and the bus pass; the rest fall back to stepping.
WHOLE_TRIANGLE_CASES = [
    ("ws1991", []),
    ("ws1991", ["setup.cycles_per_triangle=120"]),
    ("ws1991", ["setup.cycles_per_triangle=300", "zunit.fragment_fifo_depth=2", "memory.shared_banks=true",
                "memory.banks_x=1", "memory.banks_y=1", "span_gen.fifo_depth=2"]),
    ("ws1991", ["setup.cycles_per_triangle=60", "zunit.fragment_fifo_depth=1", "span_gen.fifo_depth=1",
                "memory.banks_x=2", "memory.banks_y=1"]),
    ("ws1991", ["host.display_list=false", "host.bus_bytes_per_s=3e8", "setup.cycles_per_triangle=30",
                "span_gen.cycles_per_span=1"]),
    ("ws1991_microcoded", ["zunit.raster_units=1", "zunit.fragment_fifo_depth=1", "setup.cycles_per_triangle=30"]),
    ("modern", ["zunit.raster_units=1", "setup.cycles_per_triangle=50", "memory.shared_banks=true"])]


@pytest.mark.parametrize("prog", ["classic", "front_to_back"])
@pytest.mark.parametrize("preset, sets", WHOLE_TRIANGLE_CASES)
def test_whole_triangles_give_the_clock_by_clock_counters_and_images(preset, sets, prog):
    """A triangle computed at once (span by span, fragment by fragment) gives every counter and image of
    evaluating each clock."""
    assert_skipping_is_stepping(preset, sets, prog, random_triangles(600, 64, 48, seed=5, max_size=4, layers=30), 3)


# ---- coverage and traffic -----------------------------------------------------------------------

@pytest.mark.parametrize("seed", [1, 2, 3])
def test_cycle_path_coverage_equals_span_generator_coverage(seed):
    w, h = 64, 64
    tris = random_triangles(400, w, h, seed=seed, max_size=20)
    u = make_unit("cycle", load_config("ws1991", ["zunit.raster_units=2"]), PROGRAMS["front_to_back"], w, h, 24)
    u.record_coverage = True
    u.load_faces(tris)
    r = u.start_pass()
    s = setup_triangles(tris, 16)
    assert np.array_equal(u.coverage[0], coverage(s.X, s.Y, s.bias, s.area2, w, h, 1 << 16))
    spans, frags = span_counts(s.X, s.Y, s.bias, s.area2, w, h, 1 << 16)
    assert r.counters["span_gen.spans"] == spans.sum() and r.fragments == frags.sum()


@pytest.mark.parametrize("z_bits", [16, 24, 32, "float"])
@pytest.mark.parametrize("prog", ["classic", "front_to_back"])
def test_memory_bytes_follow_fragments_and_writes(z_bits, prog):
    w, h = 48, 40
    tris = random_triangles(200, w, h, seed=11)
    u, r = run_once("ws1991", prog, tris, w, h, z_bits)
    c = r.counters
    word = DepthFormat.parse(z_bits).word_bytes
    idb = (int(u.config.get("memory.id_bits")) + 7) // 8
    assert c["memory.z_buffer.bytes_read"] == r.fragments * word
    assert c["memory.previous_z.bytes_read"] == (r.fragments * word if prog != "classic" else 0)
    assert c["memory.z_buffer.bytes_written"] == r.z_writes * word
    assert c["memory.item_buffer.bytes_written"] == r.id_writes * idb
    assert c["readback.bytes"] == w * h * (idb + word)
    assert c["bus.bytes"] == len(tris) * 40
    n_cmp = 1 if prog == "classic" else 2
    assert c["zunit.compares"] == n_cmp * r.fragments
    s = u.timing_summary()
    assert s["memory_bytes"] == {"z_read": c["memory.z_buffer.bytes_read"],
                                 "previous_z_read": c["memory.previous_z.bytes_read"],
                                 "z_write": c["memory.z_buffer.bytes_written"],
                                 "id_write": c["memory.item_buffer.bytes_written"],
                                 "readback": c["readback.bytes"]}


def test_display_list_pays_the_bus_once():
    w = h = 32
    tris = random_triangles(100, w, h, seed=5)
    for resident in (True, False):
        u = make_unit("cycle", load_config("ws1991", [f"host.display_list={str(resident).lower()}"]),
                      PROGRAMS["front_to_back"], w, h, 24)
        peel(u, tris)
        bus = [p.counters["bus.bytes"] for p in u.passes]
        assert bus[0] == 40 * len(tris)
        assert all(b == (0 if resident else 40 * len(tris)) for b in bus[1:])


# ---- throughput ---------------------------------------------------------------------------------

IDEAL = ["host.bus_bytes_per_s=1e15", "host.command_fifo_depth=4096", "setup.fifo_depth=4096",
         "span_gen.fifo_depth=4096", "zunit.fragment_fifo_depth=4096", "setup.cycles_per_triangle=1",
         "span_gen.cycles_per_span=1", "memory.banks_x=64", "memory.banks_y=64", "memory.read_ns=1",
         "memory.write_ns=1", "memory.rmw_turnaround_ns=0", "memory.read_latency_ns=1"]


@pytest.mark.parametrize("units, ppc", [(1, 1.0), (1, 0.5), (2, 1.0), (4, 0.25)])
def test_stall_free_pipeline_runs_at_its_slowest_stage(units, ppc):
    """Huge FIFOs and bandwidth: cycles = fragments of the busiest unit / pixels per clock + fill."""
    w = h = 128
    tris = triangle_soup(count=3000, pixels=50, width=w, height=h)
    u, r = run_once("ws1991", "front_to_back", tris, w, h, sets=IDEAL + [f"zunit.raster_units={units}",
                                                                          f"zunit.pixels_per_clock={ppc}"])
    ideal = r.fragments / units / ppc
    assert ideal <= r.cycles <= ideal * 1.06 + 64
    mem = r.counters["zunit.stall_cycles.memory_bandwidth"] + r.counters["zunit.stall_cycles.rmw_turnaround"]
    assert mem <= 0.002 * r.cycles                # (pixels 64 apart share one of the 4096 banks)


def test_pipelined_and_adds_exactly_one_cycle_of_latency():
    w = h = 64
    tris = triangle_soup(count=400, pixels=50, width=w, height=h)
    base = IDEAL + ["zunit.and_delay_ns=0"]
    _, plain = run_once("ws1991", "front_to_back", tris, w, h, sets=base)
    u, piped = run_once("ws1991", "front_to_back", tris, w, h, sets=base + ["zunit.pipelined_and=true"])
    _, classic = run_once("ws1991", "classic", tris, w, h, sets=base)
    assert u.timing.period_ns == load_config("ws1991").get("zunit.register_overhead_ns") + 16.0
    assert piped.cycles == plain.cycles + 1
    assert piped.fragments == classic.fragments


def test_memory_bound_config_shows_memory_stalls():
    w = h = 128
    tris = triangle_soup(count=3000, pixels=50, width=w, height=h)
    _, fast = run_once("ws1991", "front_to_back", tris, w, h)
    _, slow = run_once("ws1991", "front_to_back", tris, w, h, sets=["memory.banks_x=2", "memory.banks_y=1"])
    assert slow.cycles > 1.5 * fast.cycles
    stall = slow.counters["zunit.stall_cycles.memory_bandwidth"] + slow.counters["zunit.stall_cycles.rmw_turnaround"]
    assert stall > 0.3 * slow.cycles


def test_bus_bound_config_starves_the_fragment_unit_on_the_bus():
    w = h = 128
    tris = triangle_soup(count=2000, pixels=50, width=w, height=h)
    u, r = run_once("ws1991", "classic", tris, w, h, sets=["host.bus_bytes_per_s=5e6"])
    s = u.timing_summary()
    assert s["stall_cycles"]["bus_bound"] > 0.5 * r.cycles
    bpc = 5e6 * u.timing.period_ns * 1e-9
    assert r.cycles >= len(tris) * 40 / bpc


def test_and_delay_sweep_rate_is_monotone():
    w = h = 256
    tris = triangle_soup(count=6000, pixels=50, width=w, height=h)
    rates = []
    for d in (0.0, 1.0, 2.5, 4.0, 6.5, 9.0, 14.0):
        u, _ = run_once("ws1991", "front_to_back", tris, w, h, sets=[f"zunit.and_delay_ns={d}"])
        rates.append(u.timing_summary()["polys_per_second"])
    assert all(b <= a for a, b in zip(rates, rates[1:]))
    assert rates[-1] < 0.7 * rates[0]


def test_summary_has_the_required_fields():
    w = h = 32
    u, _ = run_once("ws1991", "front_to_back", random_triangles(50, w, h, seed=1), w, h)
    s = u.timing_summary()
    for k in ("cycles", "clock_hz", "clock_period_ns", "simulated_seconds", "polys_per_second", "fragments_total",
              "fragments_per_second", "passes", "memory_bytes", "stall_cycles", "critical_path_ns",
              "critical_stage", "cycles_per_fragment"):
        assert k in s
    for cause in ("fifo_full", "fifo_empty", "memory_bandwidth", "rmw_turnaround", "setup_bound", "bus_bound"):
        assert cause in s["stall_cycles"]
    assert s["critical_stage"] == "compare"
    assert s["simulated_seconds"] == pytest.approx(s["cycles"] * s["clock_period_ns"] * 1e-9)


# ---- calibration (the one large test) -----------------------------------------------------------

@pytest.fixture(scope="module")
def calibration_soup():
    return triangle_soup(**CALIBRATION)


def rate(preset, prog, soup):
    w, h = CALIBRATION["width"], CALIBRATION["height"]
    u, _ = run_once(preset, prog, soup, w, h)
    return u.timing_summary()["polys_per_second"]


def test_calibration_classic_ws1991_is_one_million_polys_per_second(calibration_soup):
    assert rate("ws1991", "classic", calibration_soup) == pytest.approx(1.0e6, rel=0.05)


@pytest.mark.parametrize("preset", ["ws1991", "ws1991_microcoded"])
def test_calibration_double_z_ratio(preset, calibration_soup):
    classic = rate(preset, "classic", calibration_soup)
    dz = rate(preset, "front_to_back", calibration_soup)
    assert classic == pytest.approx(1.0e6, rel=0.05)
    assert 0.65 <= dz / classic <= 0.80
