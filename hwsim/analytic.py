"""Analytic level of the unit: the functional images, cycles from a closed-form throughput model.

Same config, same timing (hwsim.timing.derive_timing) as the cycle level, no clock-by-clock
simulation.  Once per frame (load_faces) it counts the work the scene gives each block: per
triangle its rows and, with hwsim.span_generator.span_counts, its spans and fragments; per
raster unit (px mod units) its fragments; per memory bank (the same interleave as the cycle
model) its fragments.  Per pass, with the pass's write counts from the functional peel, each
block's busy time is
    bus        triangles x triangle_bytes / bus bytes per clock    (display list: 1 triangle/clock
               after the first pass)
    setup      triangles x setup.cycles_per_triangle
    span_gen   rows x span_gen.cycles_per_span
    iterator   max over units of fragments_u / pixels_per_clock
    fragment   max over units of fragments_u x issue interval (1 hardwired, program cycles microcoded)
    memory     max over banks of the clocks the bank is held: each fragment's read(s), and for
               the fraction of fragments that write (z_writes / fragments, assumed the same in
               every bank) the read-modify-write hold and the id write
and the pass takes   max(busy times) + fill,   fill = the first triangle's trip through the
pipeline (its bus transfer, setup, one row, the fragment latency).  Stalls from short-term
imbalance between blocks (a FIFO momentarily full or empty, two fragments wanting one bank)
are not modelled; tests/test_analytic.py states the agreement with the cycle level.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hwsim.pipeline import host_pass_cycles
from hwsim.span_generator import row_range, row_span, span_counts
from hwsim.timing import derive_timing, summarize, triangle_bytes
from hwsim.unit import PassResult, Unit


@njit(cache=True)
def frame_work(X, Y, bias, area2, width, height, one, units, banks_x, banks_y):
    """Per frame: (rows walked, culled triangles, fragments per unit, fragments per bank)."""
    per_unit = np.zeros(units, np.int64)
    per_bank = np.zeros(banks_x * banks_y, np.int64)
    rows = 0
    culled = 0
    for t in range(X.shape[0]):
        first, last = row_range(Y, t, one, height)
        if area2[t] == 0 or first > last:
            culled += 1
            continue
        for py in range(first, last + 1):
            rows += 1
            lo, hi = row_span(X, Y, bias, t, py, one, width)
            by = banks_x * (py % banks_y)
            for px in range(lo, hi + 1):
                per_unit[px % units] += 1
                per_bank[px % banks_x + by] += 1
    return rows, culled, per_unit, per_bank


class AnalyticUnit(Unit):
    """Functional images and counts; cycles from the closed-form model of the same config."""

    fidelity = "analytic"

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        self.timing = derive_timing(config, program, z_bits)
        self.work = None

    def load_faces(self, triangles: np.ndarray) -> None:
        super().load_faces(triangles)
        t = self.tris
        cfg = self.config
        spans, frags = span_counts(t.X, t.Y, t.bias, t.area2, self.width, self.height, self.one)
        rows, culled, per_unit, per_bank = frame_work(
            t.X, t.Y, t.bias, t.area2, self.width, self.height, self.one, int(cfg.get("zunit.raster_units")),
            int(cfg.get("memory.banks_x")), int(cfg.get("memory.banks_y")))
        self.work = {"triangles": t.count, "spans": int(spans.sum()), "fragments": int(frags.sum()),
                     "rows": int(rows), "culled": int(culled), "per_unit": per_unit, "per_bank": per_bank}

    def stage_cycles(self, index: int, z_writes: int, id_writes: int) -> dict:
        """Busy clocks of each block in pass `index` (the closed form above)."""
        cfg, tm, w = self.config, self.timing, self.work
        T = w["triangles"]
        bus_pass = index == 0 or not bool(cfg.get("host.display_list"))
        bpc = float(cfg.get("host.bus_bytes_per_s")) * tm.period_ns * 1e-9
        F = max(w["fragments"], 1)
        pw_z = z_writes / F
        pw_id = id_writes / F
        shared = bool(cfg.get("memory.shared_banks"))
        pz = tm.reads_previous_z
        rd = tm.read_cycles_z * (2 if shared and pz else 1)
        z_hold = rd + pw_z * (max(rd + tm.turnaround, tm.decision_latency) - rd + tm.write_cycles_z)
        if shared:
            z_hold += pw_id * tm.write_cycles_id
            if not pw_z:
                z_hold += pw_id * (max(rd + tm.turnaround, tm.decision_latency) - rd)
        bank = w["per_bank"].max(initial=0)
        memory = bank * z_hold
        if not shared:
            memory = max(memory, bank * (tm.read_cycles_z if pz else 0), bank * pw_id * tm.write_cycles_id)
        unit_max = w["per_unit"].max(initial=0)
        return {
            "bus": T * triangle_bytes(cfg) / bpc if bus_pass else float(T),
            "setup": float(T * int(cfg.get("setup.cycles_per_triangle"))),
            "span_gen": float(w["rows"] * int(cfg.get("span_gen.cycles_per_span"))),
            "iterator": unit_max / float(cfg.get("zunit.pixels_per_clock")),
            "fragment": float(unit_max * tm.issue_interval),
            "memory": float(memory),
        }

    def fill_cycles(self, index: int) -> float:
        """The first triangle's trip through the pipeline (and the last fragment's drain)."""
        cfg, tm = self.config, self.timing
        bus_pass = index == 0 or not bool(cfg.get("host.display_list"))
        bpc = float(cfg.get("host.bus_bytes_per_s")) * tm.period_ns * 1e-9
        first = math.ceil(triangle_bytes(cfg) / bpc) if bus_pass else 1
        return (first + int(cfg.get("setup.cycles_per_triangle")) + int(cfg.get("span_gen.cycles_per_span"))
                + 2 + tm.fragment_latency)

    def _draw(self, index: int) -> PassResult:
        r = super()._draw(index)
        stages = self.stage_cycles(index, r.z_writes, r.id_writes)
        bound = max(stages, key=stages.get)
        cycles = int(math.ceil(stages[bound] + self.fill_cycles(index)))
        w, cfg, tm = self.work, self.config, self.timing
        zb = self.depth.word_bytes
        idb = (int(cfg.get("memory.id_bits")) + 7) // 8
        bus_pass = index == 0 or not bool(cfg.get("host.display_list"))
        ncmp = sum(op.kind == "compare" for wd in self.program.words for op in wd)
        rb, rb_cycles, clear = host_pass_cycles(cfg, tm, self.depth, self.width, self.height)
        counters = {
            "pass.cycles": cycles,
            "bus.triangles": w["triangles"] if bus_pass else 0,
            "bus.bytes": w["triangles"] * triangle_bytes(cfg) if bus_pass else 0,
            "display_list.triangles": 0 if bus_pass else w["triangles"],
            "setup.triangles": w["triangles"],
            "setup.culled": w["culled"],
            "span_gen.rows": w["rows"],
            "span_gen.spans": w["spans"],
            "zunit.fragments": r.fragments,
            "zunit.compares": r.fragments * ncmp,
            "zunit.z_writes": r.z_writes,
            "zunit.id_writes": r.id_writes,
            "memory.z_buffer.reads": r.fragments,
            "memory.z_buffer.bytes_read": r.fragments * zb,
            "memory.z_buffer.writes": r.z_writes,
            "memory.z_buffer.bytes_written": r.z_writes * zb,
            "memory.previous_z.reads": r.fragments if tm.reads_previous_z else 0,
            "memory.previous_z.bytes_read": r.fragments * zb if tm.reads_previous_z else 0,
            "memory.item_buffer.writes": r.id_writes,
            "memory.item_buffer.bytes_written": r.id_writes * idb,
            "readback.bytes": rb,
            "readback.cycles": rb_cycles,
            "clear.cycles": clear,
        }
        for name, value in stages.items():
            counters[f"analytic.stage_cycles.{name}"] = int(math.ceil(value))
        counters[f"analytic.bound.{bound}"] = 1
        r.cycles = cycles
        r.counters = counters
        return r

    def timing_summary(self) -> dict:
        out = summarize(self.timing, self.passes, self.config)
        bounds = [k.split(".")[-1] for p in self.passes for k in p.counters if k.startswith("analytic.bound.")]
        out["bound_by_pass"] = bounds
        return out
