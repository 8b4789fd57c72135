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
               once per frame by `frame_spans`); a span is sent to the raster units whose pixels (px mod units) it contains.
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

Host speed: the loop visits only clocks on which a block can act.  The span generator, setup
and bus are each evaluated on their own due clock (sg_due / su_due / bus_due) or when a
neighbour frees or fills their FIFO, and count the clocks they only waited or counted down
through when next evaluated (catch-up from *_sync); when the raster units have nothing to do
the loop jumps to the next due clock and adds their idle counters at once.  Results are those
of evaluating every clock (skip_quiet_clocks = False), which the tests compare against.

`execute_mode`: "every" runs microcode.execute.execute on every fragment; "memo" (default)
runs it on a fragment whose (z, Z_buffer, previous_Z) order relation has not yet occurred in
the pass and replays those flags for later fragments with the same relation.  Both are exact
(a program of this ISA is a function of those order relations, see microcode.execute); the
memo only saves host time (execute allocates its register file on every call).

Traces (hwsim.trace): `run_pass(..., trace, window)` with a buffer records every block's state
clock by clock; the `if trace is not None:` blocks are compiled out of the untraced kernel.
"""
from __future__ import annotations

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
from hwsim.timing import (P_BUS_PASS, P_IDBYTES, P_MAXCYC, P_MEMO, P_NCMP, P_NLOGIC, P_SKIP, P_TRACE0, P_ZBYTES,
                          kernel_params, memory_params, upstream_params)
from hwsim.zunit import SET_MODIFIED, WRITE_ID, WRITE_Z, relation_index
from microcode.execute import execute_regs

NEVER = 1 << 62


# Per raster unit state (columns of the kernel's `ru`): Z iterator (active, its span's triangle, row,
# next pixel, last pixel, depth index, FIFO slot), fragment unit (next issue clock, cached flags of
# the head fragment while it stalls or -1), span FIFO and fragment FIFO (head, count).
(R_ACTIVE, R_T, R_PY, R_PX, R_HI, R_ZI, R_S, R_NEXT, R_FLAGS, R_SHEAD, R_SN, R_FHEAD, R_FN) = range(13)
R_FIELDS = 13

# The counter each upstream block adds to on a clock it only waits or counts down (the catch-up).
@njit(cache=True, inline="always")
def sg_waiting(sg_pending, sg_tri):
    return C_SG_FULL if sg_pending else C_SG_BUSY if sg_tri >= 0 else C_SG_EMPTY


@njit(cache=True, inline="always")
def su_waiting(su_tri, su_rem):
    return C_SU_EMPTY if su_tri < 0 else C_SU_BUSY if su_rem > 0 else C_SU_FULL


@njit(cache=True, inline="always")
def bus_waiting(bus_credit, tri_bytes):
    return C_BUS_BUSY if bus_credit < tri_bytes else C_BUS_FULL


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


# ---- trace recording (hwsim.trace), compiled only into the kernel's traced variant -------------------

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
    d = counters - before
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
            window[r, :n] = counters
        if now == max(t - decide + 1, 0):
            window[r, n] = fragments
            window[r, n + 1] = z_writes
            window[r, n + 2] = id_writes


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
    T = tri_rows.shape[0]
    height, width = z_buffer.shape
    U = 1 if units is None else units
    issue, decide, rd_z, wr_z, wr_id, turn, reads_pz, bx, by, shared = memory_params(ip)
    setup_cycles, row_clocks, cmd_depth, set_depth, span_depth, frag_depth, bus_bpc, tri_bytes, ppc = \
        upstream_params(ip, fp)
    bus_pass = ip[P_BUS_PASS] != 0
    memo_on = ip[P_MEMO] != 0
    ncmp = ip[P_NCMP]
    nlogic = ip[P_NLOGIC]
    zbytes = ip[P_ZBYTES]
    idbytes = ip[P_IDBYTES]
    max_cycles = ip[P_MAXCYC]
    skip_on = ip[P_SKIP] != 0
    t0 = ip[P_TRACE0]

    record = cover.shape[0] == height and cover.shape[1] == width
    # lookup tables instead of integer division in the per-clock code (64-bit idiv is slow)
    bank_x = np.empty(width, np.int64)             # px mod banks_x
    unit_of = np.empty(width + U, np.int64)        # px mod raster_units
    for px in range(width + U):
        unit_of[px] = px % U
        if px < width:
            bank_x[px] = px % bx
    bank_y = np.empty(height, np.int64)            # banks_x (py mod banks_y)
    for py in range(height):
        bank_y[py] = bx * (py % by)
    first_of = np.empty((U, U), np.int64)          # first_of[u, lo mod U]: offset of unit u's first pixel
    for u in range(U):
        for r in range(U):
            first_of[u, r] = (u - r) % U
    nb = bx * by
    # bank reservations of the three memories (row 0 z_buffer, 1 previous_z, 2 item buffer; all
    # row 0 when shared): bank[m, b, 0] = first clock bank b is free, bank[m, b, 1] = 1 when held by a write
    bank = np.zeros((3, nb, 2), np.int64)
    mp = 0 if shared else 1
    mi = 0 if shared else 2

    cmd_buf = np.zeros(cmd_depth, np.int64)          # triangle indices
    cmd_head = cmd_n = 0                             # ring head and count
    set_buf = np.zeros(set_depth, np.int64)
    set_head = set_n = 0
    span_buf = np.zeros((U, span_depth, 6), np.int64)   # triangle, row, lo, hi, z0, visible from clock
    frag_buf = np.zeros((U, frag_depth, 4), np.int64)
    frag_z = np.zeros((U, frag_depth))

    ru = np.zeros((U, R_FIELDS), np.int64)           # per raster unit, columns R_*
    ru[:, R_FLAGS] = -1
    it_credit = np.zeros(U)                          # Z iterator's pixel credit
    memo = np.full(27, -1, np.int64)
    cond_of = np.zeros(U, np.int64)       # traced: condition registers of each unit's head fragment
    before = np.zeros_like(counters)      # traced: the counters at the start of the clock
    bcol = tr.N_GLOBAL + U * tr.N_PER_UNIT   # traced: first bank column
    dreg = np.empty(3)                    # the fragment unit's register file, reused
    creg = np.zeros(8, np.bool_)

    su_tri = -1
    su_rem = 0
    su_cull = False
    sg_tri = -1
    sg_k = 0                # next span of the triangle (index into spans), sg_kend past its last
    sg_kend = 0
    sg_timer = 0            # clocks into the current stretch of rows, which ends at sg_target
    sg_target = 0
    sg_pending = False
    sg_t = 0
    sg_row = 0
    sg_lo = 0
    sg_hi = 0
    sg_z0 = 0
    bus_next = 0
    bus_credit = 0.0

    fragments = 0
    z_writes = 0
    id_writes = 0
    modified = False
    last_done = 0
    now = 0
    sg_due = su_due = bus_due = 0       # next clock at which the span generator / setup / bus may act
    sg_hold = -1                        # clock whose raster units still see the span generator hold a span
    sg_sync = su_sync = bus_sync = 0    # their clocks before these are counted
    while True:
        if trace is not None:
            before[:] = counters
            trace_window(window, now, t0, t0 + trace.shape[0], decide, counters, fragments, z_writes, id_writes)
        # ---- fragment units ---------------------------------------------------------------------
        for u in range(U):
            if now < ru[u, R_NEXT]:
                continue
            if ru[u, R_FN] == 0:
                counters[C_ZU_EMPTY] += 1
                if trace is not None:
                    trace_set(trace, now - t0, tr.unit_column(u, tr.U_FRAG), tr.ST_EMPTY)
                if ru[u, R_ACTIVE] != 0 or ru[u, R_SN] > 0 and span_buf[u, ru[u, R_SHEAD], 5] <= now:
                    counters[C_BY_ITER] += 1
                elif sg_tri >= 0 or sg_pending or sg_hold == now or set_n > 0:
                    counters[C_BY_SPAN] += 1
                elif su_tri >= 0 or cmd_n > 0:
                    counters[C_BY_SETUP] += 1
                elif bus_next < T:
                    counters[C_BY_BUS] += 1
                else:
                    counters[C_BY_FILL] += 1
                continue
            slot = ru[u, R_FHEAD]
            px = frag_buf[u, slot, 1]
            py = frag_buf[u, slot, 2]
            z = frag_z[u, slot]
            flags = ru[u, R_FLAGS]
            if flags < 0:
                zb = z_buffer[py, px]
                pz = previous_z[py, px]
                if memo_on:
                    rel = relation_index(z, zb, pz if reads_pz else np.inf)
                    flags = memo[rel]
                    if flags < 0:
                        flags = np.int64(execute_regs(code, z, zb, pz, dreg, creg))
                        memo[rel] = flags
                else:
                    flags = np.int64(execute_regs(code, z, zb, pz, dreg, creg))
                ru[u, R_FLAGS] = flags
                if trace is not None:
                    execute_regs(code, z, zb, pz, dreg, creg)
                    cond_of[u] = condition_bits(creg)
            wz = (flags & WRITE_Z) != 0
            wid = (flags & WRITE_ID) != 0
            b = bank_x[px] + bank_y[py]
            blocked = -1                            # kind of the bank that blocks, -1 = none
            if bank[0, b, 0] > now:
                blocked = bank[0, b, 1]
            elif reads_pz and not shared and bank[mp, b, 0] > now:
                blocked = bank[mp, b, 1]
            elif wid and not shared and bank[mi, b, 0] > now + decide:
                blocked = bank[mi, b, 1]
            if blocked >= 0:
                if blocked == 1:
                    counters[C_ZU_RMW] += 1
                else:
                    counters[C_ZU_MEM] += 1
                if trace is not None:
                    trace_set(trace, now - t0, tr.unit_column(u, tr.U_FRAG),
                              tr.ST_RMW if blocked == 1 else tr.ST_MEM)
                continue
            # issue: reads now, the program's decision after `decide` clocks, writes after that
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
            if end > last_done:
                last_done = end
            if reads_pz and not shared:
                bank[mp, b, 0] = now + rd_z
                bank[mp, b, 1] = 0
                counters[C_MP_BUSY] += rd_z
            if wid and not shared:
                start = max(bank[mi, b, 0], now + decide)
                bank[mi, b, 0] = start + wr_id
                bank[mi, b, 1] = 1
                counters[C_MI_BUSY] += wr_id
                if start + wr_id > last_done:
                    last_done = start + wr_id
            if wz:
                z_buffer[py, px] = z
                z_writes += 1
            if wid:
                item_buffer[py, px] = ids[frag_buf[u, slot, 0]]
                id_writes += 1
            if flags & SET_MODIFIED:
                modified = True
            fragments += 1
            if record:
                cover[py, px] += 1
            ru[u, R_FLAGS] = -1
            ru[u, R_NEXT] = now + issue
            ru[u, R_FHEAD] = fifo.next_head(slot, frag_depth)
            ru[u, R_FN] -= 1
            if now + decide > last_done:
                last_done = now + decide
            if trace is not None:
                trace_fill(trace, now - t0, now + issue - t0, tr.unit_column(u, tr.U_FRAG), tr.ST_BUSY)
                trace_set(trace, now + decide - 1 - t0, tr.unit_column(u, tr.U_DECIDE), 1)
                trace_set(trace, now + decide - 1 - t0, tr.unit_column(u, tr.U_COND), cond_of[u])
                trace_set(trace, now + decide - 1 - t0, tr.unit_column(u, tr.U_FLAGS), flags)
                trace_fill(trace, now - t0, end - t0, bcol + b, 1)
                if reads_pz and not shared:
                    trace_fill(trace, now - t0, now + rd_z - t0, bcol + mp * nb + b, 1)
                if wid and not shared:
                    trace_fill(trace, bank[mi, b, 0] - wr_id - t0, bank[mi, b, 0] - t0, bcol + mi * nb + b, 1)

        # ---- Z iterators ----------------------------------------------------------------------------
        for u in range(U):
            if trace is not None:
                trace_set(trace, now - t0, tr.unit_column(u, tr.U_ITER), tr.ST_BUSY)
            if ru[u, R_ACTIVE] == 0:
                if ru[u, R_SN] == 0 or span_buf[u, ru[u, R_SHEAD], 5] > now:
                    counters[C_IT_EMPTY] += 1
                    if trace is not None:
                        trace_set(trace, now - t0, tr.unit_column(u, tr.U_ITER), tr.ST_EMPTY)
                    continue
                s = ru[u, R_SHEAD]                    # the head span stays queued until iterated
                ru[u, R_S] = s
                t = span_buf[u, s, 0]
                lo = span_buf[u, s, 2]
                ru[u, R_T] = t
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
                continue
            c = it_credit[u] + ppc
            if c >= 1.0:
                c -= 1.0
                t = ru[u, R_T]
                px = ru[u, R_PX]
                py = ru[u, R_PY]
                slot = fifo.tail_slot(ru[u, R_FHEAD], ru[u, R_FN], frag_depth)
                ru[u, R_FN] += 1
                frag_buf[u, slot, 0] = t
                frag_buf[u, slot, 1] = px
                frag_buf[u, slot, 2] = py
                frag_z[u, slot] = zs[ru[u, R_ZI]]
                ru[u, R_ZI] += U
                counters[C_IT_FRAGS] += 1
                ru[u, R_PX] = px + U
                if px + U > ru[u, R_HI]:
                    ru[u, R_ACTIVE] = 0
                    ru[u, R_SHEAD] = fifo.next_head(ru[u, R_S], span_depth)
                    ru[u, R_SN] -= 1
                    if sg_pending:
                        sg_due = now                     # a slot for the span generator's span
            it_credit[u] = min(c, 1.0)

        # ---- upstream: span generator, setup, bus ---------------------------------------------------
        # Each is evaluated on the clocks where it may act (its *_due clock, or when a neighbour
        # frees or fills the FIFO it waits on); on the others it only waits or counts down, and
        # those clocks are counted when it is next evaluated (catch-up from its *_sync clock).

        # ---- span generator -------------------------------------------------------------------------
        if now >= sg_due or not skip_on:
            n = now - sg_sync
            if n > 0:
                counters[sg_waiting(sg_pending, sg_tri)] += n
                if not sg_pending and sg_tri >= 0:
                    sg_timer += n
            if sg_pending:
                if trace is not None:
                    trace_set(trace, now - t0, tr.G_SG_TRI, sg_t)
                if span_room(ru, unit_of, sg_lo, sg_hi, U, span_depth):
                    push_span(span_buf, ru, unit_of, U, span_depth, sg_t, sg_row, sg_lo, sg_hi, sg_z0, now + 1)
                    sg_pending = False
                    counters[C_SG_SPANS] += 1
                else:
                    counters[C_SG_FULL] += 1
            if not sg_pending:
                if sg_tri < 0:
                    if set_n > 0:
                        sg_tri = set_buf[set_head]
                        set_head = fifo.next_head(set_head, set_depth)
                        set_n -= 1
                        if su_tri >= 0 and su_rem == 0:
                            su_due = now                 # a set-up triangle waiting for the slot
                        sg_k = span0[sg_tri]
                        sg_kend = span0[sg_tri + 1]
                        sg_target = row_clocks * (spans[sg_k, S_GAP] if sg_k < sg_kend else tri_tail[sg_tri])
                        sg_timer = 0
                        counters[C_SG_TRIS] += 1
                    else:
                        counters[C_SG_EMPTY] += 1
                if sg_tri >= 0:
                    # one row per row_clocks; rows without covered pixels pass with no span
                    if trace is not None:
                        trace_set(trace, now - t0, tr.G_SG_TRI, sg_tri)
                    sg_timer += 1
                    counters[C_SG_BUSY] += 1
                    if sg_timer >= sg_target:
                        if sg_k < sg_kend:
                            counters[C_SG_ROWS] += spans[sg_k, S_GAP]
                            sg_t = sg_tri
                            sg_row = spans[sg_k, S_ROW]
                            sg_lo = spans[sg_k, S_LO]
                            sg_hi = spans[sg_k, S_HI]
                            sg_z0 = spans[sg_k, S_Z0]
                            sg_k += 1
                            if skip_on and span_room(ru, unit_of, sg_lo, sg_hi, U, span_depth):
                                # the push of the next clock, done now: the units see it from
                                # now + 2 as they would, and the span counts as held until then
                                push_span(span_buf, ru, unit_of, U, span_depth, sg_t, sg_row, sg_lo, sg_hi,
                                          sg_z0, now + 2)
                                counters[C_SG_SPANS] += 1
                                sg_hold = now + 1
                            else:
                                sg_pending = True
                            sg_target = row_clocks * (spans[sg_k, S_GAP] if sg_k < sg_kend else tri_tail[sg_tri])
                        else:
                            counters[C_SG_ROWS] += tri_tail[sg_tri]
                            sg_target = 0
                        sg_timer = 0
                        if sg_target == 0:
                            sg_tri = -1
            sg_sync = now + 1
            sg_due = NEVER                               # a pending span without room: woken by a pop
            if sg_pending:
                if span_room(ru, unit_of, sg_lo, sg_hi, U, span_depth):
                    sg_due = now + 1
            elif sg_tri >= 0:
                sg_due = now + sg_target - sg_timer
            elif set_n > 0:
                sg_due = now + 1

        # ---- setup ----------------------------------------------------------------------------------
        if now >= su_due or not skip_on:
            n = now - su_sync
            if n > 0:
                counters[su_waiting(su_tri, su_rem)] += n
                if su_tri >= 0 and su_rem > 0:
                    su_rem -= n
            if su_tri < 0:
                if cmd_n > 0:
                    su_tri = cmd_buf[cmd_head]
                    cmd_head = fifo.next_head(cmd_head, cmd_depth)
                    cmd_n -= 1
                    bus_due = now                        # a free command slot
                    su_rem = setup_cycles
                    counters[C_SU_TRIS] += 1
                    su_cull = tri_rows[su_tri] == 0
                else:
                    counters[C_SU_EMPTY] += 1
            if su_tri >= 0:
                if trace is not None:
                    trace_set(trace, now - t0, tr.G_SETUP_TRI, su_tri)
                if su_rem > 0:
                    su_rem -= 1
                    counters[C_SU_BUSY] += 1
                if su_rem == 0:
                    if su_cull:
                        counters[C_SU_CULLED] += 1
                        su_tri = -1
                    elif set_n < set_depth:
                        set_buf[fifo.tail_slot(set_head, set_n, set_depth)] = su_tri
                        set_n += 1
                        su_tri = -1
                        if sg_tri < 0 and not sg_pending:
                            sg_due = min(sg_due, now + 1)    # the span generator sees it next clock
                        if skip_on and sg_tri < 0 and not sg_pending and set_n == 1:
                            # the span generator's take of the next clock, done now (its clocks
                            # are counted from next clock on, as they would be)
                            n = now + 1 - sg_sync
                            counters[C_SG_EMPTY] += n
                            sg_tri = set_buf[set_head]
                            set_head = fifo.next_head(set_head, set_depth)
                            set_n -= 1
                            sg_k = span0[sg_tri]
                            sg_kend = span0[sg_tri + 1]
                            sg_target = row_clocks * (spans[sg_k, S_GAP] if sg_k < sg_kend else tri_tail[sg_tri])
                            sg_timer = 0
                            counters[C_SG_TRIS] += 1
                            sg_sync = now + 1
                            sg_due = now + sg_target
                    else:
                        counters[C_SU_FULL] += 1
                    if su_tri < 0 and skip_on and cmd_n > 0 and (not bus_pass or bus_next == T):
                        # setup's take of the next clock, done now; the display list refills the
                        # command FIFO a clock early, which nothing observes
                        su_tri = cmd_buf[cmd_head]
                        cmd_head = fifo.next_head(cmd_head, cmd_depth)
                        cmd_n -= 1
                        bus_due = now
                        su_rem = setup_cycles                # its clocks are counted from the next one
                        counters[C_SU_TRIS] += 1
                        su_cull = tri_rows[su_tri] == 0
            su_sync = now + 1
            su_due = NEVER                               # full: woken by the span generator's take
            if su_tri >= 0:
                if su_rem > 0:
                    su_due = now + su_rem
            elif cmd_n > 0:
                su_due = now + 1

        # ---- host bus / display list ----------------------------------------------------------------
        if now >= bus_due or not skip_on:
            n = now - bus_sync
            if n > 0 and bus_next < T and bus_pass:
                counters[bus_waiting(bus_credit, tri_bytes)] += n
                if bus_credit < tri_bytes:
                    for _ in range(n):                   # same float sums as clock by clock
                        bus_credit += bus_bpc
            if bus_next < T:
                if bus_pass:
                    if bus_credit < tri_bytes:
                        bus_credit += bus_bpc
                        counters[C_BUS_BUSY] += 1
                    if bus_credit >= tri_bytes:
                        if cmd_n < cmd_depth:
                            cmd_buf[fifo.tail_slot(cmd_head, cmd_n, cmd_depth)] = bus_next
                            cmd_n += 1
                            bus_next += 1
                            bus_credit -= tri_bytes
                            counters[C_BUS_TRIS] += 1
                            if su_tri < 0:
                                su_due = min(su_due, now + 1)
                        else:
                            counters[C_BUS_FULL] += 1
                elif cmd_n < cmd_depth:
                    cmd_buf[fifo.tail_slot(cmd_head, cmd_n, cmd_depth)] = bus_next
                    cmd_n += 1
                    bus_next += 1
                    counters[C_DL_TRIS] += 1
                    if su_tri < 0:
                        su_due = min(su_due, now + 1)
            bus_sync = now + 1
            bus_due = NEVER                              # full: woken by setup's take
            if bus_next < T:
                if bus_pass and bus_credit < tri_bytes:  # (a lower bound: the float sum decides)
                    bus_due = now + max(1, np.int64((tri_bytes - bus_credit) / bus_bpc) - 1)
                elif cmd_n < cmd_depth:
                    bus_due = now + 1

        if trace is not None:
            trace_clock(trace, now - t0, counters, before, cmd_n, set_n)
            for u in range(U):
                trace_set(trace, now - t0, tr.unit_column(u, tr.U_SPAN_FIFO), ru[u, R_SN])
                trace_set(trace, now - t0, tr.unit_column(u, tr.U_FRAG_FIFO), ru[u, R_FN])
        now += 1
        if bus_next == T and cmd_n == 0 and su_tri < 0 and set_n == 0 and sg_tri < 0 and not sg_pending:
            idle = True
            for u in range(U):
                if ru[u, R_ACTIVE] != 0 or ru[u, R_SN] > 0 or ru[u, R_FN] > 0:
                    idle = False
                    break
            if idle:
                break
        if now > max_cycles:
            break

        # ---- skip quiet clocks: when the raster units have no work and no fragment unit waits,
        # nothing happens before the upstream's next action; the raster units' counters for the
        # clocks in between are added at once (the upstream's at its catch-up).
        up_next = min(sg_due, su_due, bus_due)
        if skip_on and up_next > now:
            quiet = True
            k = min(up_next, max_cycles + 1) - now
            for u in range(U):
                if ru[u, R_ACTIVE] != 0 or ru[u, R_FN] > 0 or ru[u, R_NEXT] > now:
                    quiet = False
                    break
                if ru[u, R_SN] > 0:                    # a span the unit sees from clock vis on
                    k = min(k, span_buf[u, ru[u, R_SHEAD], 5] - now)
            if sg_hold == now:
                k = min(k, 1)
            if quiet and k > 0:
                counters[C_ZU_EMPTY] += U * k
                counters[C_IT_EMPTY] += U * k
                if sg_tri >= 0 or sg_pending or sg_hold == now or set_n > 0:
                    counters[C_BY_SPAN] += U * k
                elif su_tri >= 0 or cmd_n > 0:
                    counters[C_BY_SETUP] += U * k
                elif bus_next < T:
                    counters[C_BY_BUS] += U * k
                else:
                    counters[C_BY_FILL] += U * k
                now += k

    if trace is not None:                        # a window reaching past the loop: its end
        n = counters.shape[0]
        if window[1, 0] < 0:
            window[1, :n] = counters
        if window[1, n] < 0:
            window[1, n] = fragments
            window[1, n + 1] = z_writes
            window[1, n + 2] = id_writes
    # the upstream's clocks since each was last evaluated
    counters[sg_waiting(sg_pending, sg_tri)] += now - sg_sync
    counters[su_waiting(su_tri, su_rem)] += now - su_sync
    if bus_next < T and bus_pass:
        counters[bus_waiting(bus_credit, tri_bytes)] += now - bus_sync
    counters[C_PASS_CYCLES] += max(now, last_done)
    counters[C_BUS_BYTES] += np.int64(counters[C_BUS_TRIS] * tri_bytes) if bus_pass else 0
    counters[C_ZU_FRAGS] += fragments
    counters[C_ZU_CMP] += fragments * ncmp
    counters[C_ZU_LOGIC] += fragments * nlogic
    counters[C_ZU_ZW] += z_writes
    counters[C_ZU_IW] += id_writes
    counters[C_ZU_BUSY] += fragments * issue
    counters[C_MZ_READS] += fragments
    counters[C_MZ_BREAD] += fragments * zbytes
    counters[C_MZ_WRITES] += z_writes
    counters[C_MZ_BWRITE] += z_writes * zbytes
    if reads_pz:
        counters[C_MP_READS] += fragments
        counters[C_MP_BREAD] += fragments * zbytes
    counters[C_MI_WRITES] += id_writes
    counters[C_MI_BWRITE] += id_writes * idbytes
    return fragments, z_writes, id_writes, modified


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
                        {"cmd_fifo": int(c.get("host.command_fifo_depth")), "setup_fifo": int(c.get("setup.fifo_depth")),
                         "span_fifo": int(c.get("span_gen.fifo_depth")),
                         "fragment_fifo": int(c.get("zunit.fragment_fifo_depth"))},
                        tr.condition_names(self.program), self.timing.period_ns, pass_cycles, counters)
