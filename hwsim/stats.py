"""Block counters with dotted, hierarchical names, units and descriptions (gem5 style).

The cycle kernel (hwsim.pipeline) fills an int64 array indexed by the constants below; the
analytic model fills the same names it can estimate.  `COUNTERS` lists every name with its
unit and a one-line description, in the order the kernel uses, so a stats file can print
    zunit.stall_cycles.memory_bandwidth   1234   # cycles: fragment unit ready, a bank busy with a read
"""
from __future__ import annotations

# (name, unit, description), in kernel index order: the C_* index constants below come from it.
COUNTERS: tuple[tuple[str, str, str], ...] = (
    ("pass.cycles", "cycles", "clocks from the pass's first bus or display-list word to its last write"),
    ("bus.triangles", "triangles", "triangles sent over the host bus into the command FIFO"),
    ("bus.bytes", "bytes", "bytes of triangle records sent over the host bus (readback not included)"),
    ("bus.busy_cycles", "cycles", "clocks the bus was transferring triangle data"),
    ("bus.stall_cycles.fifo_full", "cycles", "clocks a transferred triangle waited for a command FIFO slot"),
    ("display_list.triangles", "triangles", "triangles fed from the resident display list (no bus cost)"),
    ("setup.triangles", "triangles", "triangles set up (every triangle of the pass)"),
    ("setup.culled", "triangles", "degenerate or off-image triangles dropped by setup"),
    ("setup.busy_cycles", "cycles", "clocks setup was working on a triangle"),
    ("setup.stall_cycles.fifo_full", "cycles", "clocks setup held a finished triangle because the span FIFO was full"),
    ("setup.stall_cycles.fifo_empty", "cycles", "clocks setup was idle waiting for a triangle (bus-bound or done)"),
    ("span_gen.triangles", "triangles", "triangles walked by the span generator"),
    ("span_gen.rows", "rows", "scanlines walked (rows inside a triangle's y extent, empty or not)"),
    ("span_gen.spans", "spans", "non-empty spans emitted (equals span_generator.span_counts)"),
    ("span_gen.busy_cycles", "cycles", "clocks the span generator was walking a row"),
    ("span_gen.stall_cycles.fifo_full", "cycles",
     "clocks a finished span waited for room in a raster unit's span FIFO"),
    ("span_gen.stall_cycles.fifo_empty", "cycles", "clocks the span generator was idle waiting for a set-up triangle"),
    ("zunit.iterator.spans", "spans", "spans taken by the raster units' Z iterators (one per unit it touches)"),
    ("zunit.iterator.fragments", "fragments", "fragments produced by the Z iterators"),
    ("zunit.iterator.stall_cycles.fifo_full", "cycles", "unit-clocks an iterator held a fragment: fragment FIFO full"),
    ("zunit.iterator.stall_cycles.fifo_empty", "cycles", "unit-clocks an iterator had no span to iterate"),
    ("zunit.fragments", "fragments", "fragments executed by the fragment units (program run per fragment)"),
    ("zunit.compares", "compares", "depth compares performed (fragments x compare ops of the program)"),
    ("zunit.logic_ops", "ops", "logic ops (and/or/not) performed"),
    ("zunit.z_writes", "writes", "Z_buffer words written (the program's write condition held)"),
    ("zunit.id_writes", "writes", "item buffer words written"),
    ("zunit.busy_cycles", "cycles",
     "unit-clocks the fragment units spent issuing fragments (fragments x issue interval)"),
    ("zunit.stall_cycles.fifo_empty", "cycles", "unit-clocks a fragment unit was ready but had no fragment (starved)"),
    ("zunit.stall_cycles.memory_bandwidth", "cycles",
     "unit-clocks a fragment waited for a bank busy with a read or write"),
    ("zunit.stall_cycles.rmw_turnaround", "cycles",
     "unit-clocks a fragment waited for a bank held by a read-modify-write"),
    ("zunit.starved_by.iterator", "cycles", "starved unit-clocks while its iterator was busy (iterator-bound)"),
    ("zunit.starved_by.span_gen", "cycles",
     "starved unit-clocks while the span generator was walking rows (span-bound)"),
    ("zunit.starved_by.setup", "cycles", "starved unit-clocks while setup was working (setup-bound)"),
    ("zunit.starved_by.bus", "cycles", "starved unit-clocks while the bus was still transferring (bus-bound)"),
    ("zunit.starved_by.fill_drain", "cycles", "starved unit-clocks with nothing upstream (pipeline fill / drain)"),
    ("memory.z_buffer.reads", "words", "Z_buffer words read (one per fragment)"),
    ("memory.z_buffer.bytes_read", "bytes", "Z_buffer bytes read"),
    ("memory.z_buffer.writes", "words", "Z_buffer words written"),
    ("memory.z_buffer.bytes_written", "bytes", "Z_buffer bytes written"),
    ("memory.z_buffer.busy_cycles", "bank-cycles", "bank-clocks the Z_buffer banks were reserved"),
    ("memory.previous_z.reads", "words", "previous_Z words read (programs with rdp)"),
    ("memory.previous_z.bytes_read", "bytes", "previous_Z bytes read"),
    ("memory.previous_z.busy_cycles", "bank-cycles", "bank-clocks the previous_Z banks were reserved"),
    ("memory.item_buffer.writes", "words", "item buffer words written"),
    ("memory.item_buffer.bytes_written", "bytes", "item buffer bytes written"),
    ("memory.item_buffer.busy_cycles", "bank-cycles", "bank-clocks the item buffer banks were reserved"),
)

# Counters the host-side part of a pass adds (not produced by the kernel).
EXTRA: tuple[tuple[str, str, str], ...] = (
    ("readback.bytes", "bytes", "id (and Z) image bytes read back to the host after the pass"),
    ("readback.cycles", "cycles", "clocks the readback took over the host bus (after the pass, not overlapped)"),
    ("clear.cycles", "cycles", "clocks to clear Z_buffer and the item buffer before the pass"),
    ("analytic.stage_cycles.bus", "cycles", "analytic model: busy clocks of the bus (or display list)"),
    ("analytic.stage_cycles.setup", "cycles", "analytic model: busy clocks of setup"),
    ("analytic.stage_cycles.span_gen", "cycles", "analytic model: busy clocks of the span generator"),
    ("analytic.stage_cycles.iterator", "cycles", "analytic model: busy clocks of the busiest Z iterator"),
    ("analytic.stage_cycles.fragment", "cycles", "analytic model: busy clocks of the busiest fragment unit"),
    ("analytic.in_range", "flag", "analytic model: 1 when the pass is within the level's stated bound, 0 when not"),
)

INDEX = {name: i for i, (name, _, _) in enumerate(COUNTERS)}
N_COUNTERS = len(COUNTERS)

# The kernels' names for the indices (numba reads module globals as constants).
C_PASS_CYCLES = INDEX["pass.cycles"]
C_BUS_TRIS, C_BUS_BYTES = INDEX["bus.triangles"], INDEX["bus.bytes"]
C_BUS_BUSY, C_BUS_FULL = INDEX["bus.busy_cycles"], INDEX["bus.stall_cycles.fifo_full"]
C_DL_TRIS = INDEX["display_list.triangles"]
C_SU_TRIS, C_SU_CULLED, C_SU_BUSY = INDEX["setup.triangles"], INDEX["setup.culled"], INDEX["setup.busy_cycles"]
C_SU_FULL, C_SU_EMPTY = INDEX["setup.stall_cycles.fifo_full"], INDEX["setup.stall_cycles.fifo_empty"]
C_SG_TRIS, C_SG_ROWS, C_SG_SPANS = INDEX["span_gen.triangles"], INDEX["span_gen.rows"], INDEX["span_gen.spans"]
C_SG_BUSY, C_SG_FULL = INDEX["span_gen.busy_cycles"], INDEX["span_gen.stall_cycles.fifo_full"]
C_SG_EMPTY = INDEX["span_gen.stall_cycles.fifo_empty"]
C_IT_SPANS, C_IT_FRAGS = INDEX["zunit.iterator.spans"], INDEX["zunit.iterator.fragments"]
C_IT_FULL, C_IT_EMPTY = INDEX["zunit.iterator.stall_cycles.fifo_full"], INDEX["zunit.iterator.stall_cycles.fifo_empty"]
C_ZU_FRAGS, C_ZU_CMP, C_ZU_LOGIC = INDEX["zunit.fragments"], INDEX["zunit.compares"], INDEX["zunit.logic_ops"]
C_ZU_ZW, C_ZU_IW, C_ZU_BUSY = INDEX["zunit.z_writes"], INDEX["zunit.id_writes"], INDEX["zunit.busy_cycles"]
C_ZU_EMPTY, C_ZU_MEM = INDEX["zunit.stall_cycles.fifo_empty"], INDEX["zunit.stall_cycles.memory_bandwidth"]
C_ZU_RMW = INDEX["zunit.stall_cycles.rmw_turnaround"]
C_BY_ITER, C_BY_SPAN = INDEX["zunit.starved_by.iterator"], INDEX["zunit.starved_by.span_gen"]
C_BY_SETUP, C_BY_BUS = INDEX["zunit.starved_by.setup"], INDEX["zunit.starved_by.bus"]
C_BY_FILL = INDEX["zunit.starved_by.fill_drain"]
C_MZ_READS, C_MZ_BREAD = INDEX["memory.z_buffer.reads"], INDEX["memory.z_buffer.bytes_read"]
C_MZ_WRITES, C_MZ_BWRITE = INDEX["memory.z_buffer.writes"], INDEX["memory.z_buffer.bytes_written"]
C_MZ_BUSY = INDEX["memory.z_buffer.busy_cycles"]
C_MP_READS, C_MP_BREAD = INDEX["memory.previous_z.reads"], INDEX["memory.previous_z.bytes_read"]
C_MP_BUSY = INDEX["memory.previous_z.busy_cycles"]
C_MI_WRITES, C_MI_BWRITE = INDEX["memory.item_buffer.writes"], INDEX["memory.item_buffer.bytes_written"]
C_MI_BUSY = INDEX["memory.item_buffer.busy_cycles"]
UNITS = {name: unit for name, unit, _ in COUNTERS + EXTRA}
DESCRIPTIONS = {name: desc for name, _, desc in COUNTERS + EXTRA}

# Stall causes of the summary, each the sum of the dotted counters listed.
STALL_CAUSES = {
    "fifo_full": ("bus.stall_cycles.fifo_full", "setup.stall_cycles.fifo_full", "span_gen.stall_cycles.fifo_full",
                  "zunit.iterator.stall_cycles.fifo_full"),
    "fifo_empty": ("zunit.stall_cycles.fifo_empty",),
    "memory_bandwidth": ("zunit.stall_cycles.memory_bandwidth",),
    "rmw_turnaround": ("zunit.stall_cycles.rmw_turnaround",),
    "iterator_bound": ("zunit.starved_by.iterator",),
    "span_bound": ("zunit.starved_by.span_gen",),
    "setup_bound": ("zunit.starved_by.setup",),
    "bus_bound": ("zunit.starved_by.bus",),
    "fill_drain": ("zunit.starved_by.fill_drain",),
}


def to_dict(array) -> dict:
    """Kernel counter array -> {dotted name: int}."""
    return {name: int(array[i]) for i, (name, _, _) in enumerate(COUNTERS)}


def total(dicts) -> dict:
    """Sum of counter dicts (over passes)."""
    out: dict = {}
    for d in dicts:
        for k, v in d.items():
            out[k] = out.get(k, 0) + v
    return out


def stall_summary(counters: dict) -> dict:
    """{cause: cycles} from dotted counters (causes listed in STALL_CAUSES)."""
    return {cause: int(sum(counters.get(k, 0) for k in keys)) for cause, keys in STALL_CAUSES.items()}

