"""The `rtl` fidelity level: the Amaranth design of the raster units simulated clock by clock.

`RtlUnit` answers the same Unit interface as the other levels.  Per pass it loads the frame
memories into the design, drives the span FIFOs from a span source and runs Amaranth's
simulator until the pass drains, then reads the memories and the design's counters back.

The span source is the test bench's driver: the cycle level's bus, setup and span generator
(hwsim/README.md "Blocks and ports"), evaluated clock by clock in Python on the spans of
hwsim.span_generator.frame_spans, back-pressured by the design's `room` outputs.  It pushes a span
into the FIFO of every raster unit whose pixels it holds and tells the design what it is doing
(`up_cause`) for the starved_by counters.  So the RTL models span FIFO -> Z iterator ->
fragment FIFO -> fragment unit -> memory banks, and the pass's clock count is that of the whole
pipeline: the bus / setup / span generator counters are the source's, every other counter is a
register of the design.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np

from hwsim import stats
from hwsim.base import PassResult, register
from hwsim.pipeline import CycleUnit, work_counters
from hwsim.rtl import RtlError, require
from hwsim.rtl.spec import MAX_FRAGMENTS, RtlSpec
from hwsim.span_generator import S_GAP, S_HI, S_LO, S_ROW, S_Z0
from hwsim.stats import (C_BUS_BUSY, C_BUS_FULL, C_BUS_TRIS, C_DL_TRIS, C_PASS_CYCLES, C_SG_BUSY, C_SG_EMPTY, C_SG_FULL,
                         C_SG_ROWS, C_SG_SPANS, C_SG_TRIS, C_SU_BUSY, C_SU_CULLED, C_SU_EMPTY, C_SU_FULL, C_SU_TRIS)
from hwsim.timing import (F_BUS_BPC, F_TRI_BYTES, P_BUS_PASS, P_CMD_D, P_MAXCYC, P_SETUP, P_SETUP_D, P_SPAN,
                          kernel_params)


class SpanSource:
    """Bus, setup and span generator of one pass, clock by clock (the cycle level's rules); its
    counters go into `counters` (hwsim.stats indices)."""

    def __init__(self, span0, tri_rows, tri_tail, spans, ip, fp, counters):
        self.span0, self.rows, self.tail, self.spans = span0, tri_rows, tri_tail, spans
        self.T = len(tri_rows)
        self.c = counters
        self.bus_pass = ip[P_BUS_PASS] != 0
        self.setup_cycles, self.row_clocks = int(ip[P_SETUP]), max(int(ip[P_SPAN]), 1)
        self.cmd_depth, self.set_depth = int(ip[P_CMD_D]), int(ip[P_SETUP_D])
        self.bpc, self.tri_bytes = float(fp[F_BUS_BPC]), float(fp[F_TRI_BYTES])
        self.cmd, self.set = deque(), deque()
        self.bus_next, self.credit = 0, 0.0
        self.su_tri, self.su_rem, self.su_cull = -1, 0, False
        self.sg_tri, self.sg_k, self.sg_kend, self.sg_timer, self.sg_target = -1, 0, 0, 0, 0
        self.pending = None                 # the finished span waiting for FIFO room: row of `spans`, triangle

    def cause(self) -> int:
        """What starves the raster units now: 0 span generator, 1 setup, 2 bus, 3 nothing (fill / drain)."""
        if self.sg_tri >= 0 or self.pending is not None or self.set:
            return 0
        if self.su_tri >= 0 or self.cmd:
            return 1
        return 2 if self.bus_next < self.T else 3

    def idle(self) -> bool:
        return (self.bus_next == self.T and not self.cmd and self.su_tri < 0 and not self.set
                and self.sg_tri < 0 and self.pending is None)

    def _target(self) -> int:
        k = self.sg_k
        return self.row_clocks * (int(self.spans[k, S_GAP]) if k < self.sg_kend else int(self.tail[self.sg_tri]))

    def clock(self, room) -> tuple | None:
        """One clock; `room(k)` says whether span row k fits every unit's FIFO.  Returns the span
        pushed this clock as (row of `spans`, triangle) or None.  Blocks in the cycle level's order:
        consumers before producers."""
        pushed = self._span_generator(room)
        self._setup()
        self._bus()
        return pushed

    def _span_generator(self, room) -> tuple | None:
        """Pushes the finished span when every unit it reaches has room, then steps the triangle
        in hand (`row_clocks` per span row); the span pushed or None."""
        c = self.c
        pushed = None
        if self.pending is not None:
            if room(self.pending[0]):
                pushed, self.pending = self.pending, None
                c[C_SG_SPANS] += 1
            else:
                c[C_SG_FULL] += 1
        if self.pending is None:
            if self.sg_tri < 0:
                if self.set:
                    self.sg_tri = self.set.popleft()
                    self.sg_k, self.sg_kend = int(self.span0[self.sg_tri]), int(self.span0[self.sg_tri + 1])
                    self.sg_target, self.sg_timer = self._target(), 0
                    c[C_SG_TRIS] += 1
                else:
                    c[C_SG_EMPTY] += 1
            if self.sg_tri >= 0:
                self.sg_timer += 1
                c[C_SG_BUSY] += 1
                if self.sg_timer >= self.sg_target:
                    if self.sg_k < self.sg_kend:
                        c[C_SG_ROWS] += int(self.spans[self.sg_k, S_GAP])
                        self.pending = (self.sg_k, self.sg_tri)
                        self.sg_k += 1
                        self.sg_target = self._target()
                    else:
                        c[C_SG_ROWS] += int(self.tail[self.sg_tri])
                        self.sg_target = 0
                    self.sg_timer = 0
                    if self.sg_target == 0:
                        self.sg_tri = -1
        return pushed

    def _setup(self) -> None:
        """Takes a triangle from the command FIFO, `setup_cycles` clocks each; culls those of no rows."""
        c = self.c
        if self.su_tri < 0:
            if self.cmd:
                self.su_tri = self.cmd.popleft()
                self.su_rem = self.setup_cycles
                c[C_SU_TRIS] += 1
                self.su_cull = self.rows[self.su_tri] == 0
            else:
                c[C_SU_EMPTY] += 1
        if self.su_tri >= 0:
            if self.su_rem > 0:
                self.su_rem -= 1
                c[C_SU_BUSY] += 1
            if self.su_rem == 0:
                if self.su_cull:
                    c[C_SU_CULLED] += 1
                    self.su_tri = -1
                elif len(self.set) < self.set_depth:
                    self.set.append(self.su_tri)
                    self.su_tri = -1
                else:
                    c[C_SU_FULL] += 1

    def _bus(self) -> None:
        """The host bus pushing triangles into the command FIFO (`bus_pass`), or the display list
        replaying them (passes after the first, with host.display_list)."""
        c = self.c
        if self.bus_next < self.T:
            if self.bus_pass:
                if self.credit < self.tri_bytes:
                    self.credit += self.bpc
                    c[C_BUS_BUSY] += 1
                if self.credit >= self.tri_bytes:
                    if len(self.cmd) < self.cmd_depth:
                        self.cmd.append(self.bus_next)
                        self.bus_next += 1
                        self.credit -= self.tri_bytes
                        c[C_BUS_TRIS] += 1
                    else:
                        c[C_BUS_FULL] += 1
            elif len(self.cmd) < self.cmd_depth:
                self.cmd.append(self.bus_next)
                self.bus_next += 1
                c[C_DL_TRIS] += 1


@register("rtl")
class RtlUnit(CycleUnit):
    """The unit at register-transfer level (hwsim.rtl.raster.RasterUnits in Amaranth's simulator)."""

    fidelity = "rtl"

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16):
        require("amaranth")
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        self.spec = RtlSpec.from_config(config, program, self.timing, self.depth, width, height)
        self.sim_cycles = 0             # clocks simulated (all passes)
        self.sim_seconds = 0.0          # host seconds in the simulator
        self._sim = None

    def load_faces(self, triangles) -> None:
        super().load_faces(triangles)
        self._sim = None

    def _simulator(self, zs):
        """(design, simulator) of the frame, built once: the depth table is part of the design."""
        if self._sim is None:
            from amaranth.hdl import ResetInserter
            from amaranth.sim import Simulator
            from hwsim.rtl.raster import RasterUnits
            core = RasterUnits(self.spec, zs.astype(np.int64))
            sim = Simulator(ResetInserter(core.clear)(core))
            sim.add_clock(1e-8)
            jobs: list = []

            async def frame(ctx):
                # one test bench for the frame's passes: each _draw hands it a pass, then advances
                # the simulator until the pass is done
                while True:
                    if jobs:
                        await jobs.pop()(ctx)
                    else:
                        await ctx.tick()

            sim.add_testbench(frame)
            self._sim = (core, sim, jobs)
        return self._sim

    def _draw(self, index: int) -> PassResult:
        t = self.tris
        span0, rows, tail, spans, zs = self._frame_spans()
        if len(zs) > MAX_FRAGMENTS:
            raise RtlError(f"the rtl level simulates frames of at most {MAX_FRAGMENTS} fragments; "
                           f"this one has {len(zs)}")
        bus_pass = index == 0 or not bool(self.config.get("host.display_list"))
        ip, fp = kernel_params(self.config, self.program, self.timing, bus_pass, True, self.width, self.height,
                               t.count, False)
        counters = np.zeros(stats.N_COUNTERS, np.int64)
        source = SpanSource(span0, rows, tail, spans, ip, fp, counters)
        out = self._simulate(index, source, span0, spans, zs, int(ip[P_MAXCYC]))
        if out["mismatch"]:
            raise RuntimeError(f"rtl microsequencer flags differ from the issue stage's look-ahead (pass {index})")
        for name, v in {**out["units"], **out["banks"]}.items():
            counters[stats.INDEX[name]] += v
        frags, zw, iw = out["units"]["zunit.fragments"], out["units"]["zunit.z_writes"], out["units"]["zunit.id_writes"]
        counters[C_PASS_CYCLES] = out["cycles"]
        work_counters(counters, int(frags), int(zw), int(iw), ip, fp)
        result = stats.to_dict(counters)
        rb, rb_cycles, clear = self.timing.host_pass_cycles(self.width, self.height)
        result.update({"readback.bytes": rb, "readback.cycles": rb_cycles, "clear.cycles": clear})
        return PassResult(index, int(frags), int(zw), int(iw), out["modified"], t.count, int(out["cycles"]), result)

    def _simulate(self, index, source, span0, spans, zs, max_cycles) -> dict:
        """Runs one pass in the frame's simulator: loads the frame memories, clocks the span source
        into the design until both are idle, drains, and reads the memories back into this unit's
        arrays.  Returns the pass's clocks, the design's counters and flags."""
        t = self.tris
        core, sim, jobs = self._simulator(zs)
        lay = core.layout
        masks = _unit_masks(spans, self.spec.units)
        words = [lay.pack(id=int(t.ids[tri]), row=spans[k, S_ROW], lo=spans[k, S_LO], hi=spans[k, S_HI],
                          z0=spans[k, S_Z0]) for k, tri in _span_triangles(span0)]
        zb, pz, ib = (a.reshape(-1) for a in (self.z_buffer, self.previous_z, self.item_buffer))
        out: dict = {}

        async def bench(ctx):
            await _load_pass(ctx, core, zb, pz, ib)
            clocks = await _run_pass(ctx, core, source, masks, words, max_cycles, index)
            out.update(await _drain_and_read(ctx, core, clocks, zb, ib))

        jobs.append(bench)
        t0 = time.perf_counter()
        while "cycles" not in out:
            sim.advance()
        self.sim_seconds += time.perf_counter() - t0
        self.sim_cycles += out["cycles"]
        return out

    def timing_summary(self) -> dict:
        out = super().timing_summary()
        out["rtl_sim"] = {"cycles": self.sim_cycles, "seconds": self.sim_seconds,
                          "cycles_per_second": self.sim_cycles / self.sim_seconds if self.sim_seconds else 0.0}
        return out


async def _load_pass(ctx, core, zb, pz, ib):
    """Resets the design's registers (a clock that is not a pass clock), clears the bank tables and
    loads the frame memories; memories keep their contents through the reset."""
    ctx.set(core.clear, 1)
    ctx.set(core.drain, 0)
    ctx.set(core.push, 0)
    await ctx.tick()
    ctx.set(core.clear, 0)
    for table in core.bank_tables:
        for b in range(table.depth):
            ctx.set(table.data[b], 0)
    for i in range(zb.shape[0]):
        ctx.set(core.z_buffer.data[i], int(zb[i]))
        ctx.set(core.previous_z.data[i], int(pz[i]))
        ctx.set(core.item_buffer.data[i], int(ib[i]))


async def _run_pass(ctx, core, source, masks, words, max_cycles: int, index: int) -> int:
    """Clocks the span source into the design, under its `room` back-pressure, until both are
    idle; returns the clocks run."""
    clocks = 0
    cause = -1
    while True:
        c = source.cause()
        if c != cause:
            ctx.set(core.up_cause, c)
            cause = c
        room = ctx.get(core.room)
        pushed = source.clock(lambda k: masks[k] & room == masks[k])
        if pushed is not None:
            ctx.set(core.push, masks[pushed[0]])
            ctx.set(core.span_in, words[pushed[0]])
        await ctx.tick()
        if pushed is not None:
            ctx.set(core.push, 0)
        clocks += 1
        if source.idle() and ctx.get(core.idle):
            return clocks
        if clocks > max_cycles:
            raise RuntimeError(f"rtl design did not drain within {max_cycles} clocks (pass {index})")


async def _drain_and_read(ctx, core, clocks: int, zb, ib) -> dict:
    """Runs on to the banks' last reservation and the last decision in the write delay line
    (stalls not counted), then reads the counters, flags and the written memories (into zb, ib)."""
    drain = max(clocks, ctx.get(core.last_done))
    ctx.set(core.drain, 1)
    while clocks < drain:
        await ctx.tick()
        clocks += 1
    out = {"cycles": drain,
           "units": {name: sum(ctx.get(s) for s in sig) for name, sig in core.counters.items()},
           "banks": {name: ctx.get(s) for name, s in core.bank_counters.items()},
           "modified": bool(ctx.get(core.modified)), "mismatch": bool(ctx.get(core.seq_mismatch))}
    for i in range(zb.shape[0]):
        zb[i] = ctx.get(core.z_buffer.data[i])
        ib[i] = ctx.get(core.item_buffer.data[i])
    return out


def _span_triangles(span0):
    """(span row, triangle) for every span of the frame."""
    for tri in range(len(span0) - 1):
        for k in range(int(span0[tri]), int(span0[tri + 1])):
            yield k, tri


def _unit_masks(spans, units: int) -> list[int]:
    """Per span, the bit mask of the raster units whose pixels it holds (px mod units)."""
    out = []
    for k in range(spans.shape[0]):
        lo, hi = int(spans[k, S_LO]), int(spans[k, S_HI])
        mask = 0
        for px in range(lo, min(hi, lo + units - 1) + 1):
            mask |= 1 << (px % units)
        out.append(mask)
    return out
