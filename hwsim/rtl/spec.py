"""What the RTL is generated from: the hardware description the cycle level uses, as plain data.

`RtlSpec.from_config` takes the config, the program and hwsim.timing's Timing (clock counts of
the memory model, issue interval, decision latency, micro-word cycles), so both levels are built
from one description.  Pure Python: importable without Amaranth.
"""
from __future__ import annotations

from dataclasses import dataclass

from hwsim.rtl import RtlError

# Largest scene the rtl level simulates (Amaranth's simulator runs some thousand clocks per second).
MAX_PIXELS = 64 * 64
MAX_FRAGMENTS = 1 << 16


@dataclass(frozen=True)
class RtlSpec:
    width: int
    height: int
    unit: str                   # hardwired | microcoded
    code: tuple                 # Program.code rows (opcode, dst, src1, src2)
    program_name: str
    word_cycles: tuple          # microcoded: clocks of each word; hardwired: ()
    z_bits: int
    id_bits: int
    units: int                  # raster units, pixels px mod units
    span_depth: int
    frag_depth: int
    banks_x: int
    banks_y: int
    shared: bool
    reads_pz: bool
    rd_z: int                   # clocks a bank is busy for a Z word read
    wr_z: int
    wr_id: int
    turn: int                   # read -> write turnaround clocks
    decide: int                 # read issue -> write decision (read latency + execute)
    issue: int                  # clocks between fragments of one raster unit
    pipelined_and: bool
    program: object = None      # the Program (for the microsequencer's word grouping)

    @staticmethod
    def from_config(config, program, timing, depth, width: int, height: int) -> "RtlSpec":
        """The spec of a config / program / depth format; RtlError for what the RTL does not model."""
        if depth.bits == 0:
            raise RtlError("the rtl level models integer depth words only (z_bits 16, 24 or 32), not float")
        ppc = float(config.get("zunit.pixels_per_clock"))
        if ppc != 1.0:
            raise RtlError(f"the rtl level models zunit.pixels_per_clock = 1.0 only, got {ppc}")
        if width * height > MAX_PIXELS:
            raise RtlError(f"the rtl level simulates images of at most {MAX_PIXELS} pixels (e.g. 64x64); "
                           f"got {width}x{height}")
        spec = RtlSpec(width, height, timing.unit, tuple(tuple(int(v) for v in r) for r in program.code),
                       program.name, tuple(timing.word_cycles), depth.bits, int(config.get("memory.id_bits")),
                       int(config.get("zunit.raster_units")), int(config.get("span_gen.fifo_depth")),
                       int(config.get("zunit.fragment_fifo_depth")), int(config.get("memory.banks_x")),
                       int(config.get("memory.banks_y")), bool(config.get("memory.shared_banks")),
                       program.reads_previous_z, timing.read_cycles_z, timing.write_cycles_z,
                       timing.write_cycles_id, timing.turnaround, timing.decision_latency,
                       timing.issue_interval, bool(config.get("zunit.pipelined_and")), program)
        if spec.unit == "microcoded" and spec.decide <= spec.issue:
            raise RtlError(f"the rtl microsequencer needs a decision latency ({spec.decide} clocks) longer "
                           f"than the program's {spec.issue} micro-cycles")
        return spec
