"""`--fidelity auto` for timed runs: the analytic level, checked against the cycle level on sampled passes.

The frame is drawn at the analytic level.  When the host asks for the frame's timing
(`timing_summary`, after the last pass), the cycle level draws the sampled passes (the first,
the middle and the last) from the same previous_Z, each pass's relative error of cycles is
measured, and
  - when every sampled error is within `tolerance` and the analytic level stayed in range on
    every pass, the analytic cycles stand;
  - otherwise the cycle level draws the whole frame and its cycles and counters replace the
    analytic ones in the frame's PassResults (the images are the same at both levels, bit for bit).
A frame of at most three passes is sampled whole, so the cycle level's figures are used.
`timing_summary()["auto"]` says which level's cycles were reported and why, with the sampled
passes and their errors; `timing_summary()["fidelity"]` is that level.
"""
from __future__ import annotations

import numpy as np

from hwsim.analytic import AnalyticUnit
from hwsim.base import Unit, register
from hwsim.pipeline import CycleUnit
from hwsim.timing import summarize


@register("auto")
class AutoUnit(AnalyticUnit):
    """The analytic level with a sampled check against the cycle level (module docstring)."""

    fidelity = "auto"

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16, tolerance=0.05):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        if not tolerance >= 0:
            raise ValueError(f"auto tolerance {tolerance!r}: expected a relative error >= 0")
        self.tolerance = float(tolerance)
        self._args = (config, program, width, height, z_bits, subpixel_bits)
        self._triangles = None
        self._summary = None

    def load_faces(self, triangles: np.ndarray) -> None:
        super().load_faces(triangles)
        self._triangles = triangles
        self._summary = None

    def start_pass(self):
        self._summary = None
        return super().start_pass()

    def samples(self) -> list[int]:
        """The passes the cycle level checks: first, middle, last."""
        n = len(self.passes)
        return sorted({0, n // 2, n - 1}) if n else []

    def _sampled_cycles(self, picks: list[int]) -> dict:
        """{pass: the cycle level's PassResult of that pass, drawn from the peel's previous_Z}."""
        exact = CycleUnit(*self._args)
        exact.load_faces(self._triangles)
        replay = Unit(*self._args)                 # the peel's memories pass after pass (functional)
        replay.load_faces(self._triangles)
        out = {}
        for k in range(picks[-1] + 1):
            if k in picks:
                out[k] = exact.draw_from(k, replay.previous_z if k == 0 else replay.z_buffer)
                ana = self.passes[k]
                if ((out[k].fragments, out[k].z_writes, out[k].id_writes)
                        != (ana.fragments, ana.z_writes, ana.id_writes)):
                    raise RuntimeError(f"auto: pass {k} differs between the analytic and cycle levels (a bug)")
            if k < picks[-1]:
                replay.start_pass()
        return out

    def timing_summary(self) -> dict:
        if self._summary is not None or not self.passes:
            return self._summary or super().timing_summary()
        picks = self.samples()
        exact = self._sampled_cycles(picks)
        errors = [(self.passes[k].cycles - exact[k].cycles) / max(exact[k].cycles, 1) for k in picks]
        worst = max(abs(e) for e in errors)
        record = {"tolerance": self.tolerance, "sampled_passes": picks,
                  "sampled_cycles": [exact[k].cycles for k in picks],
                  "analytic_cycles": [self.passes[k].cycles for k in picks],
                  "sampled_error": errors, "max_sampled_error": worst,
                  "analytic_in_range": not self.out_of_range}
        if len(picks) == len(self.passes):
            level, why = "cycle", "every pass was sampled: the cycle level's cycles"
            self._replace({k: exact[k] for k in picks})
        elif self.out_of_range:
            level, why = "cycle", f"the analytic level is out of range ({self.out_of_range[0]})"
            self._replace(self._cycle_frame())
        elif worst > self.tolerance:
            level, why = "cycle", f"sampled error {worst:.2%} exceeds the tolerance {self.tolerance:.2%}"
            self._replace(self._cycle_frame())
        else:
            level, why = "analytic", f"sampled error {worst:.2%} within the tolerance {self.tolerance:.2%}"
        record["level"], record["reason"] = level, why
        if level == "cycle":
            summary = summarize(self.timing, self.passes, self.config)
        else:
            summary = super().timing_summary()
        summary["fidelity"] = level
        summary["auto"] = record
        self._summary = summary
        return summary

    def _cycle_frame(self) -> dict:
        """Every pass of the frame at the cycle level."""
        exact = CycleUnit(*self._args)
        exact.load_faces(self._triangles)
        return {k: exact.start_pass() for k in range(len(self.passes))}

    def _replace(self, exact: dict) -> None:
        """Put the cycle level's cycles and counters into the frame's PassResults (the host holds them)."""
        for k, r in exact.items():
            self.passes[k].cycles = r.cycles
            self.passes[k].counters = r.counters
