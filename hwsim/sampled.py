"""`--fidelity sampled[:E]`: the cycle level on a sample of the frame's passes, the rest estimated from exact counts.

The frame is drawn at an untimed exact level: the layers level for the double-Z programs (one sort;
any pass's start memories come from the sorted lists), else the functional peel.  Those give
every pass's fragments, triangles and writes exactly (z_writes: the pixels written at the layers
level, the peel's writes at the functional level).  When the host asks for the frame's timing
(`timing_summary`, after the last pass), the cycle level steps a sample of the passes, each from
its exact start memories (previous_Z = the Z_buffer the pass before left), and the rest is
estimated (in the spirit of SMARTS, Wunderlich et al. 2003, and SimPoint):

  sample     the first and last pass and passes evenly spaced between them (strata of equal
             pass-index width, `INITIAL_PASSES` in all); with `host.display_list` pass 0 pays
             the bus and the others do not, so it is a stratum of its own and the model starts
             at pass 1
  model      a pass that was not stepped is predicted from the two stepped passes around it in
             pass order, linearly in its z_writes (piecewise linear in writes; linearly in the
             pass index where the two have equal writes); the estimate of any per-pass quantity
             is the stepped passes' values plus these predictions, so it is a weighted sum of
             the stepped passes' values (`weights`)
  interval   each interior stepped pass is predicted from its neighbours as if it were not
             stepped (leave-one-out, across a gap twice as wide as the ones predicted); a gap's
             error variance per pass is the mean square of the leave-one-out errors at its two
             ends, or of all of them where that is larger, and at least the square of
             `fragment_latency_cycles` (the hold of one writing fragment: a difference the counts
             do not see); the errors of a gap's passes are taken as fully correlated, gaps as
             independent; the 95 % interval uses Student's t with one degree of freedom fewer
             than the leave-one-out errors
  sequential while the interval's half-width is over E of the estimate, the gaps holding the
             largest error variance (half of the total) are split at their middle pass and
             those passes stepped; when every pass is stepped the cycles are exact and the
             record says so

Tested in tests/test_sampled.py: on the example scenes and generated workload x preset x knob cases the
cycle level's cycles lie inside the interval in at least 95 % of cases and the error is at most 2 %.
The sampled passes of a round go to the pool's workers at once (`pool`, as hwsim.parallel; the
host opens it for `--jobs` / `--scheduler`).  Images, layers and the per-pass counts are the base
level's, bit-identical to the other levels.
"""
from __future__ import annotations

import math

import numpy as np

from hwsim.base import SpanUnit, Unit, register
from hwsim.layers import LayersUnit, _fill_layer, supports
from hwsim.parallel import PassFrame, cycle_pass
from hwsim.pipeline import CycleUnit, check_clock_budget
from hwsim.timing import summarize
from microcode.errors import UserError

DEFAULT_TARGET = 0.01       # relative half-width of the 95 % interval asked for by `sampled`
INITIAL_PASSES = 6          # stepped in the first round (when the frame has more)
MODEL = ("piecewise linear in each pass's z_writes between the stepped passes around it; 95 % interval from "
         "leave-one-out errors of the stepped passes (Student's t), each gap's errors fully correlated")

# Two-sided 95 % quantiles of Student's t for 1..5 degrees of freedom; above, the Cornish-Fisher series.
_T975 = (12.706204736174707, 4.302652729749464, 3.182446305284263, 2.7764451051977987, 2.570581835636314)


def t975(df: int) -> float:
    """The 0.975 quantile of Student's t with `df` >= 1 degrees of freedom (within 1e-4 above 5)."""
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959963984540054
    return (z + (z ** 3 + z) / (4 * df) + (5 * z ** 5 + 16 * z ** 3 + 3 * z) / (96 * df ** 2)
            + (3 * z ** 7 + 19 * z ** 5 + 17 * z ** 3 - 15 * z) / (384 * df ** 3)
            + (79 * z ** 9 + 776 * z ** 7 + 1482 * z ** 5 - 1920 * z ** 3 - 945 * z) / (92160 * df ** 4))


def parse_target(text: str) -> float:
    """E of `sampled:E`: a relative half-width in (0, 1); a one-line UserError naming the value otherwise."""
    try:
        e = float(text)
    except ValueError:
        e = math.nan
    if not 0 < e < 1:
        raise UserError(f"fidelity 'sampled:{text}': expected a relative error E with 0 < E < 1, such as sampled:0.02")
    return e


def _around(stepped: np.ndarray, x: np.ndarray, ks: np.ndarray):
    """For passes `ks` (none stepped, each between two stepped ones): the stepped passes a < k < b around each
    and the weight w of b in the prediction (1 - w) y_a + w y_b, linear in x (in the pass index where x_a == x_b)."""
    pos = np.searchsorted(stepped, ks)
    a, b = stepped[pos - 1], stepped[pos]
    dx = x[b] - x[a]
    w = np.where(dx != 0, (x[ks] - x[a]) / np.where(dx != 0, dx, 1.0), (ks - a) / (b - a))
    return a, b, np.clip(w, 0.0, 1.0)


def weights(stepped: np.ndarray, x: np.ndarray, first: int) -> np.ndarray:
    """Weight of each stepped pass (sorted; includes `first` and the last pass) in the estimate of a per-pass
    total over passes first..last: its own value plus its share of the predictions of the passes around it."""
    n = x.shape[0]
    w = np.ones(stepped.shape[0])
    ks = np.setdiff1d(np.arange(first, n), stepped)
    if ks.size:
        a, b, wb = _around(stepped, x, ks)
        np.add.at(w, np.searchsorted(stepped, a), 1.0 - wb)
        np.add.at(w, np.searchsorted(stepped, b), wb)
    return w


def interval(stepped: np.ndarray, y: np.ndarray, x: np.ndarray, floor: float):
    """(half-width of the 95 % interval of the total of y over the passes from stepped[0] to stepped[-1], {gap
    (a, b): its error variance}) from the stepped passes' y (`y` indexed by pass; only stepped entries are read).
    `floor`: the smallest error (standard deviation) a predicted pass is taken to have."""
    inner = stepped[1:-1]
    loo = {}
    for i, j in enumerate(inner, start=1):
        rest = np.concatenate([stepped[:i], stepped[i + 1:]])
        a, b, wb = _around(rest, x, np.array([j]))
        loo[int(j)] = float(y[j] - ((1.0 - wb[0]) * y[a[0]] + wb[0] * y[b[0]]))
    pooled = float(np.mean([d * d for d in loo.values()])) if loo else 0.0
    gaps = {}
    for a, b in zip(stepped[:-1], stepped[1:]):
        m = int(b - a - 1)
        if m:
            ends = [loo[int(j)] ** 2 for j in (a, b) if int(j) in loo]
            gaps[int(a), int(b)] = m * m * max(float(np.mean(ends)) if ends else pooled, pooled, floor * floor)
    if not gaps:
        return 0.0, gaps
    return t975(max(1, len(loo) - 1)) * math.sqrt(sum(gaps.values())), gaps


class SampledUnit(SpanUnit):
    """The sampled level on the functional peel (module docstring).  `target`: E, the relative half-width of
    the 95 % interval to reach; `pool`: where the sampled passes run (None: here, one after another)."""

    fidelity = "sampled"
    base = "functional"
    pool = None
    on_collect = None           # progress: called with (passes stepped, passes) after each round

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16, target=DEFAULT_TARGET):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)
        self.target = target
        self._args = (config, program, width, height, z_bits, subpixel_bits)
        self._frame = None

    def load_faces(self, triangles: np.ndarray) -> None:
        super().load_faces(triangles)
        self._triangles = triangles
        self._summary = None
        self._frame = None

    def start_pass(self):
        self._summary = None
        return super().start_pass()

    def unsorted(self) -> "SampledUnit":
        """This level on the functional peel (which takes a host-written previous_Z before the first pass)."""
        u = SampledUnit(*self._args, target=self.target)
        u.pool, u.on_collect = self.pool, self.on_collect
        return u

    # -- start memories of sampled passes ---------------------------------------------------------------
    def _starts(self, picks: list[int]):
        """(pass, previous_Z at its start) for each pass in `picks` (sorted), from a functional replay."""
        replay = Unit(*self._args)
        replay.load_faces(self._triangles)
        replay.previous_z[...] = self._first_previous_z
        for k in range(picks[-1] + 1):
            if k in picks:
                yield k, (replay.previous_z if k == 0 else replay.z_buffer).copy()
            if k < picks[-1]:
                replay.start_pass()

    def _draw(self, index: int):
        if index == 0:
            self._first_previous_z = self.previous_z.copy()      # the host may have written it (transparency)
        return super()._draw(index)

    # -- stepping ----------------------------------------------------------------------------------------
    def _step(self, picks: list[int]) -> dict:
        """{pass: the cycle level's PassResult}, each drawn from its start memories, on the pool when there is one."""
        bus_pass = not bool(self.config.get("host.display_list"))
        for k in picks:
            check_clock_budget(self.config, self.timing, bus_pass or k == 0, self.tris.count)
        out = {}
        if self.pool is not None:
            if self._frame is None:
                shared = self if self.pool.shares_memory else None
                if shared is not None:
                    self._frame_spans()                # kept for the frame when it fits the fragment cache limit
                self._frame = self.pool.share(PassFrame(*self._args, self._triangles, shared))
            futures = {k: self.pool.submit(cycle_pass, self._frame, k, pz) for k, pz in self._starts(picks)}
            out = {k: f.result() for k, f in futures.items()}
        else:
            unit = CycleUnit(*self._args)
            unit.share_faces(self)
            for k, pz in self._starts(picks):
                out[k] = unit.draw_from(k, pz)
        for k, r in out.items():
            p = self.passes[k]
            if (r.fragments, r.modified) != (p.fragments, p.modified) or \
                    (self.base == "functional" and (r.z_writes, r.id_writes) != (p.z_writes, p.id_writes)):
                raise RuntimeError(f"sampled: pass {k} differs between the {self.base} and cycle levels (a bug)")
        return out

    def timing_summary(self) -> dict:
        if self._summary is not None or not self.passes:
            return self._summary or super().timing_summary()
        n = len(self.passes)
        first = 1 if bool(self.config.get("host.display_list")) and n > 1 else 0
        x = np.array([p.z_writes for p in self.passes], np.float64)
        y = np.zeros(n)
        picks = sorted({0, *np.linspace(first, n - 1, min(n - first, INITIAL_PASSES)).round().astype(int).tolist()})
        done: dict = {}
        rounds = 0
        while True:
            rounds += 1
            new = [k for k in picks if k not in done]
            for k, r in self._step(new).items():
                done[k] = r
                y[k] = r.cycles
            if self.on_collect is not None:
                self.on_collect(len(done), n)
            stepped = np.array(sorted(k for k in done if k >= first))
            w = weights(stepped, x, first)
            estimate = float(y[:first].sum() + w @ y[stepped])
            half, gaps = interval(stepped, y, x, self.timing.fragment_latency)
            if len(done) == n or half <= self.target * estimate:
                break
            order = sorted(gaps, key=gaps.get, reverse=True)
            total, acc, picks = sum(gaps.values()), 0.0, []
            for a, b in order:
                picks.append((a + b) // 2)
                acc += gaps[a, b]
                if acc >= total / 2:
                    break
            picks.sort()
        self._summary = self._frame_summary(done, stepped, w, first, estimate, half, rounds)
        return self._summary

    def _frame_summary(self, done: dict, stepped, w, first: int, estimate: float, half: float, rounds: int) -> dict:
        """The timing summary with `cycles` the estimate and every counter estimated by the same weights; the
        stepped passes' cycles and counters in their PassResults, the others' None and {}."""
        for p in self.passes:
            r = done.get(p.index)
            p.cycles, p.counters = (r.cycles, r.counters) if r is not None else (None, {})
        names = set().union(*(r.counters for r in done.values()))
        counters = {}
        for name in names:
            total = sum(done[k].counters.get(name, 0) for k in range(first))
            total += float(w @ np.array([done[k].counters.get(name, 0) for k in stepped], np.float64))
            counters[name] = int(round(total))
        cycles = int(round(estimate))
        counters["pass.cycles"] = cycles
        summary = summarize(self.timing, self.passes, self.config, cycles=cycles, counters=counters)
        exact = len(done) == len(self.passes)
        summary["sampled"] = {
            "target": self.target, "ci95": [int(math.floor(estimate - half)), int(math.ceil(estimate + half))],
            "half_width": half, "passes": len(self.passes), "passes_sampled": len(done),
            "stepped": sorted(done), "rounds": rounds, "exact": exact, "base": self.base,
            "model": "every pass stepped: the cycle level's cycles" if exact else MODEL}
        return summary


class SampledLayersUnit(LayersUnit, SampledUnit):
    """The sampled level on the layers level: images from one sort, a pass's start memories from the lists."""

    fidelity = "sampled"
    base = "layers"

    def __init__(self, config, program, width, height, z_bits, subpixel_bits=16, target=DEFAULT_TARGET):
        super().__init__(config, program, width, height, z_bits, subpixel_bits)     # LayersUnit, then SampledUnit
        self.target = target

    def pass_results(self):
        self.passes = super().pass_results()
        return self.passes

    def _starts(self, picks: list[int]):
        start_z, clear_z = self.depth.start_values(self.program.order)
        z = np.empty(self.width * self.height)
        ids = np.empty(z.shape[0], np.uint32)
        for k in picks:
            z.fill(start_z if k == 0 else clear_z)
            if k:
                _fill_layer(k - 1, self._start, self._layers, self._depth, self._face, z, ids)
            yield k, z.reshape(self.height, self.width).copy()


@register("sampled")
def sampled_unit(config, program, width, height, z_bits, subpixel_bits=16, target=DEFAULT_TARGET) -> SampledUnit:
    """The sampled level on the cheapest exact base for `program`: layers for the double-Z function, else functional."""
    return (SampledLayersUnit if supports(program) else SampledUnit)(config, program, width, height, z_bits,
                                                                     subpixel_bits, target)
