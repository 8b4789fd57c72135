"""Clock period and per-fragment cost of the fragment unit, derived from the program and the config.

SPEC §7 names two implementations; `derive_timing(config, program)` returns a `Timing` for either.

hardwired (`unit = "hardwired"`)
    The fragment unit is a pipeline, one fragment per clock per raster unit at best.  Its
    stages and their critical paths (ns) come from the program's dataflow and the [zunit] delays:
      z_iterate    the Z iterator's adder (the `step` op: z_iterate_ns)
      memory_read  capture of the returning Z words (rdz / rdp in parallel: max of memory_read_ns)
      compare      the compares in parallel (max of compare_ns), then every dependent logic op
                   (and / or / not) on the longest path adds its and_delay_ns, then the write
                   enable drive (write_enable_ns) of the condition the writes use
      logic        only with `pipelined_and = true` and a program with logic ops: the logic ops
                   move here, after a pipeline register; the compare stage then ends at the
                   registered compare results (still through the condition drive, write_enable_ns,
                   which every stage that ends in a condition pays), and this stage pays the
                   logic chain plus the write-enable drive.  One more cycle of fragment latency.
    The clock period is max over stages of (register_overhead_ns + critical path).  All blocks of
    the raster subsystem (setup, span generator, iterator, fragment unit, memory controller) are
    one synchronous clock domain, so their per-cycle costs scale with this period.

microcoded (`unit = "microcoded"`)
    The program runs on a microsequencer clocked at microcode.clock_hz.  Each micro-instruction
    word costs the max of its ops' ISA `cycles`, and more when the word needs more of a resource
    (comparator, logic unit, memory port, ...) than [microcode] provides: n ops on a resource
    with k units issue in ceil(n / k) rounds.  previous_z_ports = 0 means previous_Z sits behind
    the Z_buffer port, so `rdp` competes with `rdz` for z_ports.  Cycles per fragment = the
    sum over words; the sequencer starts the next fragment when the last word ends.  A word's
    ops take effect at the clock edge that ends it, so the write decision reaches the memory
    when the word holding the first write ends: execute_cycles = the cycles of the words after
    the read word, up to and including that one.

Memory accesses are in ns in the config and become whole clocks here (a synchronous memory
controller rounds up).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from hwsim import stats
from hwsim.config import ConfigError, HardwareConfig
from hwsim.setup import TRIANGLE_DTYPE
from hwsim.zunit import DepthFormat
from microcode.assembler import Program

# ISA resource name -> [microcode] key giving how many the microsequencer's datapath has.
RESOURCE_KEYS = {
    "z_port": "microcode.z_ports",
    "previous_z_port": "microcode.previous_z_ports",
    "comparator": "microcode.comparators",
    "logic": "microcode.logic_units",
    "id_port": "microcode.id_ports",
    "flag": "microcode.flag_units",
    "iterator": "microcode.iterators",
}


@dataclass(frozen=True)
class Timing:
    """Everything the timed models need about the clock and the fragment unit."""

    unit: str                       # hardwired | microcoded
    period_ns: float
    stages: dict                    # stage -> critical path incl. register overhead (ns); microcoded: {}
    critical_stage: str             # the stage that sets the period ("microsequencer" when microcoded)
    word_cycles: tuple              # microcoded: cycles per micro-instruction word; hardwired: ()
    issue_interval: int             # clocks between fragments entering one raster unit's fragment unit
    execute_cycles: int             # clocks from the fragment's read issue to its write decision, excl. memory
    read_latency: int               # clocks from read issue to data
    read_cycles_z: int              # clocks a bank is busy for one Z word read
    write_cycles_z: int             # clocks a bank is busy for one Z word write
    write_cycles_id: int            # clocks a bank is busy for one id word write
    turnaround: int                 # clocks to turn a bank from read to write (read-modify-write)
    reads_previous_z: bool
    logic_depth: int                # logic ops on the longest compare -> write path
    shared_banks: bool              # memory.shared_banks: the three buffers in one bank set
    z_bytes: int                    # bytes of a depth word (DepthFormat.word_bytes)
    id_bytes: int                   # bytes of an item buffer word, ceil(memory.id_bits / 8)
    triangle_bytes: int             # bytes of one triangle on the host bus (`triangle_bytes`)
    bus_bytes_per_clock: float      # host.bus_bytes_per_s over one clock
    readback_z: bool                # host.readback_z: the Z image is read back with the id image
    clear_pixels_per_clock: float   # memory.clear_pixels_per_clock
    notes: dict = field(default_factory=dict)

    @property
    def clock_hz(self) -> float:
        return 1e9 / self.period_ns

    @property
    def cycles_per_fragment(self) -> int:
        """Best-case clocks per fragment per raster unit (1 hardwired; sum of words microcoded)."""
        return self.issue_interval

    @property
    def decision_latency(self) -> int:
        """Clocks from a fragment's read issue until its write decision is known."""
        return self.read_latency + self.execute_cycles

    @property
    def fragment_latency(self) -> int:
        """Clocks from a writing fragment's read issue until its last write ends (the pass's drain).

        The cycle level's read-modify-write hold: the write starts when both the read has turned
        around (read + turnaround, the read twice when previous_Z shares the bank) and the
        decision is known, then takes the Z write (and, on shared banks, the id write); an id
        write on its own banks starts at the decision."""
        read = self.read_cycles_z * (2 if self.shared_banks and self.reads_previous_z else 1)
        write = self.write_cycles_z + (self.write_cycles_id if self.shared_banks else 0)
        hold = max(read + self.turnaround, self.decision_latency) + write
        return hold if self.shared_banks else max(hold, self.decision_latency + self.write_cycles_id)

    def bus_clocks(self, n_triangles: int) -> float:
        """Clocks the host bus takes to send `n_triangles` triangles (a pass that pays the bus)."""
        return n_triangles * self.triangle_bytes / self.bus_bytes_per_clock

    def readback_bytes(self, width: int, height: int) -> int:
        """Bytes read back to the host after a pass: the id image (+ the Z image when readback_z)."""
        return width * height * (self.id_bytes + (self.z_bytes if self.readback_z else 0))

    def host_pass_cycles(self, width: int, height: int) -> tuple[int, int, int]:
        """(readback bytes, readback clocks, clear clocks) of one pass, paid outside the pipeline."""
        rb = self.readback_bytes(width, height)
        return rb, math.ceil(rb / self.bus_bytes_per_clock), math.ceil(width * height / self.clear_pixels_per_clock)


def _ns(cfg: HardwareConfig, key: str) -> float:
    return float(cfg.get(f"zunit.{key}")) if key else 0.0


def compare_paths(cfg: HardwareConfig, program: Program) -> dict:
    """Critical paths (ns, without register overhead) of the compare / logic stages.

    Returns {'compare': ns, 'logic': ns or 0.0, 'depth': logic ops on the longest path}.  Uses
    the program's dataflow: the arrival time of each condition register, compare results
    first (in parallel), logic ops adding their delay after their latest operand.
    """
    pipelined = bool(cfg.get("zunit.pipelined_and"))
    arrive: dict[str, float] = {}       # condition register -> arrival (ns) in its stage
    depth: dict[str, int] = {}
    in_logic: dict[str, bool] = {}      # whether the register is produced in the logic stage
    compare_end = 0.0
    logic_end = 0.0
    max_depth = 0
    writes = []
    for word in program.words:
        for op in word:
            if op.kind == "compare":
                dst = op.operands[0]
                arrive[dst] = _ns(cfg, op.delay)
                depth[dst] = 0
                in_logic[dst] = False
                compare_end = max(compare_end, arrive[dst])
            elif op.kind == "logic":
                dst, srcs = op.operands[0], op.operands[1:]
                if pipelined:
                    # operands come registered from the compare stage (arrival 0), or from
                    # earlier logic ops of this stage
                    t = max((arrive[s] if in_logic.get(s) else 0.0) for s in srcs)
                    in_logic[dst] = True
                else:
                    t = max(arrive.get(s, 0.0) for s in srcs)
                    in_logic[dst] = False
                arrive[dst] = t + _ns(cfg, op.delay)
                depth[dst] = max(depth.get(s, 0) for s in srcs) + 1
            elif op.kind == "write":
                writes.append(op)
    has_logic = any(in_logic.values())
    for op in writes:
        src = op.operands[0]
        we = _ns(cfg, op.delay)
        max_depth = max(max_depth, depth.get(src, 0))
        if in_logic.get(src):
            logic_end = max(logic_end, arrive[src] + we)
        else:
            compare_end = max(compare_end, arrive.get(src, 0.0) + we)
    if has_logic:
        # the compare stage ends in registered conditions: it still drives them (write_enable_ns)
        we = max((_ns(cfg, op.delay) for op in writes), default=0.0)
        compare_end = max(compare_end, max(arrive[r] for r in arrive if not in_logic.get(r)) + we)
    return {"compare": compare_end, "logic": logic_end if has_logic else 0.0, "depth": max_depth,
            "has_logic_stage": has_logic}


def _word_cost(cfg: HardwareConfig, word) -> tuple[int, str]:
    """(cycles, what set them) of one micro-instruction word on the microsequencer."""
    cost = max(op.cycles for op in word)
    why = "op cycles"
    demand: dict[str, list[int]] = {}
    for op in word:
        res = op.resource
        if res == "previous_z_port" and int(cfg.get("microcode.previous_z_ports")) == 0:
            res = "z_port"                      # previous_Z behind the Z_buffer port
        demand.setdefault(res, []).append(op.cycles)
    for res, cyc in demand.items():
        key = RESOURCE_KEYS.get(res)
        if key is None:
            raise ConfigError(f"isa resource {res!r} has no [microcode] count")
        avail = int(cfg.get(key))
        if avail <= 0:
            raise ConfigError(f"{cfg.source}: {key} = {avail} but the program needs a {res}")
        cyc = sorted(cyc, reverse=True)
        rounds = sum(max(cyc[i:i + avail]) for i in range(0, len(cyc), avail))
        if rounds > cost:
            cost, why = rounds, f"{len(cyc)} x {res} on {avail}"
    return cost, why


def _mem_cycles(ns: float, bits: int, width_bits: int, period_ns: float) -> int:
    """Clocks a bank is busy for one access of a `bits` word: ceil(ns / period) per bus beat."""
    beats = -(-bits // width_bits)
    return beats * max(1, math.ceil(ns / period_ns - 1e-9))


def derive_timing(cfg: HardwareConfig, program: Program, z_bits=24) -> Timing:
    """The Timing of `program` on `cfg`, for depth words of `z_bits` (16 | 24 | 32 | "float")."""
    unit = cfg.get("unit")
    depth = DepthFormat.parse(z_bits)
    z_word_bits = 8 * depth.word_bytes
    id_bits = int(cfg.get("memory.id_bits"))
    notes: dict = {}
    if unit == "hardwired":
        reg = float(cfg.get("zunit.register_overhead_ns"))
        paths = compare_paths(cfg, program)
        stages = {}
        steps = [op for w in program.words for op in w if op.kind == "step"]
        reads = [op for w in program.words for op in w if op.kind == "memory_read"]
        stages["z_iterate"] = reg + max((_ns(cfg, op.delay) for op in steps), default=0.0)
        stages["memory_read"] = reg + max((_ns(cfg, op.delay) for op in reads), default=0.0)
        stages["compare"] = reg + paths["compare"]
        if paths["has_logic_stage"]:
            stages["logic"] = reg + paths["logic"]
        period = max(stages.values())
        critical = max(stages, key=lambda s: stages[s])
        word_cycles: tuple = ()
        issue = 1
        execute = 2 if paths["has_logic_stage"] else 1       # compare [+ logic] after the data returns
        notes["logic_depth"] = paths["depth"]
    elif unit == "microcoded":
        period = 1e9 / float(cfg.get("microcode.clock_hz"))
        stages = {}
        critical = "microsequencer"
        costs = [_word_cost(cfg, w) for w in program.words]
        word_cycles = tuple(c for c, _ in costs)
        notes["word_limits"] = [why for _, why in costs]
        issue = sum(word_cycles)
        # the write decision reaches the memory at the end of the word holding the first write:
        # a word's ops take effect at the clock edge that ends it (as the compare word's
        # conditions do), so that word's cycles are counted before the bank's write cycles
        first_write = next((i for i, w in enumerate(program.words) if any(op.kind == "write" for op in w)),
                           len(program.words) - 1)
        execute = max(1, sum(word_cycles[1:first_write + 1]))
        paths = {"depth": 0}
    else:
        raise ConfigError(f"{cfg.source}: unit = {unit!r}; expected \"microcoded\" or \"hardwired\"")
    width = int(cfg.get("memory.bank_width_bits"))
    read_latency = max(1, math.ceil(float(cfg.get("memory.read_latency_ns")) / period - 1e-9))
    rd_z = _mem_cycles(float(cfg.get("memory.read_ns")), z_word_bits, width, period)
    wr_z = _mem_cycles(float(cfg.get("memory.write_ns")), z_word_bits, width, period)
    wr_id = _mem_cycles(float(cfg.get("memory.write_ns")), id_bits, width, period)
    turn = math.ceil(float(cfg.get("memory.rmw_turnaround_ns")) / period - 1e-9)
    return Timing(unit, period, stages, critical, word_cycles, issue, execute, read_latency, rd_z, wr_z, wr_id, turn,
                  program.reads_previous_z, int(paths["depth"]), bool(cfg.get("memory.shared_banks")),
                  depth.word_bytes, (id_bits + 7) // 8, triangle_bytes(cfg),
                  float(cfg.get("host.bus_bytes_per_s")) * period * 1e-9, bool(cfg.get("host.readback_z")),
                  float(cfg.get("memory.clear_pixels_per_clock")), notes)


def triangle_bytes(cfg: HardwareConfig) -> int:
    """Bytes one triangle takes over the host bus: host.triangle_bytes, 0 = the TRIANGLE record."""
    n = int(cfg.get("host.triangle_bytes"))
    return n if n > 0 else TRIANGLE_DTYPE.itemsize


# Integer parameter slots of the timed kernels (hwsim.pipeline.run_pass, hwsim.analytic.pass_clocks).
(P_ISSUE, P_DECIDE, P_RD_Z, P_WR_Z, P_WR_ID, P_TURN, P_READS_PZ, P_BX, P_BY, P_SHARED,
 P_SETUP, P_SPAN, P_CMD_D, P_SETUP_D, P_SPAN_D, P_FRAG_D, P_BUS_PASS, P_MEMO, P_NCMP, P_NLOGIC,
 P_ZBYTES, P_IDBYTES, P_MAXCYC, P_SKIP, P_TRACE0) = range(25)
N_IP = 25
# Float parameter slots: bus bytes per clock, bytes per triangle, the Z iterator's pixels per clock.
F_BUS_BPC, F_TRI_BYTES, F_PPC = 0, 1, 2


def kernel_params(config, program, timing: Timing, bus_pass: bool, memo: bool, width: int, height: int,
                  n_triangles: int, skip: bool = True):
    """(ip, fp) parameter arrays (P_* / F_* slots) of the timed kernels for a config / program / pass."""
    ip = np.zeros(N_IP, np.int64)
    ip[P_ISSUE] = timing.issue_interval
    ip[P_DECIDE] = timing.decision_latency
    ip[P_RD_Z] = timing.read_cycles_z
    ip[P_WR_Z] = timing.write_cycles_z
    ip[P_WR_ID] = timing.write_cycles_id
    ip[P_TURN] = timing.turnaround
    ip[P_READS_PZ] = int(program.reads_previous_z)
    ip[P_BX] = int(config.get("memory.banks_x"))
    ip[P_BY] = int(config.get("memory.banks_y"))
    ip[P_SHARED] = int(timing.shared_banks)
    ip[P_SETUP] = int(config.get("setup.cycles_per_triangle"))
    ip[P_SPAN] = int(config.get("span_gen.cycles_per_span"))
    ip[P_CMD_D] = int(config.get("host.command_fifo_depth"))
    ip[P_SETUP_D] = int(config.get("setup.fifo_depth"))
    ip[P_SPAN_D] = int(config.get("span_gen.fifo_depth"))
    ip[P_FRAG_D] = int(config.get("zunit.fragment_fifo_depth"))
    ip[P_BUS_PASS] = int(bus_pass)
    ip[P_MEMO] = int(memo)
    ip[P_SKIP] = int(skip)
    ip[P_NCMP] = sum(op.kind == "compare" for w in program.words for op in w)
    ip[P_NLOGIC] = sum(op.kind == "logic" for w in program.words for op in w)
    ip[P_ZBYTES] = timing.z_bytes
    ip[P_IDBYTES] = timing.id_bytes
    fp = np.zeros(3)
    fp[F_BUS_BPC] = timing.bus_bytes_per_clock
    fp[F_TRI_BYTES] = float(timing.triangle_bytes)
    fp[F_PPC] = float(config.get("zunit.pixels_per_clock"))
    # safety bound: far more clocks than any pass can need (a stuck kernel ends instead of hanging)
    per_tri = fp[F_TRI_BYTES] / fp[F_BUS_BPC] + ip[P_SETUP] + 4096 * ip[P_SPAN]
    ip[P_MAXCYC] = int(min(2 ** 62, 1000 + n_triangles * per_tri * 4
                           + 64 * width * height * (timing.issue_interval + timing.fragment_latency + 16)))
    return ip, fp


@njit(cache=True, inline="always")
def memory_params(ip):
    """(issue, decide, rd_z, wr_z, wr_id, turn, reads_pz, bx, by, shared) of `ip`: the fragment unit and banks."""
    return (ip[P_ISSUE], ip[P_DECIDE], ip[P_RD_Z], ip[P_WR_Z], ip[P_WR_ID], ip[P_TURN], ip[P_READS_PZ] != 0,
            ip[P_BX], ip[P_BY], ip[P_SHARED] != 0)


@njit(cache=True, inline="always")
def upstream_params(ip, fp):
    """(setup clocks, row clocks, cmd / setup / span / fragment FIFO depths, bus bytes per clock, triangle
    bytes, pixels per clock) of `ip` / `fp`: the bus, setup, span generator and iterator."""
    return (ip[P_SETUP], max(ip[P_SPAN], 1), ip[P_CMD_D], ip[P_SETUP_D], ip[P_SPAN_D], ip[P_FRAG_D],
            fp[F_BUS_BPC], fp[F_TRI_BYTES], fp[F_PPC])


def summarize(timing: Timing, passes, config: HardwareConfig, cycles: int | None = None,
              counters: dict | None = None) -> dict:
    """Whole-frame timing of a run (the timed units' `timing_summary`): `cycles` and `counters` are the passes'
    sums unless given (the sampled level's estimates), and every figure derived from them follows them."""
    counters = stats.total(p.counters for p in passes) if counters is None else counters
    cycles = int(sum(p.cycles or 0 for p in passes)) if cycles is None else cycles
    host = int(counters.get("readback.cycles", 0) + counters.get("clear.cycles", 0))
    period_s = timing.period_ns * 1e-9
    seconds = cycles * period_s
    triangles = int(sum(p.triangles for p in passes))
    fragments = int(sum(p.fragments for p in passes))
    units = int(config.get("zunit.raster_units"))
    return {
        "unit": timing.unit,
        "passes": len(passes),
        "cycles": cycles,
        "clock_hz": timing.clock_hz,
        "clock_period_ns": timing.period_ns,
        "simulated_seconds": seconds,
        "polys_per_second": triangles / seconds if seconds > 0 else 0.0,
        "triangles_total": triangles,
        "fragments_total": fragments,
        "fragments_per_second": fragments / seconds if seconds > 0 else 0.0,
        "cycles_per_fragment": timing.cycles_per_fragment,
        "cycles_per_fragment_measured": cycles * units / fragments if fragments else 0.0,
        "raster_units": units,
        "fragment_latency_cycles": timing.fragment_latency,
        "decision_latency_cycles": timing.decision_latency,
        "critical_path_ns": dict(timing.stages),
        "critical_stage": timing.critical_stage,
        "word_cycles": list(timing.word_cycles),
        "frame_cycles": cycles + host,
        "frame_seconds": (cycles + host) * period_s,
        "polys_per_second_with_readback": triangles / ((cycles + host) * period_s) if cycles + host else 0.0,
        "memory_bytes": {
            "z_read": int(counters.get("memory.z_buffer.bytes_read", 0)),
            "previous_z_read": int(counters.get("memory.previous_z.bytes_read", 0)),
            "z_write": int(counters.get("memory.z_buffer.bytes_written", 0)),
            "id_write": int(counters.get("memory.item_buffer.bytes_written", 0)),
            "readback": int(counters.get("readback.bytes", 0)),
        },
        "bus_bytes": int(counters.get("bus.bytes", 0)),
        "stall_cycles": stats.stall_summary(counters),
        "counters": counters,
    }
