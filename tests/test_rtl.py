"""The RTL level against the functional and cycle levels: a cross-check bench in the cocotb /
PyMTL3 manner.

  driver      hwsim.rtl.unit.SpanSource: the cycle level's bus, setup and span generator, pushing
              the frame's spans into the design's span FIFOs under its back-pressure
  monitor     `Monitor`: after each pass, the design's frame memories (id and depth layers) and
              its counter registers, as the Unit interface returns them
  scoreboard  `Scoreboard`: the layers bit-identical to the functional level's; the pass's clock
              count and every counter equal to the cycle level's

Every program, both 1991 presets, on four tiny scenes.  Intended difference: none.  The RTL
starts at the span FIFOs, so its bus / setup / span generator counters are the driver's (the
cycle level's rules re-evaluated clock by clock in Python), and they too must equal the cycle
level's; every zunit.* and memory.* counter and the pass's clock count are the design's own.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("amaranth", reason="the rtl extra is not installed (pip install -e '.[rtl]')")

from host.render.driver import prepare, run_peel
from host.scene.scene import parse_scene
from hwsim.config import load_config
from hwsim.rtl import RtlError
from hwsim.unit import make_unit
from microcode.assembler import BUILTIN_PROGRAMS, builtin_program

SCENES = {
    "cell": '[grid]\nsynthetic = "warped_box"\ndims = [2, 2, 2]\n[camera]\nwidth = 12\nheight = 12\n',
    "grid3": '[grid]\nsynthetic = "warped_box"\ndims = [3, 3, 3]\n[camera]\nwidth = 16\nheight = 16\n',
    "tets": '[grid]\nsynthetic = "warped_box_tets"\ndims = [2, 2, 2]\n[camera]\nwidth = 12\nheight = 12\n',
    "soup": '[grid]\nsynthetic = "triangle_soup"\ncount = 8\npixels = 16\n[camera]\nwidth = 12\nheight = 12\n',
}
PRESETS = ("ws1991", "ws1991_microcoded")


@dataclass
class Layer:
    result: object          # PassResult
    ids: np.ndarray
    depth: np.ndarray


class Monitor:
    """Runs a unit pass by pass (as host.render.driver.run_peel does) and records every pass's layers."""

    def __init__(self, fidelity, config, program, prepared, z_bits=24):
        self.unit = make_unit(fidelity, config, program, prepared.width, prepared.height, z_bits)
        self.layers: list[Layer] = []
        run_peel(self.unit, prepared.triangles, on_layer=self._record, stop_after=41)

    def _record(self, k, ids, z):
        u = self.unit
        self.layers.append(Layer(u.passes[-1], u.item_buffer.copy(), u.z_buffer.copy()))


class Scoreboard:
    """Compares the RTL monitor's passes with the functional and cycle levels'."""

    def __init__(self, functional: Monitor, cycle: Monitor, rtl: Monitor):
        self.f, self.c, self.r = functional.layers, cycle.layers, rtl.layers

    def check(self):
        assert len(self.r) == len(self.f) == len(self.c)
        for k, (f, c, r) in enumerate(zip(self.f, self.c, self.r)):
            assert np.array_equal(r.ids, f.ids), f"pass {k}: id layer differs from the functional level"
            assert np.array_equal(r.depth, f.depth), f"pass {k}: depth layer differs from the functional level"
            assert r.result.cycles == c.result.cycles, f"pass {k}: cycles"
            assert (r.result.fragments, r.result.z_writes, r.result.id_writes, r.result.modified) == \
                (c.result.fragments, c.result.z_writes, c.result.id_writes, c.result.modified), f"pass {k}"
            diff = {n: (v, r.result.counters.get(n)) for n, v in c.result.counters.items()
                    if r.result.counters.get(n) != v}
            assert not diff, f"pass {k}: counters (cycle, rtl) {diff}"


@pytest.fixture(scope="module")
def prepared():
    cfg = load_config("ws1991")
    return {name: prepare(parse_scene(text, f"{name}.toml"), cfg) for name, text in SCENES.items()}


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("program", BUILTIN_PROGRAMS)
@pytest.mark.parametrize("preset", PRESETS)
def test_rtl_matches_functional_layers_and_cycle_counters(preset, program, scene, prepared):
    cfg, prog, p = load_config(preset), builtin_program(program), prepared[scene]
    rtl = Monitor("rtl", cfg, prog, p)
    Scoreboard(Monitor("functional", cfg, prog, p), Monitor("cycle", cfg, prog, p), rtl).check()
    # the bench is not vacuous: fragments were drawn, some stalled or starved, layers were peeled
    assert rtl.layers[0].result.fragments > 0
    assert sum(x.result.counters["zunit.stall_cycles.fifo_empty"] for x in rtl.layers) > 0
    if prog.reads_previous_z:
        assert len(rtl.layers) >= 2


def test_rtl_matches_with_stalls_of_every_cause(prepared):
    """Small FIFOs, few banks and two raster units on the hardwired unit: memory, read-modify-write
    and FIFO-full stalls all occur, and still every counter matches."""
    cfg = load_config("ws1991", ["span_gen.fifo_depth=1", "zunit.fragment_fifo_depth=1", "memory.banks_x=1",
                                 "memory.banks_y=1", "zunit.raster_units=2"])
    prog, p = builtin_program("double_z_front_to_back"), prepared["soup"]
    rtl = Monitor("rtl", cfg, prog, p)
    Scoreboard(Monitor("functional", cfg, prog, p), Monitor("cycle", cfg, prog, p), rtl).check()
    total = {n: sum(x.result.counters[n] for x in rtl.layers) for n in rtl.layers[0].result.counters}
    for name in ("zunit.stall_cycles.memory_bandwidth", "zunit.stall_cycles.rmw_turnaround",
                 "zunit.iterator.stall_cycles.fifo_full", "span_gen.stall_cycles.fifo_full"):
        assert total[name] > 0, name


@pytest.mark.parametrize("z_bits", [16, 32])
def test_rtl_matches_at_other_depth_widths_and_multi_beat_words(z_bits, prepared):
    """16- and 32-bit depth words on 8-bit banks: words of 2 and 4 beats, longer holds."""
    cfg = load_config("ws1991", ["memory.bank_width_bits=8", "memory.banks_x=3"])
    prog, p = builtin_program("double_z_front_to_back"), prepared["tets"]
    Scoreboard(*(Monitor(f, cfg, prog, p, z_bits) for f in ("functional", "cycle", "rtl"))).check()


def test_rtl_shared_banks_match(prepared):
    cfg = load_config("modern", ["zunit.raster_units=2", "memory.banks_x=2", "memory.banks_y=1"])
    prog, p = builtin_program("double_z_back_to_front"), prepared["soup"]
    Scoreboard(Monitor("functional", cfg, prog, p), Monitor("cycle", cfg, prog, p),
               Monitor("rtl", cfg, prog, p)).check()


def test_rtl_refuses_large_images_and_float_depths():
    cfg, prog = load_config("ws1991"), builtin_program("classic")
    with pytest.raises(RtlError, match="at most 4096 pixels"):
        make_unit("rtl", cfg, prog, 128, 128, 24)
    with pytest.raises(RtlError, match="integer depth"):
        make_unit("rtl", cfg, prog, 16, 16, "float")


@pytest.mark.parametrize("program", BUILTIN_PROGRAMS)
@pytest.mark.parametrize("pipelined", [False, True])
def test_synthesized_stages_compute_the_programs_flags(program, pipelined):
    """CompareStage (hardwired, as synthesized) and MicroSequencer give microcode.execute's flags on
    every ordering of (z, Z_buffer, previous_Z), ties included."""
    from amaranth.sim import Simulator
    from hwsim.rtl.conditions import CompareStage, MicroSequencer
    from microcode.execute import execute
    prog = builtin_program(program)
    vectors = [(z, zb, pz) for z in (3, 5, 7) for zb in (3, 5, 7) for pz in (3, 5, 7)]
    want = [int(execute(prog.code, float(z), float(zb), float(pz))) for z, zb, pz in vectors]
    stage = CompareStage(prog, 16, pipelined)
    seq = MicroSequencer(prog, 16, (1, 2) + (1,) * (len(prog.words) - 2))   # a 2-cycle word too
    latency = 1 + 1 + (1 if pipelined and any(op.name == "and" for word in prog.words for op in word) else 0)
    got = {"stage": [], "seq": []}

    async def drive_stage(ctx):
        for z, zb, pz in vectors:
            ctx.set(stage.z, z)
            ctx.set(stage.zb, zb)
            ctx.set(stage.pz, pz)
            await ctx.tick()
        for _ in range(latency):
            await ctx.tick()

    async def watch_stage(ctx):
        for _ in range(latency):
            await ctx.tick()
        for _ in vectors:
            got["stage"].append(ctx.get(stage.we_z) | ctx.get(stage.we_id) << 1 | ctx.get(stage.set_mod) << 2)
            await ctx.tick()

    async def drive_seq(ctx):
        for z, zb, pz in vectors:
            ctx.set(seq.z, z)
            ctx.set(seq.zb, zb)
            ctx.set(seq.pz, pz)
            ctx.set(seq.start, 1)
            await ctx.tick()
            ctx.set(seq.start, 0)
            while ctx.get(seq.busy):
                await ctx.tick()
            got["seq"].append(ctx.get(seq.we_z) | ctx.get(seq.we_id) << 1 | ctx.get(seq.set_mod) << 2)

    for dut, benches in ((stage, (drive_stage, watch_stage)), (seq, (drive_seq,))):
        sim = Simulator(dut)
        sim.add_clock(1e-8)
        for b in benches:
            sim.add_testbench(b)
        sim.run()
    assert got["stage"] == want
    assert got["seq"] == want
