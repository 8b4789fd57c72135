"""The unit as the host driver sees it (`Unit`: load faces, start a pass, read back), and the registry of
its fidelity levels.

`Unit` is the functional level: the frame memories, the program's truth table and the resident
triangles, each pass replayed from the frame's fragment stream.  `SpanUnit` is the base of the
timed levels (the config's `Timing` and the frame's spans).  Each level's module registers its
class under its name (`register`); `hwsim.unit.make_unit` looks the name up in `LEVELS`, so no
level imports the factory.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hwsim.config import HardwareConfig
from hwsim.functional import FRAGMENT_CACHE_LIMIT, by_rows, draw_pass, rasterize, replay_pass
from hwsim.memory import encode_rgb
from hwsim.setup import Setup, setup_triangles
from hwsim.span_generator import frame_spans, span_counts
from hwsim.timing import derive_timing, summarize
from hwsim.zunit import DepthFormat
from microcode.assembler import Program
from microcode.execute import truth_table

LEVELS: dict[str, type] = {}        # fidelity name -> Unit subclass (filled by `register`)


def register(name: str):
    """Class decorator: the level `name` is this Unit subclass."""
    def add(cls):
        LEVELS[name] = cls
        return cls
    return add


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
    sorts = False       # True: every layer comes from one per-pixel sort (layer_lists, pass_results), not previous_Z
    fragment_cache_limit = FRAGMENT_CACHE_LIMIT    # fragments; 0 = rasterize every pass
    # check(what, bytes) before a frame-sized allocation (the layers level's lists): raises a one-line error when
    # `bytes` are over the caller's memory budget (the host sets it: host.budget); None checks nothing.
    memory_check = None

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
                depth = depth.astype(self.depth.exact_dtype, copy=False)     # fewer bytes a pass, same values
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


register("functional")(Unit)


class SpanUnit(Unit):
    """Base of the timed levels (cycle, analytic): the config's Timing and the frame's spans."""

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        self.timing = derive_timing(config, program, z_bits)
        self._spans = None

    def load_faces(self, triangles: np.ndarray) -> None:
        super().load_faces(triangles)
        self._spans = None

    def timing_summary(self) -> dict:
        return summarize(self.timing, self.passes, self.config)

    def share_faces(self, other: "SpanUnit") -> None:
        """`load_faces` by taking `other`'s resident triangles and spans (read only, never written) instead
        of setting them up again: threads simulating passes of one frame (hwsim.parallel)."""
        self.tris, self._spans, self._stream, self.passes = other.tris, other._spans, None, []

    def _frame_spans(self):
        """`frame_spans` of the resident triangles, kept for the frame when its fragments fit the
        fragment cache limit (it is the same every pass), else computed again each pass."""
        if self._spans is not None:
            return self._spans
        t = self.tris
        spans = frame_spans(t.X, t.Y, t.Z, t.area2, t.bias, self.one, self.width, self.height, self.depth.scale)
        if spans[4].shape[0] <= self.fragment_cache_limit:
            self._spans = spans
        return spans
