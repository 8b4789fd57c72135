"""Pipeline traces: what every block did on each clock of a window of one pass.

A `TraceRequest` on a `CycleUnit` makes it draw that pass as usual (its counters and images), then
draw it again from the same start memories, evaluating every clock (no quiet-clock skipping) up to
the window's end, with a buffer of one row per clock of the window (columns below).  So a trace
costs the clocks up to its window's end, not the pass's, and every pass keeps running the kernel
compiled without trace code (numba specializes `run_pass` on `trace=None`).

Columns of a row (int32):
  global      bus state, command FIFO occupancy, setup state, the triangle setup works on or
              holds (-1 none), setup FIFO occupancy, span generator state, the triangle whose rows
              it walks or whose span waits for room
  per unit u  span FIFO occupancy, iterator state, fragment FIFO occupancy, fragment unit state,
              `decide` (1 on the clock a fragment's condition is evaluated: issue + the decision
              latency - 1; its writes start the next clock), the program's condition registers on
              that clock (bit c = register c: the compare results and the AND output) and its write
              flags (WRITE_Z, WRITE_ID, SET_MODIFIED: the write enables)
  memory      one busy line per bank of z_buffer, previous_z and item_buffer (one bank set when
              memory.shared_banks), 1 while the bank is reserved

States are those the counters count (hwsim.stats), so over a window that covers a whole pass each
state's clocks equal its counter:
  bus          busy, fifo_full, `list` (a triangle fed from the display list)
  setup        busy, fifo_full, fifo_empty, `send` (the clock a held triangle leaves)
  bus, setup   `busy_fifo_full`: the clock that ends a triangle's work and finds the FIFO full,
               which the counters count both in busy_cycles and in stall_cycles.fifo_full
  span_gen     busy, fifo_full, fifo_empty
  iterator     busy, fifo_full, fifo_empty
  fragment     busy (the issue clock and the rest of its issue interval), fifo_empty,
               memory_bandwidth, rmw_turnaround
`idle` is a clock no counter counts (a finished bus, a display list waiting for a command FIFO slot,
the drain after the last fragment).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from hwsim import stats

STATES = ("idle", "busy", "fifo_full", "fifo_empty", "memory_bandwidth", "rmw_turnaround", "send", "list",
          "busy_fifo_full")
ST_IDLE, ST_BUSY, ST_FULL, ST_EMPTY, ST_MEM, ST_RMW, ST_SEND, ST_LIST, ST_BUSY_FULL = range(len(STATES))

G_BUS, G_CMD_FIFO, G_SETUP, G_SETUP_TRI, G_SETUP_FIFO, G_SG, G_SG_TRI = range(7)
N_GLOBAL = 7
U_SPAN_FIFO, U_ITER, U_FRAG_FIFO, U_FRAG, U_DECIDE, U_COND, U_FLAGS = range(7)
N_PER_UNIT = 7


@njit(cache=True, inline="always")
def unit_column(u, offset):
    """Column of raster unit u's signal `offset` (one of U_*)."""
    return N_GLOBAL + u * N_PER_UNIT + offset


MAX_CLOCKS = 200_000          # longest window
MAX_SAMPLES = 1 << 24         # clocks x columns of one trace buffer (int32: 64 MiB)

# Counters the kernel adds clock by clock, whose window values a trace reports (the per-fragment
# counts `zunit.fragments`, `zunit.z_writes`, `zunit.id_writes` are added beside them).
WINDOW_COUNTERS = tuple(name for name, _, _ in stats.COUNTERS
                        if name.startswith(("bus.", "display_list.", "setup.", "span_gen.", "zunit.iterator.",
                                            "zunit.stall_cycles.", "zunit.starved_by."))
                        and name != "bus.bytes")
FRAGMENT_COUNTERS = ("zunit.fragments", "zunit.z_writes", "zunit.id_writes")


def memories(shared: bool) -> tuple[str, ...]:
    return ("shared",) if shared else ("z_buffer", "previous_z", "item_buffer")


def columns(units: int, banks: int, shared: bool) -> int:
    """Columns of a trace row for a machine of `units` raster units and `banks` banks per memory."""
    return N_GLOBAL + units * N_PER_UNIT + len(memories(shared)) * banks


@dataclass
class TraceRequest:
    """Clocks `first` .. `last` - 1 of pass `pass_index`; `trace` is filled in when the pass is drawn."""

    pass_index: int
    first: int
    last: int
    trace: "Trace | None" = field(default=None, repr=False)

    def check(self, units: int, banks: int, shared: bool) -> str | None:
        """Why this window cannot be traced on the machine, or None."""
        n = self.last - self.first
        if not (0 <= self.pass_index and 0 <= self.first < self.last):
            return f"expected pass >= 0 and clocks 0 <= A < B, got pass {self.pass_index}, {self.first}:{self.last}"
        if n > MAX_CLOCKS:
            return f"the window is {n:,} clocks; a trace holds at most {MAX_CLOCKS:,}"
        cols = columns(units, banks, shared)
        if n * cols > MAX_SAMPLES:
            return (f"{n:,} clocks x {cols} signal columns exceed the trace limit of {MAX_SAMPLES:,} samples "
                    f"(at most {MAX_SAMPLES // cols:,} clocks on this machine)")
        return None


@dataclass(frozen=True)
class Signal:
    """One waveform: `kind` "state" (a name of STATES), "integer" (-1 = none) or "wire" (bit `bit` of the column)."""

    scope: str
    name: str
    kind: str
    width: int
    column: int
    bit: int = -1


@dataclass(frozen=True)
class Trace:
    """The rows of a traced window (`samples[k]` = clock `first + k`) and what they mean."""

    pass_index: int
    first: int
    samples: np.ndarray               # (clocks, columns) int32
    units: int
    banks: int
    shared: bool
    fifo_depths: dict                 # {"cmd_fifo": n, "setup_fifo": n, "span_fifo": n, "fragment_fifo": n}
    conditions: tuple                 # (register, "c0_clt_z_zb"), ... : the program's condition registers
    period_ns: float
    pass_cycles: int
    counters: dict                    # WINDOW_COUNTERS and FRAGMENT_COUNTERS over the window

    @property
    def last(self) -> int:
        return self.first + self.samples.shape[0]

    def signals(self) -> list[Signal]:
        d = {k: max(1, int(n).bit_length()) for k, n in self.fifo_depths.items()}     # occupancy bits
        out = [Signal("bus", "state", "state", 8, G_BUS),
               Signal("cmd_fifo", "occupancy", "integer", d["cmd_fifo"], G_CMD_FIFO),
               Signal("setup", "state", "state", 8, G_SETUP),
               Signal("setup", "triangle", "integer", 32, G_SETUP_TRI),
               Signal("setup_fifo", "occupancy", "integer", d["setup_fifo"], G_SETUP_FIFO),
               Signal("span_gen", "state", "state", 8, G_SG),
               Signal("span_gen", "triangle", "integer", 32, G_SG_TRI)]
        for u in range(self.units):
            base = unit_column(u, 0)
            unit = f"unit{u}"
            out += [Signal(f"{unit}.span_fifo", "occupancy", "integer", d["span_fifo"], base + U_SPAN_FIFO),
                    Signal(f"{unit}.iterator", "state", "state", 8, base + U_ITER),
                    Signal(f"{unit}.fragment_fifo", "occupancy", "integer", d["fragment_fifo"],
                           base + U_FRAG_FIFO),
                    Signal(f"{unit}.fragment", "state", "state", 8, base + U_FRAG),
                    Signal(f"{unit}.fragment", "decide", "wire", 1, base + U_DECIDE, 0)]
            out += [Signal(f"{unit}.fragment", name, "wire", 1, base + U_COND, reg) for reg, name in self.conditions]
            out += [Signal(f"{unit}.fragment", name, "wire", 1, base + U_FLAGS, bit)
                    for bit, name in ((0, "we_z"), (1, "we_id"), (2, "modified"))]
        base = N_GLOBAL + self.units * N_PER_UNIT
        digits = len(str(self.banks - 1))
        for m, mem in enumerate(memories(self.shared)):
            out += [Signal(f"memory.{mem}", f"bank{b:0{digits}d}", "wire", 1, base + m * self.banks + b, 0)
                    for b in range(self.banks)]
        return out

    def values(self, s: Signal) -> np.ndarray:
        """The signal's value on every clock of the window."""
        col = self.samples[:, s.column]
        return col if s.bit < 0 else (col >> s.bit) & 1

    def changes(self, s: Signal) -> tuple[np.ndarray, np.ndarray]:
        """(clocks, values): the window's first clock and every clock where the value changes."""
        v = self.values(s)
        at = np.flatnonzero(np.concatenate(([True], v[1:] != v[:-1])))
        return self.first + at, v[at]

    def summary(self) -> dict:
        return {"pass": self.pass_index, "clocks": [self.first, self.last], "pass_cycles": self.pass_cycles,
                "clock_period_ns": self.period_ns, "signals": len(self.signals()), "counters": self.counters}


def condition_names(program) -> tuple:
    """(register, name) of each condition register the program sets, named by its op: c0_clt_z_zb."""
    out = {}
    for word in program.words:
        for op in word:
            if op.kind in ("compare", "logic"):
                reg = op.operands[0]
                out[int(reg[1:])] = "_".join((reg, op.name) + op.operands[1:])
    return tuple(sorted(out.items()))
