"""Cycle level of the unit: the raster pipeline simulated clock by clock in one numba kernel.

Blocks (in pipeline order) and what passes between them:

  host bus / display list --cmd FIFO--> setup --setup FIFO--> span generator
      --span FIFO (one per raster unit)--> Z iterator --fragment FIFO--> fragment unit <--> memory

  bus          triangles arrive at host.bus_bytes_per_s (triangle record bytes each); with
               host.display_list the bus is paid in the frame's first pass only and later passes
               are fed from the resident list at one triangle per clock.
  setup        setup.cycles_per_triangle per triangle; drops degenerate / off-image triangles.
  span_gen     edge walking: span_gen.cycles_per_span per row in the triangle's y extent,
               coverage from hwsim.span_generator.row_range / row_span (the exact rule, done
               once per frame by `frame_spans`); a span is sent to the raster units whose pixels
               (px mod units) it contains.
  iterator     per raster unit: the unit's pixels of each span, zunit.pixels_per_clock, the
               fragment's depth from span_generator.fragment_depth and zunit.quantize.
  fragment     per raster unit: one fragment every `issue_interval` clocks (1 hardwired, the
               program's micro-cycles when microcoded); reads its Z_buffer (and previous_Z)
               word, EXECUTES the micro-program (microcode.execute.execute) and writes where
               the program says.
  memory       z_buffer, previous_z and item_buffer, each banks_x x banks_y banks interleaved
               by pixel (bank = px mod banks_x + banks_x (py mod banks_y)), or one shared bank
               set (memory.shared_banks).  A read holds its bank read_cycles; a fragment that
               writes Z holds the Z bank as a read-modify-write until its write ends
               (max(read + turnaround, decision latency) + write); an id write holds its bank
               from the decision for write_cycles.  A fragment issues only when its banks are
               free; otherwise it stalls (memory_bandwidth, or rmw_turnaround when the bank is
               held by a read-modify-write).  Holding the bank through the write also makes a
               later read of the same pixel wait for the write: the read-after-write hazard.

Within a clock, blocks are evaluated from the fragment unit back to the bus, so a FIFO slot
freed in a clock can be refilled in the same clock and data moves at most one block per
clock.  Each pixel belongs to one raster unit and each unit works in order, so per pixel the
fragments are applied in the functional order: the images are bit-identical to the
functional peel (hwsim.functional.draw_pass).

The code follows the diagram.  Each block is one step function over its own state (a tuple of
scalars: `Bus`, `Setup`, `SpanGen`; the raster units' columns of `ru`) and the FIFOs it reads
and writes, passed explicitly (a FIFO is a buffer and its `Ring` state): `bus`, `setup`,
`span_gen`, `iterator`, `fragment_unit` and, for the memory, `bank_wait` / `bank_issue`.  A step
returns the block's new state and what it did (took, pushed, popped, starved); `clock_loop`
calls them in the order above and wakes the neighbours.  The step functions are inlined, and
`clock_loop` is compiled without reference counting (it allocates nothing; `run_pass`
allocates the buffers), so passing arrays to them costs nothing per clock.

Host speed: the loop visits only clocks on which a block can act, and this clock skipping is
written once, in `clock_loop`.  The span generator, setup and bus are each evaluated on their
own due clock (`sg_next` / `su_next` / `bus_next_clock`) or when a neighbour frees or fills
their FIFO, and count the clocks they only waited or counted down through when next evaluated
(`*_catch_up` from their sync clock).  A take of the next clock (the span generator's
`sg_take`, setup's `su_take`) or a span push of the next clock is done on the event's clock
when nothing observes the difference; when the raster units have nothing to do
(`quiet_clocks`) the loop jumps to the next due clock and adds their idle counters at once,
with the same starved-by cause (`upstream_cause`) as a clock stepped.  With one raster unit at one
pixel per clock, a triangle the span generator takes while the raster unit is idle and setup counts
down the next one is done at once (`triangle_run`: span by span and fragment by fragment, the clocks
between counted in closed form) when it ends before setup's or the bus's next event; otherwise it is
stepped.  In a display-list pass the loop then goes from setup finish to setup finish while nothing
after setup has work between them.  Results are those of evaluating every clock (skip_quiet_clocks =
False), which the tests compare against.

`execute_mode`: "every" runs microcode.execute.execute on every fragment; "memo" (default)
runs it on a fragment whose (z, Z_buffer, previous_Z) order relation has not yet occurred in
the pass and replays those flags for later fragments with the same relation.  Both are exact
(a program of this ISA is a function of those order relations, see microcode.execute); the
memo only saves host time (execute allocates its register file on every call).

Traces (hwsim.trace): `run_pass(..., trace, window)` with a buffer records every block's state
clock by clock; the `if trace is not None:` blocks are compiled out of the untraced kernel.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from hwsim import fifo, stats, trace as tr
from hwsim.base import PassResult, SpanUnit, register
from hwsim.config import ConfigError
from hwsim.span_generator import S_GAP, S_HI, S_LO, S_ROW, S_Z0
from hwsim.stats import (C_BUS_BUSY, C_BUS_BYTES, C_BUS_FULL, C_BUS_TRIS, C_BY_BUS, C_BY_FILL, C_BY_ITER, C_BY_SETUP,
                         C_BY_SPAN, C_DL_TRIS, C_IT_EMPTY, C_IT_FRAGS, C_IT_FULL, C_IT_SPANS, C_MI_BUSY, C_MI_BWRITE,
                         C_MI_WRITES, C_MP_BREAD, C_MP_BUSY, C_MP_READS, C_MZ_BREAD, C_MZ_BUSY, C_MZ_BWRITE,
                         C_MZ_READS, C_MZ_WRITES, C_PASS_CYCLES, C_SG_BUSY, C_SG_EMPTY, C_SG_FULL, C_SG_ROWS,
                         C_SG_SPANS, C_SG_TRIS, C_SU_BUSY, C_SU_CULLED, C_SU_EMPTY, C_SU_FULL, C_SU_TRIS, C_ZU_BUSY,
                         C_ZU_CMP, C_ZU_EMPTY, C_ZU_FRAGS, C_ZU_IW, C_ZU_LOGIC, C_ZU_MEM, C_ZU_RMW, C_ZU_ZW)
from hwsim.timing import (F_TRI_BYTES, P_BUS_PASS, P_BX, P_BY, P_IDBYTES, P_ISSUE, P_MAXCYC, P_MEMO, P_NCMP, P_NLOGIC,
                          P_READS_PZ, P_SKIP, P_TRACE0, P_ZBYTES, kernel_params, memory_params, upstream_params)
from hwsim.zunit import SET_MODIFIED, WRITE_ID, WRITE_Z, relation_index
from microcode.execute import execute_regs

NEVER = 1 << 62
RUN_FRAGMENTS = 256     # triangle_run takes triangles of at most this many fragments (and spans)


# Per raster unit state (columns of the kernel's `ru`): Z iterator (active, its span's triangle, row,
# next pixel, last pixel, depth index, FIFO slot), fragment unit (next issue clock, cached flags of
# the head fragment while it stalls or -1), span FIFO and fragment FIFO (head, count).
(R_ACTIVE, R_T, R_PY, R_PX, R_HI, R_ZI, R_S, R_NEXT, R_FLAGS, R_SHEAD, R_SN, R_FHEAD, R_FN) = range(13)
R_FIELDS = 13

# Each block's own state, a tuple of scalars that its step function takes and returns (numba keeps
# them in registers, and the step functions are inlined).
Ring = namedtuple("Ring", "head n")                 # a FIFO's state: head slot, items queued
Bus = namedtuple("Bus", "next credit")              # next triangle to send, bytes of credit (float)
Setup = namedtuple("Setup", "tri rem cull")         # triangle held (-1 none), clocks left, culled
# span generator: triangle walked (-1 none), its next span k (kend past its last), clocks into the
# current stretch of rows (timer) and its length (target), the finished span waiting for FIFO room
# (pending: triangle t, row, lo..hi, depth offset z0), the clock whose raster units still see it held
SpanGen = namedtuple("SpanGen", "tri k kend timer target pending t row lo hi z0 hold")
# the fragment units' running totals: fragments issued, z and id writes, modified, last bank release
Tally = namedtuple("Tally", "fragments z_writes id_writes modified last_done")


@njit(cache=True, inline="always")
def push(buf, ring, depth, value):
    """`ring` after queueing `value` in `buf` (only when ring.n < depth)."""
    buf[fifo.tail_slot(ring.head, ring.n, depth)] = value
    return Ring(ring.head, ring.n + 1)


@njit(cache=True, inline="always")
def pop(buf, ring, depth):
    """(the head item of `buf`, `ring` after taking it) (only when ring.n > 0)."""
    return buf[ring.head], Ring(fifo.next_head(ring.head, depth), ring.n - 1)


# ---- the starved-by cascade: what a fragment unit without a fragment waits on ----------------------

@njit(cache=True, inline="always")
def iterator_busy(ru, span_buf, u, now):
    """Whether unit u's iterator is iterating, or holds a span it sees now."""
    return ru[u, R_ACTIVE] != 0 or ru[u, R_SN] > 0 and span_buf[u, ru[u, R_SHEAD], 5] <= now


@njit(cache=True, inline="always")
def upstream_cause(sg, set_n, su, cmd_n, bus_next, T, now):
    """The starved_by counter of a clock on which the raster units wait on the upstream."""
    if sg.tri >= 0 or sg.pending or sg.hold == now or set_n > 0:
        return C_BY_SPAN
    if su.tri >= 0 or cmd_n > 0:
        return C_BY_SETUP
    return C_BY_BUS if bus_next < T else C_BY_FILL


# ---- memory: the banks of z_buffer, previous_z and the item buffer ---------------------------------

@njit(cache=True, inline="always")
def bank_wait(bank, b, now, wid, decide, reads_pz, shared, mp, mi):
    """-1 when bank b of each memory the fragment uses is free for it now, else whether the bank that
    blocks it is held by a write (1: rmw_turnaround) or not (0: memory_bandwidth)."""
    if bank[0, b, 0] > now:
        return bank[0, b, 1]
    if reads_pz and not shared and bank[mp, b, 0] > now:
        return bank[mp, b, 1]
    if wid and not shared and bank[mi, b, 0] > now + decide:
        return bank[mi, b, 1]
    return -1


@njit(cache=True, inline="always")
def bank_issue(bank, b, now, wz, wid, mem, counters, trace, t0, bcol):
    """Reserve bank b for a fragment issued now: its reads, the program's decision after `decide`
    clocks, the writes after that.  Returns the clock the last reservation ends."""
    decide, rd_z, wr_z, wr_id, turn, reads_pz, shared, mp, mi, nb = mem
    rd = rd_z * 2 if (shared and reads_pz) else rd_z
    if wz:
        end = now + max(rd + turn, decide) + wr_z
        if shared and wid:
            end += wr_id
        bank[0, b, 1] = 1
    elif shared and wid:
        end = now + max(rd + turn, decide) + wr_id
        bank[0, b, 1] = 1
    else:
        end = now + rd
        bank[0, b, 1] = 0
    bank[0, b, 0] = end
    counters[C_MZ_BUSY] += end - now
    done = max(end, now + decide)
    if reads_pz and not shared:
        bank[mp, b, 0] = now + rd_z
        bank[mp, b, 1] = 0
        counters[C_MP_BUSY] += rd_z
    if wid and not shared:
        start = max(bank[mi, b, 0], now + decide)
        bank[mi, b, 0] = start + wr_id
        bank[mi, b, 1] = 1
        counters[C_MI_BUSY] += wr_id
        done = max(done, start + wr_id)
    if trace is not None:
        trace_fill(trace, now - t0, end - t0, bcol + b, 1)
        if reads_pz and not shared:
            trace_fill(trace, now - t0, now + rd_z - t0, bcol + mp * nb + b, 1)
        if wid and not shared:
            trace_fill(trace, bank[mi, b, 0] - wr_id - t0, bank[mi, b, 0] - t0, bcol + mi * nb + b, 1)
    return done


# ---- fragment unit ------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def program_flags(code, z, zb, pz, reads_pz, memo, memo_on, dreg, creg):
    """The program's write flags for depth z against Z_buffer zb and previous_Z pz: executed, or
    replayed from `memo` for an order relation already executed this pass."""
    if not memo_on:
        return np.int64(execute_regs(code, z, zb, pz, dreg, creg))
    rel = relation_index(z, zb, pz if reads_pz else np.inf)
    flags = memo[rel]
    if flags < 0:
        flags = np.int64(execute_regs(code, z, zb, pz, dreg, creg))
        memo[rel] = flags
    return flags


@njit(cache=True, inline="always")
def fragment_unit(u, now, tally, ru, frag_buf, frag_z, frag_depth, bank, bank_x, bank_y, mem, issue, code, memo,
                  memo_on, dreg, creg, z_buffer, previous_z, item_buffer, ids, cover, record, counters,
                  trace, t0, bcol, cond_of):
    """Unit u's fragment unit on clock `now`: issue the head of its fragment FIFO when its banks are free
    (memory), apply the program's writes.  Returns (tally, starved: ready with an empty FIFO)."""
    if now < ru[u, R_NEXT]:
        return tally, False
    if ru[u, R_FN] == 0:
        counters[C_ZU_EMPTY] += 1
        if trace is not None:
            trace_set(trace, now - t0, tr.unit_column(u, tr.U_FRAG), tr.ST_EMPTY)
        return tally, True
    decide, reads_pz, shared, mp, mi = mem[0], mem[5], mem[6], mem[7], mem[8]
    slot = ru[u, R_FHEAD]
    px = frag_buf[u, slot, 1]
    py = frag_buf[u, slot, 2]
    z = frag_z[u, slot]
    flags = ru[u, R_FLAGS]                  # kept while the fragment stalls
    if flags < 0:
        flags = program_flags(code, z, z_buffer[py, px], previous_z[py, px], reads_pz, memo, memo_on, dreg, creg)
        ru[u, R_FLAGS] = flags
        if trace is not None:
            execute_regs(code, z, z_buffer[py, px], previous_z[py, px], dreg, creg)
            cond_of[u] = condition_bits(creg)
    wz = (flags & WRITE_Z) != 0
    wid = (flags & WRITE_ID) != 0
    b = bank_x[px] + bank_y[py]
    blocked = bank_wait(bank, b, now, wid, decide, reads_pz, shared, mp, mi)
    if blocked >= 0:
        counters[C_ZU_RMW if blocked == 1 else C_ZU_MEM] += 1
        if trace is not None:
            trace_set(trace, now - t0, tr.unit_column(u, tr.U_FRAG), tr.ST_RMW if blocked == 1 else tr.ST_MEM)
        return tally, False
    done = bank_issue(bank, b, now, wz, wid, mem, counters, trace, t0, bcol)
    if wz:
        z_buffer[py, px] = z
    if wid:
        item_buffer[py, px] = ids[frag_buf[u, slot, 0]]
    if record:
        cover[py, px] += 1
    ru[u, R_FLAGS] = -1
    ru[u, R_NEXT] = now + issue
    ru[u, R_FHEAD] = fifo.next_head(slot, frag_depth)
    ru[u, R_FN] -= 1
    if trace is not None:
        trace_fill(trace, now - t0, now + issue - t0, tr.unit_column(u, tr.U_FRAG), tr.ST_BUSY)
        trace_set(trace, now + decide - 1 - t0, tr.unit_column(u, tr.U_DECIDE), 1)
        trace_set(trace, now + decide - 1 - t0, tr.unit_column(u, tr.U_COND), cond_of[u])
        trace_set(trace, now + decide - 1 - t0, tr.unit_column(u, tr.U_FLAGS), flags)
    return Tally(tally.fragments + 1, tally.z_writes + wz, tally.id_writes + wid,
                 tally.modified or (flags & SET_MODIFIED) != 0, max(tally.last_done, done)), False


# ---- Z iterator -----------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def iterator(u, now, ru, span_buf, span_depth, frag_buf, frag_z, frag_depth, it_credit, ppc, zs, U, unit_of,
             first_of, counters, trace, t0):
    """Unit u's Z iterator on clock `now`: take the head span of its span FIFO once visible, push its
    pixels of the unit (one per 1 / pixels_per_clock clocks) while the fragment FIFO has room.
    Returns whether the span left its FIFO (its last pixel pushed)."""
    if trace is not None:
        trace_set(trace, now - t0, tr.unit_column(u, tr.U_ITER), tr.ST_BUSY)
    if ru[u, R_ACTIVE] == 0:
        if ru[u, R_SN] == 0 or span_buf[u, ru[u, R_SHEAD], 5] > now:
            counters[C_IT_EMPTY] += 1
            if trace is not None:
                trace_set(trace, now - t0, tr.unit_column(u, tr.U_ITER), tr.ST_EMPTY)
            return False
        s = ru[u, R_SHEAD]                    # the head span stays queued until iterated
        lo = span_buf[u, s, 2]
        ru[u, R_S] = s
        ru[u, R_T] = span_buf[u, s, 0]
        ru[u, R_PY] = span_buf[u, s, 1]
        ru[u, R_PX] = lo + first_of[u, unit_of[lo]]
        ru[u, R_HI] = span_buf[u, s, 3]
        ru[u, R_ZI] = span_buf[u, s, 4] + first_of[u, unit_of[lo]]
        ru[u, R_ACTIVE] = 1
        counters[C_IT_SPANS] += 1
    if ru[u, R_FN] >= frag_depth:
        counters[C_IT_FULL] += 1
        if trace is not None:
            trace_set(trace, now - t0, tr.unit_column(u, tr.U_ITER), tr.ST_FULL)
        return False
    popped = False
    c = it_credit[u] + ppc
    if c >= 1.0:
        c -= 1.0
        px = ru[u, R_PX]
        slot = fifo.tail_slot(ru[u, R_FHEAD], ru[u, R_FN], frag_depth)
        ru[u, R_FN] += 1
        frag_buf[u, slot, 0] = ru[u, R_T]
        frag_buf[u, slot, 1] = px
        frag_buf[u, slot, 2] = ru[u, R_PY]
        frag_z[u, slot] = zs[ru[u, R_ZI]]
        ru[u, R_ZI] += U
        counters[C_IT_FRAGS] += 1
        ru[u, R_PX] = px + U
        if px + U > ru[u, R_HI]:
            ru[u, R_ACTIVE] = 0
            ru[u, R_SHEAD] = fifo.next_head(ru[u, R_S], span_depth)
            ru[u, R_SN] -= 1
            popped = True
    it_credit[u] = min(c, 1.0)
    return popped


# ---- span generator -------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def sg_waiting(sg):
    """The counter the span generator adds to on a clock it only waits or counts down (the catch-up)."""
    return C_SG_FULL if sg.pending else C_SG_BUSY if sg.tri >= 0 else C_SG_EMPTY


@njit(cache=True, inline="always")
def sg_take(sg, now, set_buf, setf, set_depth, span0, spans, tri_tail, row_clocks, counters):
    """(span generator, setup FIFO) after taking the head triangle of the setup FIFO on clock `now`;
    its first stretch of rows starts counting at now."""
    t, setf = pop(set_buf, setf, set_depth)
    k, kend = span0[t], span0[t + 1]
    counters[C_SG_TRIS] += 1
    target = row_clocks * (spans[k, S_GAP] if k < kend else tri_tail[t])
    return SpanGen(t, k, kend, 0, target, sg.pending, sg.t, sg.row, sg.lo, sg.hi, sg.z0, sg.hold), setf


@njit(cache=True, inline="always")
def span_gen(sg, now, set_buf, setf, set_depth, span_buf, ru, unit_of, U, span_depth, span0, spans, tri_tail,
             row_clocks, skip_on, counters, trace, t0):
    """The span generator on clock `now` (after its catch-up): push a finished span when every unit it
    reaches has room, take a triangle, walk one clock of rows.  Returns (span generator, setup FIFO,
    whether it took a triangle)."""
    took = False
    if sg.pending:
        if trace is not None:
            trace_set(trace, now - t0, tr.G_SG_TRI, sg.t)
        if span_room(ru, unit_of, sg.lo, sg.hi, U, span_depth):
            push_span(span_buf, ru, unit_of, U, span_depth, sg.t, sg.row, sg.lo, sg.hi, sg.z0, now + 1)
            sg = SpanGen(sg.tri, sg.k, sg.kend, sg.timer, sg.target, False, sg.t, sg.row, sg.lo, sg.hi, sg.z0,
                         sg.hold)
            counters[C_SG_SPANS] += 1
        else:
            counters[C_SG_FULL] += 1
            return sg, setf, took
    if sg.tri < 0:
        if setf.n == 0:
            counters[C_SG_EMPTY] += 1
            return sg, setf, took
        sg, setf = sg_take(sg, now, set_buf, setf, set_depth, span0, spans, tri_tail, row_clocks, counters)
        took = True
    # one row per row_clocks; rows without covered pixels pass with no span
    if trace is not None:
        trace_set(trace, now - t0, tr.G_SG_TRI, sg.tri)
    counters[C_SG_BUSY] += 1
    tri, k, timer, target, pending, hold = sg.tri, sg.k, sg.timer + 1, sg.target, False, sg.hold
    t, row, lo, hi, z0 = sg.t, sg.row, sg.lo, sg.hi, sg.z0
    if timer >= target:
        if k < sg.kend:
            counters[C_SG_ROWS] += spans[k, S_GAP]
            t, row, lo, hi, z0 = tri, spans[k, S_ROW], spans[k, S_LO], spans[k, S_HI], spans[k, S_Z0]
            k += 1
            if skip_on and span_room(ru, unit_of, lo, hi, U, span_depth):
                # the push of the next clock, done now: the units see it from now + 2 as they
                # would, and the span counts as held until then
                push_span(span_buf, ru, unit_of, U, span_depth, t, row, lo, hi, z0, now + 2)
                counters[C_SG_SPANS] += 1
                hold = now + 1
            else:
                pending = True
            target = row_clocks * (spans[k, S_GAP] if k < sg.kend else tri_tail[tri])
        else:
            counters[C_SG_ROWS] += tri_tail[tri]
            target = 0
        timer = 0
        if target == 0:
            tri = -1
    return SpanGen(tri, k, sg.kend, timer, target, pending, t, row, lo, hi, z0, hold), setf, took


@njit(cache=True, inline="always")
def sg_next(sg, now, set_n, ru, unit_of, U, span_depth):
    """The next clock on which the span generator acts (NEVER: woken by an iterator's pop or setup's push)."""
    if sg.pending:
        return now + 1 if span_room(ru, unit_of, sg.lo, sg.hi, U, span_depth) else NEVER
    if sg.tri >= 0:
        return now + sg.target - sg.timer
    return now + 1 if set_n > 0 else NEVER


# ---- setup ----------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def su_waiting(su):
    """The counter setup adds to on a clock it only waits or counts down (the catch-up)."""
    return C_SU_EMPTY if su.tri < 0 else C_SU_BUSY if su.rem > 0 else C_SU_FULL


@njit(cache=True, inline="always")
def su_take(cmd_buf, cmd, cmd_depth, tri_rows, setup_cycles, counters):
    """(setup, command FIFO) after taking the head triangle of the command FIFO."""
    t, cmd = pop(cmd_buf, cmd, cmd_depth)
    counters[C_SU_TRIS] += 1
    return Setup(t, setup_cycles, tri_rows[t] == 0), cmd


@njit(cache=True, inline="always")
def setup(su, now, cmd_buf, cmd, cmd_depth, set_buf, setf, set_depth, tri_rows, setup_cycles, counters, trace, t0):
    """Setup on clock `now` (after its catch-up): take a triangle, count down its setup clocks, then drop it
    (culled) or push it into the setup FIFO.  Returns (setup, command FIFO, setup FIFO, whether it took
    a triangle, whether it pushed one, whether it let one go: pushed or culled)."""
    took = pushed = False
    if su.tri < 0:
        if cmd.n == 0:
            counters[C_SU_EMPTY] += 1
            return su, cmd, setf, took, pushed, False
        su, cmd = su_take(cmd_buf, cmd, cmd_depth, tri_rows, setup_cycles, counters)
        took = True
    if trace is not None:
        trace_set(trace, now - t0, tr.G_SETUP_TRI, su.tri)
    tri, rem = su.tri, su.rem
    if rem > 0:
        rem -= 1
        counters[C_SU_BUSY] += 1
    if rem == 0:
        if su.cull:
            counters[C_SU_CULLED] += 1
            tri = -1
        elif setf.n < set_depth:
            setf = push(set_buf, setf, set_depth, tri)
            tri = -1
            pushed = True
        else:
            counters[C_SU_FULL] += 1
    return Setup(tri, rem, su.cull), cmd, setf, took, pushed, tri < 0


@njit(cache=True, inline="always")
def su_next(su, now, cmd_n):
    """The next clock on which setup acts (NEVER: woken by the bus's push or the span generator's take)."""
    if su.tri >= 0:
        return now + su.rem if su.rem > 0 else NEVER
    return now + 1 if cmd_n > 0 else NEVER


# ---- host bus / display list ----------------------------------------------------------------------

@njit(cache=True, inline="always")
def bus_waiting(bus, tri_bytes):
    """The counter the bus adds to on a clock it only waits or transfers (the catch-up)."""
    return C_BUS_BUSY if bus.credit < tri_bytes else C_BUS_FULL


@njit(cache=True, inline="always")
def bus_catch_up(bus, n, bpc, tri_bytes, counters):
    """The bus after `n` clocks of transfer or waiting (the same float sums as clock by clock)."""
    counters[bus_waiting(bus, tri_bytes)] += n
    credit = bus.credit
    if credit < tri_bytes:
        for _ in range(n):
            credit += bpc
    return Bus(bus.next, credit)


@njit(cache=True, inline="always")
def bus(b, now, cmd_buf, cmd, cmd_depth, T, bus_pass, bpc, tri_bytes, counters):
    """The bus on clock `now` (after its catch-up): transfer, and push the next triangle into the command
    FIFO when its bytes are in (the display list: one triangle a clock).  Returns (bus, command FIFO,
    whether it pushed)."""
    if b.next >= T:
        return b, cmd, False
    credit = b.credit
    if bus_pass and credit < tri_bytes:
        credit += bpc
        counters[C_BUS_BUSY] += 1
    if bus_pass and credit < tri_bytes:
        return Bus(b.next, credit), cmd, False
    if cmd.n >= cmd_depth:
        if bus_pass:
            counters[C_BUS_FULL] += 1
        return Bus(b.next, credit), cmd, False
    cmd = push(cmd_buf, cmd, cmd_depth, b.next)
    if bus_pass:
        credit -= tri_bytes
        counters[C_BUS_TRIS] += 1
    else:
        counters[C_DL_TRIS] += 1
    return Bus(b.next + 1, credit), cmd, True


@njit(cache=True, inline="always")
def bus_next_clock(b, now, cmd_n, cmd_depth, T, bus_pass, bpc, tri_bytes):
    """The next clock on which the bus acts (NEVER: done, or woken by setup's take)."""
    if b.next >= T:
        return NEVER
    if bus_pass and b.credit < tri_bytes:       # (a lower bound: the float sum decides)
        return now + max(1, np.int64((tri_bytes - b.credit) / bpc) - 1)
    return now + 1 if cmd_n < cmd_depth else NEVER


@njit(cache=True, inline="always")
def sg_catch_up(sg, n, counters):
    """The span generator after `n` clocks on which it only waited or counted down."""
    counters[sg_waiting(sg)] += n
    timer = sg.timer + n if not sg.pending and sg.tri >= 0 else sg.timer
    return SpanGen(sg.tri, sg.k, sg.kend, timer, sg.target, sg.pending, sg.t, sg.row, sg.lo, sg.hi, sg.z0,
                   sg.hold)


@njit(cache=True, inline="always")
def su_catch_up(su, n, counters):
    """Setup after `n` clocks on which it only waited or counted down."""
    counters[su_waiting(su)] += n
    return Setup(su.tri, su.rem - n if su.tri >= 0 and su.rem > 0 else su.rem, su.cull)


# ---- a whole triangle at once: span generator, Z iterator and fragment unit of one raster unit --------

# Columns of `run_log`, one row per fragment of the triangle `triangle_run` computes: the bank it used and
# the bank words before its issue (z_buffer, previous_z, item buffer: free clock, held by a write), its issue
# clock, pixel, depth index and program flags.
(L_BANK, L_Z0, L_Z1, L_P0, L_P1, L_I0, L_I1, L_ISSUE, L_PY, L_PX, L_ZI, L_FLAGS) = range(12)
L_FIELDS = 12


@njit(cache=True, inline="always")
def upstream_split(first, last, e_cause):
    """(span_gen, setup): how many of clocks first..last the fragment unit is starved_by each, waiting on
    the upstream while setup holds a triangle and the span generator works through clock e_cause."""
    if first > last:
        return 0, 0
    n_span = max(0, min(last, e_cause) - first + 1)
    return n_span, last - first + 1 - n_span


@njit(cache=True, inline="always")
def triangle_run(t, c0, limit, ru, it_credit, ppc, span0, spans, tri_rows, tri_tail, row_clocks, span_depth,
                 frag_depth, zs, frame, bank, bank_x, bank_y, mem, issue, prog, counters, log, span_last):
    """Triangle t taken by the span generator on clock c0 (walking from c0 + 1), the one raster unit idle,
    setup holding the next triangle and neither setup nor the bus acting before clock `limit`: the clocks
    c0 + 1 .. X of the span generator, Z iterator and fragment unit, computed span by span and fragment by
    fragment (the same program_flags, bank_wait and bank_issue calls as stepping), X the last clock with
    work (the fragment unit's last issue or the span generator's last row clock E).

    Returns (X, E, tally increments: fragments, z writes, id writes, modified, last bank release), with
    memories, banks, `ru`, `it_credit` and `counters` as after clock X, the span generator's `triangle_done`
    left to the caller; or X = -1 and nothing changed (but the flags memo) when the triangle is not done
    before `limit` or a span FIFO would fill (the clock loop then steps it)."""
    k0 = span0[t]
    k1 = span0[t + 1]
    E = c0 + row_clocks * tri_rows[t]
    zero = np.int64(0)
    nf = zero
    at_least = E                             # a lower bound of X: the last span's visible clock + its pixels
    if k1 > k0:
        n_last = spans[k1 - 1, S_HI] - spans[k1 - 1, S_LO] + 1
        nf = spans[k1 - 1, S_Z0] + n_last - spans[k0, S_Z0]
        at_least = max(E, c0 + row_clocks * (tri_rows[t] - tri_tail[t]) + 2 + n_last)
    if at_least >= limit or nf > log.shape[0] or k1 - k0 > span_last.shape[0]:
        return np.int64(-1), E, zero, zero, zero, False, zero
    z_buffer, previous_z, item_buffer, fid, cover, record = frame
    code, memo, memo_on, dreg, creg = prog
    decide, reads_pz, shared, mp, mi = mem[0], mem[5], mem[6], mem[7], mem[8]
    e_cause = E + 1 if tri_tail[t] == 0 and k1 > k0 else E   # the last span's hold clock (upstream_cause)
    busy = (counters[C_MZ_BUSY], counters[C_MP_BUSY], counters[C_MI_BUSY])   # bank_issue adds to them
    rnext = ru[0, R_NEXT]
    credit = it_credit[0]
    starved_from = max(rnext, c0 + 1)        # the fragment unit's first clock ready and not yet counted
    zu_empty = by_iter = by_span = by_setup = zu_rmw = zu_mem = it_empty = it_full = zero
    zw = iw = last_done = zero
    modified = False
    q = np.int64(-1)
    free = c0 + 1                            # the iterator's first clock without a span
    popped = 0
    gaps = zero
    i = 0
    give_up = False                          # a span FIFO would fill, or X reaches limit
    for j in range(k1 - k0):
        k = k0 + j
        gaps += spans[k, S_GAP]
        e = c0 + row_clocks * gaps           # the span's last row clock: pushed, visible from e + 2
        while popped < j and span_last[popped] <= e:
            popped += 1
        if j - popped >= span_depth:
            give_up = True
            break
        a = max(e + 2, free)                 # the iterator takes it
        it_empty += a - free
        py = spans[k, S_ROW]
        lo = spans[k, S_LO]
        zi = spans[k, S_Z0]
        p = a                                # the next pixel's push clock
        for px in range(lo, spans[k, S_HI] + 1):
            if i >= frag_depth and log[i - frag_depth, L_ISSUE] > p:   # room once that fragment issued
                it_full += log[i - frag_depth, L_ISSUE] - p
                p = log[i - frag_depth, L_ISSUE]
            credit = min(credit + ppc - 1.0, 1.0)
            if starved_from <= p:            # ready with an empty FIFO on clocks starved_from .. p
                zu_empty += p - starved_from + 1
                by_iter += p - max(starved_from, a) + 1 if a <= p else 0
                n_span, n_setup = upstream_split(starved_from, min(p, a - 1), e_cause)
                by_span += n_span
                by_setup += n_setup
            z = zs[zi]
            flags = program_flags(code, z, z_buffer[py, px], previous_z[py, px], reads_pz, memo, memo_on, dreg,
                                  creg)
            wz = (flags & WRITE_Z) != 0
            wid = (flags & WRITE_ID) != 0
            b = bank_x[px] + bank_y[py]
            q = max(p + 1, rnext)
            blocked = bank_wait(bank, b, q, wid, decide, reads_pz, shared, mp, mi)
            while blocked >= 0:
                if blocked == 1:
                    zu_rmw += 1
                else:
                    zu_mem += 1
                q += 1
                blocked = bank_wait(bank, b, q, wid, decide, reads_pz, shared, mp, mi)
            if q >= limit:
                give_up = True
                break
            log[i, L_BANK] = b
            log[i, L_Z0] = bank[0, b, 0]
            log[i, L_Z1] = bank[0, b, 1]
            log[i, L_P0] = bank[mp, b, 0]
            log[i, L_P1] = bank[mp, b, 1]
            log[i, L_I0] = bank[mi, b, 0]
            log[i, L_I1] = bank[mi, b, 1]
            log[i, L_ISSUE] = q
            log[i, L_PY] = py
            log[i, L_PX] = px
            log[i, L_ZI] = zi
            log[i, L_FLAGS] = flags
            last_done = max(last_done, bank_issue(bank, b, q, wz, wid, mem, counters, None, 0, 0))
            zw += wz
            iw += wid
            modified = modified or (flags & SET_MODIFIED) != 0
            rnext = q + issue
            starved_from = rnext
            zi += 1
            i += 1
            p += 1
        if give_up:
            break
        span_last[j] = p - 1                 # its last pixel's push: it leaves the span FIFO
        free = p
    X = max(E, q)
    if give_up or X >= limit:
        for n in range(i - 1, -1, -1):       # the banks as they were, last fragment first
            b = log[n, L_BANK]
            bank[mi, b, 0], bank[mi, b, 1] = log[n, L_I0], log[n, L_I1]
            bank[mp, b, 0], bank[mp, b, 1] = log[n, L_P0], log[n, L_P1]
            bank[0, b, 0], bank[0, b, 1] = log[n, L_Z0], log[n, L_Z1]
        counters[C_MZ_BUSY], counters[C_MP_BUSY], counters[C_MI_BUSY] = busy
        return np.int64(-1), E, zero, zero, zero, False, zero
    for n in range(i):                       # the fragments' writes
        py, px, flags = log[n, L_PY], log[n, L_PX], log[n, L_FLAGS]
        if flags & WRITE_Z:
            z_buffer[py, px] = zs[log[n, L_ZI]]
        if flags & WRITE_ID:
            item_buffer[py, px] = fid
        if record:
            cover[py, px] += 1
    # the clocks after the last fragment (or all, with none) up to X
    if starved_from <= X:
        zu_empty += X - starved_from + 1
        n_span, n_setup = upstream_split(starved_from, X, e_cause)
        by_span += n_span
        by_setup += n_setup
    it_empty += X - free + 1
    nspan = k1 - k0
    counters[C_ZU_EMPTY] += zu_empty
    counters[C_BY_ITER] += by_iter
    counters[C_BY_SPAN] += by_span
    counters[C_BY_SETUP] += by_setup
    counters[C_ZU_RMW] += zu_rmw
    counters[C_ZU_MEM] += zu_mem
    counters[C_IT_EMPTY] += it_empty
    counters[C_IT_FULL] += it_full
    counters[C_IT_SPANS] += nspan
    counters[C_IT_FRAGS] += i
    counters[C_SG_BUSY] += E - c0
    counters[C_SG_ROWS] += tri_rows[t]
    counters[C_SG_SPANS] += nspan
    if i > 0:
        ru[0, R_NEXT] = rnext
        ru[0, R_FHEAD] = (ru[0, R_FHEAD] + i) % frag_depth
    ru[0, R_SHEAD] = (ru[0, R_SHEAD] + nspan) % span_depth
    it_credit[0] = credit
    return X, E, np.int64(i), zw, iw, modified, last_done


@njit(cache=True, inline="always")
def triangle_done(sg, t, c0, span0, spans, tri_rows, tri_tail, row_clocks):
    """The span generator after walking triangle t from clock c0 + 1 with every span pushed on its last
    row clock: idle, holding the last span's fields (as `span_gen` leaves them)."""
    k1 = span0[t + 1]
    if k1 == span0[t]:
        return SpanGen(np.int64(-1), k1, k1, 0, 0, False, sg.t, sg.row, sg.lo, sg.hi, sg.z0, sg.hold)
    e_last = c0 + row_clocks * (tri_rows[t] - tri_tail[t])
    k = k1 - 1
    return SpanGen(np.int64(-1), k1, k1, 0, 0, False, t, spans[k, S_ROW], spans[k, S_LO], spans[k, S_HI],
                   spans[k, S_Z0], e_last + 1)


@njit(cache=True, inline="always")
def idle_raster(counters, first, last, ready):
    """Count clocks first..last of the one raster unit idle while setup holds a triangle and the span
    generator is idle: the iterator empty, the fragment unit (ready from clock `ready`) starved by setup
    (upstream_cause: the span generator's last span was taken, so its hold clock is past)."""
    if first > last:
        return
    counters[C_IT_EMPTY] += last - first + 1
    f = max(first, ready)
    if f <= last:
        counters[C_ZU_EMPTY] += last - f + 1
        counters[C_BY_SETUP] += last - f + 1


# ---- the raster units, the tables and the pass's work counts ---------------------------------------

@njit(cache=True, inline="always")
def span_room(ru, unit_of, lo, hi, U, depth):
    """Whether every raster unit that span lo..hi reaches has a free span FIFO slot."""
    for k in range(U if hi - lo + 1 >= U else hi - lo + 1):
        if ru[unit_of[lo + k], R_SN] >= depth:
            return False
    return True


@njit(cache=True, inline="always")
def push_span(span_buf, ru, unit_of, U, depth, t, row, lo, hi, z0, visible):
    """Queue span lo..hi of row `row` in the FIFO of every raster unit it reaches; the units take
    it from clock `visible` on."""
    for k in range(U if hi - lo + 1 >= U else hi - lo + 1):
        u = unit_of[lo + k]
        s = fifo.tail_slot(ru[u, R_SHEAD], ru[u, R_SN], depth)
        ru[u, R_SN] += 1
        span_buf[u, s, 0] = t
        span_buf[u, s, 1] = row
        span_buf[u, s, 2] = lo
        span_buf[u, s, 3] = hi
        span_buf[u, s, 4] = z0
        span_buf[u, s, 5] = visible


@njit(cache=True, inline="always")
def raster_idle(ru, U):
    """Whether no raster unit iterates a span or holds a span or a fragment."""
    for u in range(U):
        if ru[u, R_ACTIVE] != 0 or ru[u, R_SN] > 0 or ru[u, R_FN] > 0:
            return False
    return True


@njit(cache=True, inline="always")
def quiet_clocks(ru, span_buf, U, now, k):
    """How many clocks from `now` (at most k) the raster units only wait: 0 when one has work or a
    fragment unit is still busy, else up to the clock a queued span becomes visible."""
    for u in range(U):
        if ru[u, R_ACTIVE] != 0 or ru[u, R_FN] > 0 or ru[u, R_NEXT] > now:
            return 0
        if ru[u, R_SN] > 0:                    # a span the unit sees from clock vis on
            k = min(k, span_buf[u, ru[u, R_SHEAD], 5] - now)
    return k


@njit(cache=True)
def lookup_tables(width, height, U, bx, by):
    """Tables instead of integer division in the per-clock code (64-bit idiv is slow): px mod banks_x,
    banks_x (py mod banks_y), px mod raster_units, and first_of[u, lo mod U], the offset of unit u's
    first pixel in a span starting at lo."""
    bank_x = np.empty(width, np.int64)
    unit_of = np.empty(width + U, np.int64)
    for px in range(width + U):
        unit_of[px] = px % U
        if px < width:
            bank_x[px] = px % bx
    bank_y = np.empty(height, np.int64)
    for py in range(height):
        bank_y[py] = bx * (py % by)
    first_of = np.empty((U, U), np.int64)
    for u in range(U):
        for r in range(U):
            first_of[u, r] = (u - r) % U
    return bank_x, bank_y, unit_of, first_of


@njit(cache=True)
def work_counters(counters, fragments, z_writes, id_writes, ip, fp):
    """Add the counts that follow from a pass's triangles sent, fragments and writes: bus bytes, compares,
    logic ops, the fragment units' busy clocks, memory words and bytes (the cycle and rtl levels)."""
    counters[C_BUS_BYTES] += np.int64(counters[C_BUS_TRIS] * fp[F_TRI_BYTES]) if ip[P_BUS_PASS] != 0 else 0
    counters[C_ZU_CMP] += fragments * ip[P_NCMP]
    counters[C_ZU_LOGIC] += fragments * ip[P_NLOGIC]
    counters[C_ZU_BUSY] += fragments * ip[P_ISSUE]
    counters[C_MZ_READS] += fragments
    counters[C_MZ_BREAD] += fragments * ip[P_ZBYTES]
    counters[C_MZ_WRITES] += z_writes
    counters[C_MZ_BWRITE] += z_writes * ip[P_ZBYTES]
    if ip[P_READS_PZ] != 0:
        counters[C_MP_READS] += fragments
        counters[C_MP_BREAD] += fragments * ip[P_ZBYTES]
    counters[C_MI_WRITES] += id_writes
    counters[C_MI_BWRITE] += id_writes * ip[P_IDBYTES]


# ---- trace recording (hwsim.trace), compiled only into the kernel's traced variant -------------------

@njit(cache=True)
def copy_into(dst, src):
    """dst[:len(src)] = src, element by element (no slice: the clock loop runs without reference counting)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True)
def trace_set(trace, row, col, value):
    if 0 <= row < trace.shape[0]:
        trace[row, col] = value


@njit(cache=True)
def trace_fill(trace, row0, row1, col, value):
    """Rows row0 .. row1 - 1 (clipped to the window) of column `col` := value."""
    for r in range(max(row0, 0), min(row1, trace.shape[0])):
        trace[r, col] = value


@njit(cache=True)
def condition_bits(creg):
    c = 0
    for i in range(creg.shape[0]):
        if creg[i]:
            c |= 1 << i
    return c


@njit(cache=True)
def trace_clock(trace, row, counters, before, cmd_n, set_n):
    """The bus, setup and span generator states of a clock (from the counter each added to in it) and
    the upstream FIFO occupancies at its end."""
    if not 0 <= row < trace.shape[0]:
        return
    d = before                                      # (refilled at the start of the next clock)
    for i in range(counters.shape[0]):
        d[i] = counters[i] - before[i]
    trace[row, tr.G_BUS] = (tr.ST_BUSY_FULL if d[C_BUS_BUSY] and d[C_BUS_FULL] else tr.ST_BUSY if d[C_BUS_BUSY] else
                            tr.ST_FULL if d[C_BUS_FULL] else tr.ST_LIST if d[C_DL_TRIS] else tr.ST_IDLE)
    trace[row, tr.G_SETUP] = (tr.ST_BUSY_FULL if d[C_SU_BUSY] and d[C_SU_FULL] else tr.ST_BUSY if d[C_SU_BUSY] else
                              tr.ST_FULL if d[C_SU_FULL] else tr.ST_EMPTY if d[C_SU_EMPTY] else tr.ST_SEND)
    trace[row, tr.G_SG] = tr.ST_BUSY if d[C_SG_BUSY] else tr.ST_FULL if d[C_SG_FULL] else tr.ST_EMPTY
    trace[row, tr.G_CMD_FIFO] = cmd_n
    trace[row, tr.G_SETUP_FIFO] = set_n


@njit(cache=True)
def trace_window(window, now, t0, t1, decide, counters, fragments, z_writes, id_writes):
    """window[0] / window[1]: the counters at the start of clock t0 / t1, then fragments, z and id writes
    decided before t0 / t1 (issued before t - decide + 1).  Entries not reached stay -1 (filled at the end)."""
    n = counters.shape[0]
    for r in range(2):
        t = t0 if r == 0 else t1
        if now == t:
            copy_into(window[r], counters)
        if now == max(t - decide + 1, 0):
            window[r, n] = fragments
            window[r, n + 1] = z_writes
            window[r, n + 2] = id_writes


@njit(cache=True)
def trace_window_end(window, counters, tally):
    """The window's entries the loop did not reach: the pass's end."""
    n = counters.shape[0]
    if window[1, 0] < 0:
        copy_into(window[1], counters)
    if window[1, n] < 0:
        window[1, n] = tally.fragments
        window[1, n + 1] = tally.z_writes
        window[1, n + 2] = tally.id_writes


@njit(cache=True, nogil=True)
def run_pass(span0, tri_rows, tri_tail, spans, zs, ids, code, z_buffer, previous_z, item_buffer, ip, fp, counters,
             cover, units, trace=None, window=None):
    """Simulate one pass clock by clock; updates the frame memories and `counters` in place.

    `units`: the number of raster units, or None for one (then numba compiles the kernel with the
    count as a constant, which makes the single-unit machine about 15 % faster to simulate).

    The triangles' spans and depths come from `frame_spans`.

    `cover`: an (H, W) int32 array to count the fragments the fragment units execute per pixel
    (the cycle path's coverage, for tests), or any other shape to record nothing.

    `trace`: None (the kernel is compiled without trace code), or an int32 (clocks, columns) buffer
    (hwsim.trace) whose row k receives clock ip[P_TRACE0] + k, with `window` an int64
    (2, N_COUNTERS + 3) array for `trace_window` (row 0 zeros, row 1 -1).  Tracing needs
    ip[P_SKIP] = 0: the rows are written on the clocks the blocks are evaluated.

    Returns (fragments, z writes, id writes, modified).
    """
    height, width = z_buffer.shape
    U = 1 if units is None else units
    bx, by = ip[P_BX], ip[P_BY]
    _, _, cmd_depth, set_depth, span_depth, frag_depth, _, _, _ = upstream_params(ip, fp)
    bank_x, bank_y, unit_of, first_of = lookup_tables(width, height, U, bx, by)
    # bank reservations of the three memories (row 0 z_buffer, 1 previous_z, 2 item buffer; all
    # row 0 when shared): bank[m, b, 0] = first clock bank b is free, bank[m, b, 1] = 1 when held by a write
    bank = np.zeros((3, bx * by, 2), np.int64)
    cmd_buf = np.zeros(cmd_depth, np.int64)             # FIFOs: triangle indices
    set_buf = np.zeros(set_depth, np.int64)
    span_buf = np.zeros((U, span_depth, 6), np.int64)   # triangle, row, lo, hi, z0, visible from clock
    frag_buf = np.zeros((U, frag_depth, 4), np.int64)
    frag_z = np.zeros((U, frag_depth))
    ru = np.zeros((U, R_FIELDS), np.int64)              # per raster unit, columns R_*
    ru[:, R_FLAGS] = -1
    it_credit = np.zeros(U)                             # Z iterator's pixel credit
    memo = np.full(27, -1, np.int64)
    dreg = np.empty(3)                                  # the fragment unit's register file, reused
    creg = np.zeros(8, np.bool_)
    cond_of = np.zeros(U, np.int64)       # traced: condition registers of each unit's head fragment
    before = np.zeros_like(counters)      # traced: the counters at the start of the clock
    run_log = np.empty((RUN_FRAGMENTS, L_FIELDS), np.int64)   # triangle_run's fragments
    span_last = np.empty(RUN_FRAGMENTS, np.int64)             # and its spans' last push clocks
    return clock_loop(span0, tri_rows, tri_tail, spans, zs, ids, code, z_buffer, previous_z, item_buffer, ip, fp,
                      counters, cover, units, trace, window, bank_x, bank_y, unit_of, first_of, bank, cmd_buf, set_buf,
                      span_buf, frag_buf, frag_z, ru, it_credit, memo, dreg, creg, cond_of, before, run_log,
                      span_last)


# Compiled without reference counting (numba's _nrt=False: it allocates nothing): its array
# arguments, passed on to the inlined block functions, then cost no reference count per call.
@njit(cache=True, nogil=True, _nrt=False)
def clock_loop(span0, tri_rows, tri_tail, spans, zs, ids, code, z_buffer, previous_z, item_buffer, ip, fp, counters,
               cover, units, trace, window, bank_x, bank_y, unit_of, first_of, bank, cmd_buf, set_buf, span_buf,
               frag_buf, frag_z, ru, it_credit, memo, dreg, creg, cond_of, before, run_log, span_last):
    """The clock loop of `run_pass` over the buffers it allocated; returns like it."""
    T = tri_rows.shape[0]
    height, width = z_buffer.shape
    U = 1 if units is None else units
    issue, decide, rd_z, wr_z, wr_id, turn, reads_pz, bx, by, shared = memory_params(ip)
    setup_cycles, row_clocks, cmd_depth, set_depth, span_depth, frag_depth, bpc, tri_bytes, ppc = \
        upstream_params(ip, fp)
    bus_pass = ip[P_BUS_PASS] != 0
    memo_on = ip[P_MEMO] != 0
    max_cycles = ip[P_MAXCYC]
    skip_on = ip[P_SKIP] != 0
    t0 = ip[P_TRACE0]
    record = cover.shape[0] == height and cover.shape[1] == width
    nb = bx * by
    mp = 0 if shared else 1
    mi = 0 if shared else 2
    mem = (decide, rd_z, wr_z, wr_id, turn, reads_pz, shared, mp, mi, nb)
    bcol = tr.N_GLOBAL + U * tr.N_PER_UNIT   # traced: first bank column
    zero = np.int64(0)
    cmd = Ring(zero, zero)
    setf = Ring(zero, zero)
    bus_ = Bus(zero, 0.0)
    su = Setup(np.int64(-1), zero, False)
    sg = SpanGen(np.int64(-1), zero, zero, zero, zero, False, zero, zero, zero, zero, zero, np.int64(-1))
    tally = Tally(zero, zero, zero, False, zero)
    now = zero
    # the clock skipping: the next clock on which the span generator / setup / bus may act, and the
    # clock from which each one's clocks are not yet counted (the catch-up when next evaluated)
    sg_due = su_due = bus_due = zero
    sg_sync = su_sync = bus_sync = zero
    whole = skip_on and U == 1 and ppc >= 1.0      # triangle_run may take a triangle at once
    while True:
        taken = False
        if trace is not None:
            copy_into(before, counters)
            trace_window(window, now, t0, t0 + trace.shape[0], decide, counters, tally.fragments, tally.z_writes,
                         tally.id_writes)
        # ---- raster units: fragment units, then Z iterators (a slot freed now is refilled now)
        for u in range(U):
            tally, starved = fragment_unit(u, now, tally, ru, frag_buf, frag_z, frag_depth, bank, bank_x, bank_y,
                                           mem, issue, code, memo, memo_on, dreg, creg, z_buffer, previous_z,
                                           item_buffer, ids, cover, record, counters, trace, t0, bcol, cond_of)
            if starved:
                counters[C_BY_ITER if iterator_busy(ru, span_buf, u, now)
                         else upstream_cause(sg, setf.n, su, cmd.n, bus_.next, T, now)] += 1
        for u in range(U):
            if iterator(u, now, ru, span_buf, span_depth, frag_buf, frag_z, frag_depth, it_credit, ppc, zs, U,
                        unit_of, first_of, counters, trace, t0) and sg.pending:
                sg_due = now                                # a slot for the span generator's span
        # ---- span generator
        if now >= sg_due or not skip_on:
            if now > sg_sync:
                sg = sg_catch_up(sg, now - sg_sync, counters)
            sg, setf, took = span_gen(sg, now, set_buf, setf, set_depth, span_buf, ru, unit_of, U, span_depth,
                                      span0, spans, tri_tail, row_clocks, skip_on, counters, trace, t0)
            if took and su.tri >= 0 and su.rem == 0:
                su_due = now                                # a set-up triangle waiting for the slot
            sg_sync = now + 1
            sg_due = sg_next(sg, now, setf.n, ru, unit_of, U, span_depth)
        # ---- setup
        if now >= su_due or not skip_on:
            if now > su_sync:
                su = su_catch_up(su, now - su_sync, counters)
            su, cmd, setf, took, pushed, freed = setup(su, now, cmd_buf, cmd, cmd_depth, set_buf, setf, set_depth,
                                                       tri_rows, setup_cycles, counters, trace, t0)
            if took:
                bus_due = now                               # a free command slot
            if pushed and sg.tri < 0 and not sg.pending:
                sg_due = min(sg_due, now + 1)               # the span generator sees it next clock
                if skip_on and setf.n == 1:
                    # the span generator's take of the next clock, done now (its clocks are counted
                    # from the next clock on, as they would be)
                    sg = sg_catch_up(sg, now + 1 - sg_sync, counters)
                    sg, setf = sg_take(sg, now, set_buf, setf, set_depth, span0, spans, tri_tail, row_clocks,
                                       counters)
                    taken = True
                    sg_sync = now + 1
                    sg_due = sg_next(sg, now, setf.n, ru, unit_of, U, span_depth)
            if freed and skip_on and cmd.n > 0 and (not bus_pass or bus_.next == T):
                # setup's take of the next clock, done now; the display list refills the command
                # FIFO a clock early, which nothing observes
                su, cmd = su_take(cmd_buf, cmd, cmd_depth, tri_rows, setup_cycles, counters)
                bus_due = now
            su_sync = now + 1
            su_due = su_next(su, now, cmd.n)
        # ---- host bus / display list
        if now >= bus_due or not skip_on:
            if now > bus_sync and bus_.next < T and bus_pass:
                bus_ = bus_catch_up(bus_, now - bus_sync, bpc, tri_bytes, counters)
            bus_, cmd, pushed = bus(bus_, now, cmd_buf, cmd, cmd_depth, T, bus_pass, bpc, tri_bytes, counters)
            if pushed and su.tri < 0:
                su_due = min(su_due, now + 1)
            bus_sync = now + 1
            bus_due = bus_next_clock(bus_, now, cmd.n, cmd_depth, T, bus_pass, bpc, tri_bytes)
        # ---- a triangle the span generator has just taken, at once (triangle_run), when the raster unit is
        # idle and setup holds the next one; then, in a display-list pass, while the raster unit and span
        # generator stay idle between setup's triangles and the bus only refills the command FIFO, on from
        # one setup finish to the next with the same step calls (else back to clock by clock)
        run = trace is None and whole and taken and setf.n == 0 and su.tri >= 0 and raster_idle(ru, 1)
        while trace is None and whole:
            if run:
                t = sg.tri
                X, E, f, zw, iw, mod, done = triangle_run(
                    t, now, min(su_due, bus_due, max_cycles + 1), ru, it_credit, ppc, span0, spans, tri_rows,
                    tri_tail, row_clocks, span_depth, frag_depth, zs,
                    (z_buffer, previous_z, item_buffer, ids[t], cover, record), bank, bank_x, bank_y, mem, issue,
                    (code, memo, memo_on, dreg, creg), counters, run_log, span_last)
                if X < 0:
                    break
                sg = triangle_done(sg, t, now, span0, spans, tri_rows, tri_tail, row_clocks)
                sg_sync = E + 1
                sg_due = NEVER
                tally = Tally(tally.fragments + f, tally.z_writes + zw, tally.id_writes + iw, tally.modified or mod,
                              max(tally.last_done, done))
                now = X
            if not (not bus_pass and bus_due == NEVER and sg_due == NEVER and sg.tri < 0 and not sg.pending
                    and setf.n == 0 and su.tri >= 0 and su.rem > 0 and su_due <= max_cycles and raster_idle(ru, 1)):
                break
            idle_raster(counters, now + 1, su_due, ru[0, R_NEXT])
            now = su_due
            su = su_catch_up(su, now - su_sync, counters)
            su, cmd, setf, _, run, freed = setup(su, now, cmd_buf, cmd, cmd_depth, set_buf, setf, set_depth, tri_rows,
                                                 setup_cycles, counters, trace, t0)
            if run:
                sg = sg_catch_up(sg, now + 1 - sg_sync, counters)
                sg, setf = sg_take(sg, now, set_buf, setf, set_depth, span0, spans, tri_tail, row_clocks, counters)
                sg_sync = now + 1
                sg_due = sg_next(sg, now, setf.n, ru, unit_of, U, span_depth)
            if freed and cmd.n > 0:
                su, cmd = su_take(cmd_buf, cmd, cmd_depth, tri_rows, setup_cycles, counters)
                bus_, cmd, _ = bus(bus_, now, cmd_buf, cmd, cmd_depth, T, bus_pass, bpc, tri_bytes, counters)
                bus_sync = now + 1
                bus_due = bus_next_clock(bus_, now, cmd.n, cmd_depth, T, bus_pass, bpc, tri_bytes)
            su_sync = now + 1
            su_due = su_next(su, now, cmd.n)

        if trace is not None:
            trace_clock(trace, now - t0, counters, before, cmd.n, setf.n)
            for u in range(U):
                trace_set(trace, now - t0, tr.unit_column(u, tr.U_SPAN_FIFO), ru[u, R_SN])
                trace_set(trace, now - t0, tr.unit_column(u, tr.U_FRAG_FIFO), ru[u, R_FN])
        now += 1
        if (bus_.next == T and cmd.n == 0 and su.tri < 0 and setf.n == 0 and sg.tri < 0 and not sg.pending
                and raster_idle(ru, U)):
            break
        if now > max_cycles:
            break
        # ---- skip quiet clocks: when the raster units have no work and no fragment unit waits,
        # nothing happens before the upstream's next action; the raster units' counters for the
        # clocks in between are added at once (the upstream's at its catch-up).
        up_next = min(sg_due, su_due, bus_due)
        if skip_on and up_next > now:
            k = quiet_clocks(ru, span_buf, U, now, min(up_next, max_cycles + 1) - now)
            if sg.hold == now:
                k = min(k, 1)
            if k > 0:
                counters[C_ZU_EMPTY] += U * k
                counters[C_IT_EMPTY] += U * k
                counters[upstream_cause(sg, setf.n, su, cmd.n, bus_.next, T, now)] += U * k
                now += k

    if trace is not None:
        trace_window_end(window, counters, tally)
    # the upstream's clocks since each was last evaluated
    counters[sg_waiting(sg)] += now - sg_sync
    counters[su_waiting(su)] += now - su_sync
    if bus_.next < T and bus_pass:
        counters[bus_waiting(bus_, tri_bytes)] += now - bus_sync
    counters[C_PASS_CYCLES] += max(now, tally.last_done)
    counters[C_ZU_FRAGS] += tally.fragments
    counters[C_ZU_ZW] += tally.z_writes
    counters[C_ZU_IW] += tally.id_writes
    work_counters(counters, tally.fragments, tally.z_writes, tally.id_writes, ip, fp)
    return tally.fragments, tally.z_writes, tally.id_writes, tally.modified


MAX_CLOCKS_PER_EVENT = 1 << 16      # clocks one memory access, read latency or pipeline step may take
MAX_BUS_CLOCKS = 1 << 31            # clocks of bus transfer in one pass (the bus is simulated clock by clock)


def check_clock_budget(config, timing, bus_pass: bool, n_triangles: int) -> None:
    """A ConfigError, before the cycle level runs, for a config it would take hours to simulate clock by
    clock: a memory access or latency over MAX_CLOCKS_PER_EVENT clocks, or a pass's bus transfer over
    MAX_BUS_CLOCKS.  The analytic level has no such limit."""
    period = timing.period_ns
    events = {"memory.read_ns": timing.read_cycles_z, "memory.write_ns": timing.write_cycles_z,
              "memory.read_latency_ns": timing.read_latency, "memory.rmw_turnaround_ns": timing.turnaround,
              "pipeline (decision latency)": timing.decision_latency, "issue interval": timing.issue_interval}
    for what, clocks in events.items():
        if clocks > MAX_CLOCKS_PER_EVENT:
            raise ConfigError(f"{config.source}: {what} takes {clocks:,} clocks of {period:g} ns; the cycle level "
                              f"simulates at most {MAX_CLOCKS_PER_EVENT:,} clocks per access (use --fidelity "
                              f"analytic)")
    if bus_pass:
        bus = timing.bus_clocks(n_triangles)
        if bus > MAX_BUS_CLOCKS:
            raise ConfigError(f"{config.source}: host.bus_bytes_per_s = {config.get('host.bus_bytes_per_s'):g}: "
                              f"the pass's {n_triangles:,} triangles take {bus:,.0f} clocks of bus transfer; the cycle "
                              f"level simulates at most {MAX_BUS_CLOCKS:,} (use --fidelity analytic)")


@register("cycle")
class CycleUnit(SpanUnit):
    """The unit simulated clock by clock (hwsim.pipeline.run_pass), images from the program itself."""

    fidelity = "cycle"
    execute_mode = "memo"           # "every": run microcode.execute.execute on every fragment
    record_coverage = False         # True: self.coverage[pass] = per-pixel fragment counts (tests)
    skip_quiet_clocks = True        # False: evaluate every clock (the reference the skip is tested against)
    trace_request = None            # hwsim.trace.TraceRequest: record a window of one pass (its .trace)

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        self.coverage: list = []

    def _draw(self, index: int) -> PassResult:
        t = self.tris
        bus_pass = index == 0 or not bool(self.config.get("host.display_list"))
        req = self.trace_request
        if req is not None and req.pass_index == index:
            start = (self.z_buffer.copy(), self.previous_z.copy(), self.item_buffer.copy())
        check_clock_budget(self.config, self.timing, bus_pass, t.count)
        ip, fp = kernel_params(self.config, self.program, self.timing, bus_pass, self.execute_mode != "every",
                               self.width, self.height, t.count, self.skip_quiet_clocks)
        counters = np.zeros(stats.N_COUNTERS, np.int64)
        cover = np.zeros((self.height, self.width), np.int32) if self.record_coverage else np.zeros((0, 0), np.int32)
        units = int(self.config.get("zunit.raster_units"))
        frags, zw, iw, mod = run_pass(*self._frame_spans(), t.ids, self.program.code, self.z_buffer,
                                      self.previous_z, self.item_buffer, ip, fp, counters, cover,
                                      None if units == 1 else units)
        if counters[C_PASS_CYCLES] > ip[P_MAXCYC]:
            raise RuntimeError(f"cycle kernel did not drain within {ip[P_MAXCYC]} clocks (pass {index})")
        if req is not None and req.pass_index == index:
            req.trace = self._trace(req, ip, fp, units, start, int(counters[C_PASS_CYCLES]))
        out = stats.to_dict(counters)
        if self.record_coverage:
            self.coverage.append(cover)
        rb, rb_cycles, clear = self.timing.host_pass_cycles(self.width, self.height)
        out["readback.bytes"] = rb
        out["readback.cycles"] = rb_cycles
        out["clear.cycles"] = clear
        return PassResult(index, int(frags), int(zw), int(iw), bool(mod), t.count,
                          int(counters[C_PASS_CYCLES]), out)

    def _trace(self, req, ip, fp, units: int, start, pass_cycles: int) -> tr.Trace:
        """The pass drawn again from its start memories `start`, clock by clock up to the window's end,
        recording the window (the drawn pass keeps its own counters and images)."""
        c = self.config
        banks = int(c.get("memory.banks_x")) * int(c.get("memory.banks_y"))
        shared = bool(c.get("memory.shared_banks"))
        why = req.check(units, banks, shared)
        if why is not None:
            raise ValueError(f"trace window: {why}")
        trace = np.zeros((req.last - req.first, tr.columns(units, banks, shared)), np.int32)
        trace[:, [tr.G_SETUP_TRI, tr.G_SG_TRI]] = -1
        window = np.zeros((2, stats.N_COUNTERS + 3), np.int64)
        window[1] = -1
        ip = ip.copy()
        ip[P_SKIP] = 0
        ip[P_TRACE0] = req.first
        ip[P_MAXCYC] = min(ip[P_MAXCYC], req.last)
        t = self.tris
        run_pass(*self._frame_spans(), t.ids, self.program.code, *start, ip, fp, np.zeros(stats.N_COUNTERS, np.int64),
                 np.zeros((0, 0), np.int32), None if units == 1 else units, trace, window)
        delta = window[1] - window[0]
        counters = {name: int(delta[stats.INDEX[name]]) for name in tr.WINDOW_COUNTERS}
        counters.update(zip(tr.FRAGMENT_COUNTERS, (int(x) for x in delta[stats.N_COUNTERS:])))
        return tr.Trace(req.pass_index, req.first, trace[:max(0, min(req.last, pass_cycles) - req.first)],
                        units, banks, shared,
                        {"cmd_fifo": int(c.get("host.command_fifo_depth")),
                         "setup_fifo": int(c.get("setup.fifo_depth")),
                         "span_fifo": int(c.get("span_gen.fifo_depth")),
                         "fragment_fifo": int(c.get("zunit.fragment_fifo_depth"))},
                        tr.condition_names(self.program), self.timing.period_ns, pass_cycles, counters)
