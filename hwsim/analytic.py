"""Analytic level of the unit: the functional images, cycles from the pipeline's event-time recurrences.

Same config, same timing (hwsim.timing.derive_timing), same spans (hwsim.span_generator.frame_spans) as
the cycle level, but no clock loop.  Each event of the pass gets its clock from the events it
waits on, in draw order, as a max-plus recurrence (one evaluation per triangle, span and fragment):

  bus        triangle t is sent when the bus credit reaches its bytes (host.bus_bytes_per_s),
             or one per clock from the display list, and not before setup took triangle
             t - command_fifo_depth (the command FIFO's slot)
  setup      takes t the clock after it arrives and after the previous triangle left; done
             cycles_per_triangle - 1 clocks later; pushes it when the span generator has taken
             the triangle setup.fifo_depth earlier (culled triangles leave when done)
  span_gen   takes a triangle the clock after setup pushed it; a span is ready cycles_per_span
             x (rows since the previous span) clocks after the previous push, and is pushed when
             every raster unit it reaches has released its span span_gen.fifo_depth earlier;
             the units see it the clock after
  iterator   per raster unit (pixels px mod units): takes a span when it is visible and the
             previous span is done, one fragment per 1 / pixels_per_clock clocks of room,
             a slot of the fragment FIFO freed when the fragment unit issued the fragment
             fragment_fifo_depth earlier
  fragment   per raster unit: issues a fragment at the earliest clock >= the clock after its
             push and >= the previous issue + issue interval at which its banks are free:
             the Z bank (previous_Z bank) free, the id bank free at the decision; the bank is
             then held exactly as the cycle level holds it (read; read-modify-write when the
             fragment writes Z, with the id write too on shared banks; id write from the
             decision), using the fragment's own write flags from the functional pass
  pass       cycles = max(clock after the last event, last bank release / decision)

These are the cycle level's rules (hwsim/pipeline.py), so the per-row bank conflicts, the
read-modify-write hold and the raster-unit interleave are in the recurrence.  Where each bank
of a bank row serves one raster unit (banks_x a multiple of raster_units) a bank sees its
fragments in that unit's order and the recurrence is the cycle level's schedule: equal cycles.
Where units share banks, the fragments of a span are taken in the order in which they can
issue (lower unit first on a tie, as the kernel evaluates them), but spans in draw order,
while the kernel's units may be spans apart; the pass is marked out of range when fragments
waited for banks another unit held more than `SHARED_BANK_LIMIT` of its unit-clocks
(`analytic.in_range` = 0, the reason in `AnalyticUnit.out_of_range`).  Bound: hwsim/fidelity.toml,
tested in tests/test_analytic.py on generated workloads x presets x knobs.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hwsim.base import PassResult, SpanUnit, register
from hwsim.functional import replay_pass_in_order
from hwsim.span_generator import S_GAP, S_HI, S_LO, S_ROW, S_Z0
from hwsim.timing import F_PPC, P_ISSUE, P_NCMP, P_SETUP, P_SPAN, kernel_params, memory_params, \
    upstream_params
from hwsim.zunit import WRITE_ID, WRITE_Z

# The pass is out of range when fragments waited, for banks that another raster unit held, more
# unit-clocks than this fraction of the pass's unit-clocks (the recurrence orders such grabs by
# draw order, not by clock).
SHARED_BANK_LIMIT = 0.005

# Results of `pass_clocks` (int64 slots): cycles, and the fragment units' unit-clocks of waiting
# (fifo_empty, a bank busy with a read / write, a bank held by a read-modify-write, of these the
# clocks a bank another raster unit held), and the most fragments one raster unit took.
O_CYCLES, O_EMPTY, O_MEM, O_RMW, O_SHARED_WAIT, O_UNIT_MAX = range(6)
N_OUT = 6
LONG_WAIT = 4096        # clocks: a bus or iterator credit this far off is stepped at once


@njit(cache=True)
def pass_clocks(span0, tri_rows, tri_tail, spans, flags, ip, fp, bus_pass, units, width, out):
    """The pass's clocks by the recurrence of the module docstring; fills `out` (O_* slots), returns cycles.

    `flags`: each fragment's write flags (WRITE_Z, WRITE_ID) in draw order (the order of `spans`).
    """
    T = tri_rows.shape[0]
    U = units
    issue, decide, rd_z, wr_z, wr_id, turn, reads_pz, bx, by, shared = memory_params(ip)
    setup_cycles, row_clocks, cmd_depth, set_depth, span_depth, frag_depth, bpc, tri_bytes, ppc = \
        upstream_params(ip, fp)
    rd = rd_z * 2 if (shared and reads_pz) else rd_z
    hold_rmw = max(rd + turn, decide)

    # each FIFO: the clock each of its last `depth` items left it, item n at n mod depth
    cmd_out = np.zeros(cmd_depth, np.int64)          # setup's take of triangle t
    set_out = np.zeros(set_depth, np.int64)          # the span generator's take of drawn triangle j
    span_out = np.zeros((U, span_depth), np.int64)   # the iterator's last push of unit u's n-th span
    frag_out = np.zeros((U, frag_depth), np.int64)   # the issue of unit u's n-th fragment
    n_span = np.zeros(U, np.int64)
    n_frag = np.zeros(U, np.int64)
    it_free = np.zeros(U, np.int64)                  # first clock the iterator can take a span
    it_next = np.zeros(U, np.int64)                  # first clock the iterator can push its next fragment
    it_credit = np.zeros(U)
    fu_next = np.zeros(U, np.int64)                  # first clock the fragment unit can issue
    next_px = np.zeros(U, np.int64)                  # the unit's next pixel of the current span
    exclusive = bx % U == 0                          # each bank (of a bank row) serves one raster unit
    unit_of = np.empty(width + U, np.int64)          # px mod units, px mod banks_x: tables, no division
    bank_x = np.empty(width + U, np.int64)
    for px in range(width + U):
        unit_of[px] = px % U
        bank_x[px] = px % bx
    ppc_one = ppc >= 1.0
    frag_pos = np.zeros(U, np.int64)                 # n_frag[u] mod fragment_fifo_depth
    nb = bx * by
    z_free = np.zeros(nb, np.int64)                  # bank free clocks (all three buffers when shared)
    z_rmw = np.zeros(nb, np.bool_)                   # the Z bank's last hold was a read-modify-write
    z_unit = np.full(nb, -1, np.int64)               # the unit that holds it
    p_free = np.zeros(nb, np.int64)
    p_unit = np.full(nb, -1, np.int64)
    i_free = np.zeros(nb, np.int64)
    i_unit = np.full(nb, -1, np.int64)

    bus_prev = -1
    credit = 0.0
    su_free = 0
    sg_free = 0
    drawn = 0
    last_up = 0
    last_issue = 0
    last_done = 0
    mem = 0
    rmw = 0
    shared_wait = 0
    for t in range(T):
        # ---- bus / display list
        room = cmd_out[t % cmd_depth]
        if bus_pass:
            q = bus_prev + 1
            if credit < tri_bytes:
                q = bus_prev
                gap = (tri_bytes - credit) / bpc
                if gap > LONG_WAIT:                  # a slow bus: the clocks at once (float sums differ)
                    n = np.int64(math.ceil(gap))
                    credit += n * bpc
                    q += n
                while credit < tri_bytes:            # clock by clock: the cycle level's float sums
                    credit += bpc
                    q += 1
            bus = max(q, room)
            credit -= tri_bytes
        else:
            bus = max(bus_prev + 1, room)
        bus_prev = bus
        # ---- setup
        take = max(bus + 1, su_free)
        cmd_out[t % cmd_depth] = take
        done = take + setup_cycles - 1
        if tri_rows[t] == 0:                         # culled after its setup time
            su_free = done + 1
            last_up = max(last_up, done, bus)
            continue
        push = max(done, set_out[drawn % set_depth])
        su_free = push + 1
        # ---- span generator
        g = max(push + 1, sg_free)
        set_out[drawn % set_depth] = g
        drawn += 1
        k0 = span0[t]
        k1 = span0[t + 1]
        prev = g                                     # the clock the row timer restarts
        for k in range(k0, k1):
            row = spans[k, S_ROW]
            lo = spans[k, S_LO]
            hi = spans[k, S_HI]
            z0 = spans[k, S_Z0]
            ready = prev + row_clocks * spans[k, S_GAP] - 1
            reach = min(U, hi - lo + 1)
            slot = ready + 1
            for j in range(reach):
                u = unit_of[lo + j]
                slot = max(slot, span_out[u, n_span[u] % span_depth])
            prev = slot
            visible = slot + 1
            for j in range(reach):
                u = unit_of[lo + j]
                it_next[u] = max(visible, it_free[u])
            yb = bx * (row % by)
            done_px = 0
            for j in range(reach):
                next_px[unit_of[lo + j]] = lo + j
            for _ in range(hi - lo + 1):
                # the next fragment to issue: in pixel order where each bank has one raster unit;
                # else the unit whose next fragment can issue first (lower unit first on a tie,
                # the order in which the cycle level evaluates them)
                best = -1
                best_i = best_px = best_push = best_ready = best_b = 0
                best_f = flags[0]
                best_credit = 0.0
                for j in range(1 if exclusive else reach):
                    if exclusive:
                        px = lo + done_px
                        u = unit_of[px]
                    else:
                        u = unit_of[lo + j]
                        px = next_px[u]
                        if px > hi:
                            continue
                    start = max(it_next[u], frag_out[u, frag_pos[u]])
                    c = it_credit[u]
                    fpush = start
                    if not ppc_one:                  # clocks of room until the credit reaches a pixel
                        c += ppc
                        if (1.0 - c) / ppc > LONG_WAIT:
                            n = np.int64(math.ceil((1.0 - c) / ppc))
                            c += n * ppc
                            fpush += n
                        while c < 1.0:
                            c += ppc
                            fpush += 1
                        c = min(c - 1.0, 1.0)
                    ready_fu = max(fpush + 1, fu_next[u])
                    f = flags[z0 + px - lo]
                    b = bank_x[px] + yb
                    i = max(ready_fu, z_free[b])
                    if reads_pz and not shared:
                        i = max(i, p_free[b])
                    if (f & WRITE_ID) != 0 and not shared:
                        i = max(i, i_free[b] - decide)
                    if best < 0 or i < best_i or i == best_i and u < best:
                        best, best_i, best_px, best_push, best_credit, best_ready, best_f, best_b = \
                            u, i, px, fpush, c, ready_fu, f, b
                u, i, px, fpush, ready_fu, f, b = best, best_i, best_px, best_push, best_ready, best_f, best_b
                done_px += 1
                next_px[u] = px + U
                it_credit[u] = best_credit
                it_next[u] = fpush + 1
                # ---- fragment unit: issue at i, hold the banks
                wz = (f & WRITE_Z) != 0
                wid = (f & WRITE_ID) != 0
                if i > ready_fu:
                    kind_rmw = z_rmw[b]
                    holder = z_unit[b]
                    if reads_pz and not shared and p_free[b] == i:
                        kind_rmw = False
                        holder = p_unit[b]
                    if wid and not shared and i_free[b] - decide == i:
                        kind_rmw = True
                        holder = i_unit[b]
                    if kind_rmw:
                        rmw += i - ready_fu
                    else:
                        mem += i - ready_fu
                    if holder != u:
                        shared_wait += i - ready_fu
                if wz:
                    end = i + hold_rmw + wr_z
                    if shared and wid:
                        end += wr_id
                    z_rmw[b] = True
                elif shared and wid:
                    end = i + hold_rmw + wr_id
                    z_rmw[b] = True
                else:
                    end = i + rd
                    z_rmw[b] = False
                z_free[b] = end
                z_unit[b] = u
                last_done = max(last_done, end, i + decide)
                if reads_pz and not shared:
                    p_free[b] = i + rd_z
                    p_unit[b] = u
                if wid and not shared:
                    s = max(i_free[b], i + decide)
                    i_free[b] = s + wr_id
                    i_unit[b] = u
                    last_done = max(last_done, s + wr_id)
                fu_next[u] = i + issue
                frag_out[u, frag_pos[u]] = i
                frag_pos[u] = frag_pos[u] + 1 if frag_pos[u] + 1 < frag_depth else 0
                n_frag[u] += 1
                last_issue = max(last_issue, i)
            for j in range(reach):
                u = unit_of[lo + j]
                span_out[u, n_span[u] % span_depth] = it_next[u] - 1
                n_span[u] += 1
                it_free[u] = it_next[u]
        if k1 > k0:
            tail = tri_tail[t]
            end = prev + row_clocks * tail - 1 if tail > 0 else prev - 1
            sg_free = max(end + 1, prev)
        else:
            end = g + row_clocks * tri_rows[t] - 1
            sg_free = end + 1
        last_up = max(last_up, end, prev, bus)
    stop = max(last_issue, last_up) + 1              # the clock loop's last clock + 1
    busy = 0                                         # unit-clocks between an issue and the next possible one
    for u in range(U):
        busy += n_frag[u] * issue - max(0, fu_next[u] - stop) if n_frag[u] > 0 else 0
    out[O_CYCLES] = max(stop, last_done)
    out[O_EMPTY] = U * stop - busy - mem - rmw
    out[O_MEM] = mem
    out[O_RMW] = rmw
    out[O_SHARED_WAIT] = shared_wait
    out[O_UNIT_MAX] = n_frag.max()
    return out[O_CYCLES]


@register("analytic")
class AnalyticUnit(SpanUnit):
    """Functional images and counts; cycles from the recurrence over the same spans and write flags."""

    fidelity = "analytic"

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        self.out_of_range: list[str] = []       # why passes were out of range, one line each
        self._stream = None

    def load_faces(self, triangles: np.ndarray) -> None:
        super().load_faces(triangles)
        self.out_of_range = []

    def _stream_of(self, span0, spans, zs):
        """(pixel, stored depth, id) of every fragment in draw order, from the frame's spans; kept for
        the frame when its spans are (under the fragment cache limit)."""
        if self._stream is None:
            lengths = spans[:, S_HI] - spans[:, S_LO] + 1
            first = np.repeat(spans[:, S_ROW] * self.width + spans[:, S_LO] - spans[:, S_Z0], lengths)
            pixel = first + np.arange(zs.shape[0])
            face = np.repeat(self.tris.ids[np.repeat(np.arange(self.tris.count), np.diff(span0))], lengths)
            stream = (pixel, zs, face.astype(np.uint32))
            if self._spans is None:              # over the cache limit: not kept
                return stream
            self._stream = stream
        return self._stream

    def _draw(self, index: int) -> PassResult:
        t = self.tris
        cfg, tm = self.config, self.timing
        span0, rows, tail, spans, zs = self._frame_spans()
        pixel, depth, face = self._stream_of(span0, spans, zs)
        flags = np.empty(zs.shape[0], np.uint8)
        frags, zw, iw, mod = replay_pass_in_order(pixel, depth, face, self.table, self.z_buffer.reshape(-1),
                                                  self.previous_z.reshape(-1), self.item_buffer.reshape(-1), flags)
        r = PassResult(index, int(frags), int(zw), int(iw), bool(mod), t.count)
        bus_pass = index == 0 or not bool(cfg.get("host.display_list"))
        ip, fp = kernel_params(cfg, self.program, tm, bus_pass, True, self.width, self.height, t.count)
        units = int(cfg.get("zunit.raster_units"))
        out = np.zeros(N_OUT, np.int64)
        cycles = int(pass_clocks(span0, rows, tail, spans, flags, ip, fp, bus_pass, units, self.width, out))
        reasons = []
        if out[O_SHARED_WAIT] > SHARED_BANK_LIMIT * cycles * units:
            reasons.append(f"raster units waited {int(out[O_SHARED_WAIT]):,} unit-clocks for banks another unit "
                           f"held (over {SHARED_BANK_LIMIT:.1%} of the pass; banks_x = {int(cfg.get('memory.banks_x'))}"
                           f" with {units} raster units)")
        for why in reasons:
            self.out_of_range.append(f"pass {index}: {why}")
        zb, idb, ncmp = tm.z_bytes, tm.id_bytes, int(ip[P_NCMP])
        rb, rb_cycles, clear = tm.host_pass_cycles(self.width, self.height)
        n_rows = int(rows.sum())
        r.cycles = cycles
        r.counters = {
            "pass.cycles": cycles,
            "bus.triangles": t.count if bus_pass else 0,
            "bus.bytes": t.count * tm.triangle_bytes if bus_pass else 0,
            "display_list.triangles": 0 if bus_pass else t.count,
            "setup.triangles": t.count,
            "setup.culled": int(np.count_nonzero(rows == 0)),
            "span_gen.rows": n_rows,
            "span_gen.spans": int(spans.shape[0]),
            "zunit.fragments": r.fragments,
            "zunit.compares": r.fragments * ncmp,
            "zunit.z_writes": r.z_writes,
            "zunit.id_writes": r.id_writes,
            "zunit.stall_cycles.fifo_empty": int(out[O_EMPTY]),
            "zunit.stall_cycles.memory_bandwidth": int(out[O_MEM]),
            "zunit.stall_cycles.rmw_turnaround": int(out[O_RMW]),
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
            "analytic.in_range": int(not reasons),
        }
        stages = {                           # busy clocks of each block (the throughput bounds)
            "bus": tm.bus_clocks(t.count) if bus_pass else float(t.count),
            "setup": float(t.count * ip[P_SETUP]),
            "span_gen": float(n_rows * ip[P_SPAN]),
            "iterator": out[O_UNIT_MAX] / fp[F_PPC],
            "fragment": float(out[O_UNIT_MAX] * ip[P_ISSUE]),
        }
        for name, value in stages.items():
            r.counters[f"analytic.stage_cycles.{name}"] = int(math.ceil(value))
        r.counters[f"analytic.bound.{max(stages, key=stages.get)}"] = 1
        return r

    def timing_summary(self) -> dict:
        out = super().timing_summary()
        out["bound_by_pass"] = [k.split(".")[-1] for p in self.passes for k in p.counters
                                if k.startswith("analytic.bound.")]
        out["analytic_in_range"] = not self.out_of_range
        out["analytic_out_of_range"] = list(self.out_of_range)
        return out
