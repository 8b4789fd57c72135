"""The unit as the host driver sees it: load faces, start a pass, read back.

Every fidelity level implements `Unit`:
  functional  images only (truth-table peel, no timing)
  layers      (hwsim.layers) the same layers from one per-pixel sort, no timing
  analytic    (hwsim.analytic) the functional images plus cycles from event-time recurrences
  cycle       (hwsim.pipeline) the program executed per fragment in a cycle-by-cycle pipeline
  auto:T      (hwsim.auto) analytic, checked on sampled passes against cycle; cycle when off by > T
  rtl         (hwsim.rtl) the raster units as Amaranth RTL in Amaranth's simulator (small scenes)
so the host drives any of them the same way.  `make_unit` picks one by name.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hwsim.config import HardwareConfig
from hwsim.functional import FRAGMENT_CACHE_LIMIT, by_rows, draw_pass, rasterize, replay_pass
from hwsim.span_generator import span_counts
from hwsim.memory import encode_rgb
from hwsim.setup import Setup, setup_triangles
from hwsim.zunit import DepthFormat
from microcode.assembler import Program
from microcode.execute import truth_table


@dataclass
class PassResult:
    """Counters of one pass.  Timing fields stay None at the functional level."""

    index: int
    fragments: int
    z_writes: int
    id_writes: int
    modified: bool
    triangles: int
    cycles: int | None = None
    counters: dict = field(default_factory=dict)     # dotted block counters (timed levels)


class Unit:
    """Base: frame memories, the program and the resident triangles; subclasses draw."""

    fidelity = "functional"
    fragment_cache_limit = FRAGMENT_CACHE_LIMIT    # fragments; 0 = rasterize every pass

    def __init__(self, config: HardwareConfig, program: Program, width: int, height: int,
                 z_bits, subpixel_bits: int = 16):
        self.config = config
        self.program = program
        self.width, self.height = width, height
        self.depth = DepthFormat.parse(z_bits)
        self.subpixel_bits = subpixel_bits
        self.one = 1 << subpixel_bits
        self.table = truth_table(program)
        self.id_bits = int(config.get("memory.id_bits"))
        self.z_buffer = np.empty((height, width))
        self.previous_z = np.empty((height, width))
        self.item_buffer = np.zeros((height, width), np.uint32)
        self.tris: Setup | None = None
        self.passes: list[PassResult] = []

    # -- the driver's interface -------------------------------------------------------------
    def load_faces(self, triangles: np.ndarray) -> None:
        """Take the scene's triangles (hwsim.setup.TRIANGLE_DTYPE) into graphics memory."""
        self.tris = setup_triangles(triangles, self.subpixel_bits)
        self.previous_z.fill(self.depth.start_values(self.program.order)[0])
        self.passes = []
        self._stream = None

    def start_pass(self) -> PassResult:
        """Swap previous_z and z_buffer (after the first pass), clear, draw every face once."""
        if self.passes:
            self.z_buffer, self.previous_z = self.previous_z, self.z_buffer
        self.z_buffer.fill(self.depth.start_values(self.program.order)[1])
        self.item_buffer.fill(0)
        result = self._draw(len(self.passes))
        self.passes.append(result)
        return result

    def draw_from(self, index: int, previous_z: np.ndarray) -> PassResult:
        """Pass `index` of the frame drawn from `previous_z` (what Z_buffer held after pass index - 1),
        outside the frame's pass list: the auto level's sampled passes.  Leaves the memories as
        that pass does."""
        self.previous_z[...] = previous_z
        self.z_buffer.fill(self.depth.start_values(self.program.order)[1])
        self.item_buffer.fill(0)
        return self._draw(index)

    def read_back(self) -> tuple[np.ndarray, np.ndarray]:
        """(item buffer as (H, W, 3 or 4) uint8 RGB(A), z_buffer stored depths (H, W) float64)."""
        return encode_rgb(self.item_buffer, 3 if self.id_bits <= 24 else 4), self.z_buffer.copy()

    # -- levels override ----------------------------------------------------------------------
    def _fragment_stream(self):
        """The frame's fragments (row_ptr, column, stored depth, id), by row and in draw order within each
        row (`hwsim.functional.by_rows`), or None when over the cache limit."""
        if self._stream is None:
            t = self.tris
            n = int(span_counts(t.X, t.Y, t.bias, t.area2, self.width, self.height, self.one)[1].sum())
            if n > self.fragment_cache_limit:
                self._stream = False
            else:
                pixel, depth, face = np.empty(n, np.int64), np.empty(n), np.empty(n, np.uint32)
                rasterize(t.X, t.Y, t.Z, t.ids, t.area2, t.bias, t.rows, t.cols, self.one, self.depth.scale,
                          self.width, self.height, pixel, depth, face)
                if 0 < self.depth.bits <= 24:        # codes below 2^24: exact in float32, fewer bytes a pass
                    depth = depth.astype(np.float32)
                self._stream = by_rows(pixel, depth, face, self.width, self.height)
        return self._stream or None

    def _draw(self, index: int) -> PassResult:
        """Functional pass: replay the cached fragment stream (rasterized once per frame), else draw."""
        t = self.tris
        stream = self._fragment_stream()
        if stream is not None:
            frags, zw, iw, mod = replay_pass(*stream, self.width, self.table, self.z_buffer.reshape(-1),
                                             self.previous_z.reshape(-1), self.item_buffer.reshape(-1))
            return PassResult(index, int(frags), int(zw), int(iw), bool(mod), t.count)
        frags, zw, iw, mod = draw_pass(t.X, t.Y, t.Z, t.ids, t.area2, t.bias, t.rows, t.cols, self.one, self.table,
                                       self.depth.scale, self.z_buffer, self.previous_z, self.item_buffer)
        return PassResult(index, int(frags), int(zw), int(iw), bool(mod), t.count)

    def timing_summary(self) -> dict:
        """Whole-frame timing (cycles, clock_hz, ...); empty at the functional level."""
        return {}


FIDELITIES = ("functional", "layers", "analytic", "cycle")
# Not in FIDELITIES (the levels every scene can use): rtl, which takes small integer-depth scenes.
RESTRICTED_FIDELITIES = ("rtl",)


def make_unit(fidelity: str, config: HardwareConfig, program: Program, width: int, height: int,
              z_bits, subpixel_bits: int = 16) -> Unit:
    """The unit at a fidelity level (functional | layers | analytic | cycle | rtl), or "auto:T": the
    analytic level checked against the cycle level on sampled passes, falling back to the cycle
    level when a sampled pass is off by more than T (relative; hwsim.auto)."""
    if fidelity.startswith("auto:"):
        from hwsim.auto import AutoUnit
        return AutoUnit(config, program, width, height, z_bits, subpixel_bits, tolerance=float(fidelity[5:]))
    if fidelity == "functional":
        cls = Unit
    elif fidelity == "layers":
        from hwsim.layers import LayersUnit as cls
    elif fidelity == "analytic":
        from hwsim.analytic import AnalyticUnit as cls
    elif fidelity == "cycle":
        from hwsim.pipeline import CycleUnit as cls
    elif fidelity == "rtl":
        from hwsim.rtl.unit import RtlUnit as cls
    else:
        raise ValueError(f"unknown fidelity {fidelity!r}; expected one of {', '.join(FIDELITIES + RESTRICTED_FIDELITIES)}")
    return cls(config, program, width, height, z_bits, subpixel_bits)


def fidelity_levels() -> dict:
    """hwsim/fidelity.toml: each level's image exactness and cycle error bound, cheapest first."""
    import tomllib
    from pathlib import Path
    with open(Path(__file__).resolve().parent / "fidelity.toml", "rb") as f:
        return tomllib.load(f)


def choose_fidelity(needs_timing: bool, unit_kind: str, tolerance: float) -> str:
    """`auto`: the cheapest level giving images; when timed, cycles within `tolerance` (relative).

    Timed, the stated bounds of hwsim/fidelity.toml can only rule a level out: the analytic level
    is used as "auto:<tolerance>" (checked against the cycle level on sampled passes, hwsim.auto)
    when its bound is within the tolerance, else the cycle level runs."""
    if not needs_timing:
        return next(iter(fidelity_levels()))
    bound = fidelity_levels()["analytic"]["cycles_error"].get(unit_kind)
    if bound is not None and bound <= tolerance:
        return f"auto:{tolerance!r}"
    return "cycle"
