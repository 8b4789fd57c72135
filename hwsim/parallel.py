"""The cycle level with the frame's passes simulated in parallel (threads here, or Dask workers).

Pass k's timing depends only on its fragment stream and the memories at its start: z_buffer
cleared, item_buffer cleared, previous_z = what Z_buffer held after pass k - 1, and, from the
frame before it, whether the pass pays the bus (with `host.display_list` only pass 0 does).
The functional level gives that start state exactly, so `ParallelCycleUnit` draws the frame at
the functional level (the host's images and layers, pass after pass) and hands each pass to a
worker as (its index, a copy of its previous_z); the worker draws it at the cycle level with
`CycleUnit.draw_from`, whose bus rule is keyed on that index, and clears its own buffers.
When the host asks for the frame's timing, the workers' cycles and counters fill the frame's
PassResults in pass order; a pass whose fragments, writes or `modified` differ from the
functional level's is a bug and raises.

Cycles, counters and images are bit-identical to the sequential cycle level (`CycleUnit`):
the same kernel runs on the same inputs.  The triangles travel once per worker (a `PassFrame`; threads share the frame's
set-up triangles and spans instead);
at most `2 * workers` passes are in flight, so the start states held at a time stay bounded.
"""
from __future__ import annotations

import threading
import uuid
from dataclasses import dataclass, field

import numpy as np

from hwsim.base import PassResult, SpanUnit
from hwsim.pipeline import CycleUnit, check_clock_budget


@dataclass(frozen=True, eq=False)
class PassFrame:
    """What every pass of a frame shares: the unit's make-up and the resident triangles."""

    config: object
    program: object
    width: int
    height: int
    z_bits: object
    subpixel_bits: int
    triangles: np.ndarray                  # hwsim.setup.TRIANGLE_DTYPE
    resident: object = None                # the frame's unit, for workers sharing its memory (threads)
    key: str = field(default_factory=lambda: uuid.uuid4().hex)


_local = threading.local()


def cycle_pass(frame: PassFrame, index: int, previous_z: np.ndarray) -> PassResult:
    """Pass `index` of `frame` at the cycle level, drawn from `previous_z`.  Each worker thread keeps
    one CycleUnit with the frame's triangles loaded (the latest frame only)."""
    held = getattr(_local, "unit", None)
    if held is None or held[0] != frame.key:
        unit = CycleUnit(frame.config, frame.program, frame.width, frame.height, frame.z_bits, frame.subpixel_bits)
        if frame.resident is not None:
            unit.share_faces(frame.resident)
        else:
            unit.load_faces(frame.triangles)
        _local.unit = held = (frame.key, unit)
    return held[1].draw_from(index, previous_z)


class ParallelCycleUnit(SpanUnit):
    """The cycle level's figures with passes simulated by `pool` (module docstring).

    `pool` has `share(frame)` (a handle the workers resolve to the frame), `submit(fn, *args)`
    (a future with `.result()`), `workers` (how many run at once), `shares_memory` (True: the
    workers are threads of this process and take this unit's triangles and spans, set up once)
    and `close()`."""

    fidelity = "cycle"
    on_collect = None           # progress: called with (passes simulated, passes drawn) while timing_summary waits

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16, pool=None):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        if pool is None:
            raise ValueError("ParallelCycleUnit needs a pool")
        self.pool = pool
        self._args = (config, program, width, height, z_bits, subpixel_bits)
        self._frame = None
        self._pending: dict = {}
        self._done: dict = {}

    def load_faces(self, triangles: np.ndarray) -> None:
        super().load_faces(triangles)
        shared = self if self.pool.shares_memory else None
        if shared is not None:
            self._frame_spans()                # kept for the frame when it fits the fragment cache limit
        self._frame = self.pool.share(PassFrame(*self._args, triangles, shared))
        self._pending, self._done = {}, {}

    def _draw(self, index: int) -> PassResult:
        while len(self._pending) >= 2 * self.pool.workers:
            self._collect(min(self._pending))
        bus_pass = index == 0 or not bool(self.config.get("host.display_list"))
        check_clock_budget(self.config, self.timing, bus_pass, self.tris.count)    # as CycleUnit, before any work
        self._pending[index] = self.pool.submit(cycle_pass, self._frame, index, self.previous_z.copy())
        return super()._draw(index)

    def _collect(self, index: int) -> None:
        self._done[index] = self._pending.pop(index).result()

    def timing_summary(self) -> dict:
        for k in sorted(self._pending):
            self._collect(k)
            if self.on_collect is not None:
                self.on_collect(len(self._done), len(self.passes))
        for p in self.passes:
            r = self._done.get(p.index)
            if r is None:
                raise RuntimeError(f"parallel cycle level: pass {p.index} was not simulated (a bug)")
            if (r.fragments, r.z_writes, r.id_writes, r.modified) != (p.fragments, p.z_writes, p.id_writes, p.modified):
                raise RuntimeError(f"parallel cycle level: pass {p.index} differs between the functional and cycle "
                                   f"levels (a bug)")
            p.cycles, p.counters = r.cycles, r.counters
        return super().timing_summary()
