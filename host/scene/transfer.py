"""Transfer functions (SPEC §1 [transfer]; the extensions in docs/transfer.md): the colormap form and
data ranges.

A `colormap` with its `opacity` table expands to SPEC's points form (COLORMAP_SAMPLES fixed t
values and every opacity t), so the compositor and the ray caster see only points.  The colour is
within COLORMAP_TOLERANCE of the colormap for EXAMPLE_COLORMAPS (tested); a qualitative map such
as "tab10" is smoothed between its samples.  Beyond the opacity table's ends sigma is its first
and last sigma, like the points form.
"""
from __future__ import annotations

import difflib
import math

import numpy as np
from numba import njit

from host.errors import DzsimError
from host.scene.values import short, unknown

COLORMAP_SAMPLES = 65
COLORMAP_TOLERANCE = 0.03   # max |colour - colormap(t)| over t (tested); matplotlib's own 256-entry tables step
                            # by up to 0.028 between neighbours (turbo), so finer sampling gains little
DEFAULT_OPACITY = ((0.0, 0.0), (1.0, 8.0))      # the sigma ramp of SPEC's default points
DEFAULT_PERCENTILES = (1.0, 99.0)
MAX_OPACITY_ROWS = 1024
DEFAULT_POINTS = ((0.0, 0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 0.8, 0.6, 8.0))
# Limits, checked when a [transfer] table is parsed.
MAX_SCALAR = 1e150                  # |transfer range| (hi - lo stays finite)
MAX_COLOUR = 1e4                    # transfer r, g, b (HDR allowed, an EXR half holds 65504)
MAX_SIGMA = 1e6                     # transfer sigma (extinction per bounding-box diagonal)
MAX_TRANSFER_POINTS = 1 << 16

EXAMPLE_COLORMAPS = ("viridis", "cividis", "plasma", "inferno", "magma", "coolwarm", "turbo")


def finite_number(x) -> bool:
    """A TOML int or float (not a boolean) that is finite."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def colormap(name, where: str):
    """matplotlib's registered colormap `name`; an unknown name is an error listing valid ones."""
    from matplotlib import colormaps
    if not isinstance(name, str):
        raise DzsimError(f"{where}: colormap = {name!r} should be a string naming a matplotlib colormap")
    if name not in colormaps:
        close = difflib.get_close_matches(name, list(colormaps), n=3)
        hint = f"did you mean {', '.join(map(repr, close))}? " if close else ""
        raise DzsimError(f"{where}: colormap = {name!r} is not a matplotlib colormap; {hint}for example "
                         f"{', '.join(EXAMPLE_COLORMAPS)} (matplotlib.colormaps lists them all)")
    return colormaps[name]


def check_opacity(table, where: str) -> tuple[tuple[float, float], ...]:
    """An opacity table [[t, sigma], ...]: t in [0, 1], never falling; sigma finite and >= 0."""
    if not (isinstance(table, list) and table and all(isinstance(r, list) and len(r) == 2 for r in table)):
        raise DzsimError(f"{where}: opacity = {table!r} should be a list of [t, sigma] pairs")
    if len(table) > MAX_OPACITY_ROWS:
        raise DzsimError(f"{where}: opacity has {len(table)} rows; at most {MAX_OPACITY_ROWS}")
    for row in table:
        if not all(finite_number(x) for x in row):
            raise DzsimError(f"{where}: opacity row {row!r} should be 2 finite numbers [t, sigma]")
    rows = tuple((float(t), float(s)) for t, s in table)
    ts = [t for t, _ in rows]
    if any(not 0.0 <= t <= 1.0 for t in ts):
        raise DzsimError(f"{where}: opacity t values should lie in [0, 1], got {ts}")
    if any(b < a for a, b in zip(ts, ts[1:])):
        raise DzsimError(f"{where}: opacity t values should not decrease, got {ts}")
    if any(s < 0 for _, s in rows):
        raise DzsimError(f"{where}: opacity sigma values should be >= 0, got {[s for _, s in rows]}")
    return rows


def expand_colormap(name: str, opacity=DEFAULT_OPACITY, where: str = "[transfer]") -> tuple[tuple[float, ...], ...]:
    """The points form (rows t, r, g, b, sigma) of a colormap and an opacity table (module docstring)."""
    cmap = colormap(name, where)
    opacity = check_opacity([list(r) for r in opacity], where)
    grid = np.linspace(0.0, 1.0, COLORMAP_SAMPLES)
    rgb = np.asarray(cmap(grid), np.float64)[:, :3]
    op_t = np.array([t for t, _ in opacity])
    op_s = np.array([s for _, s in opacity])
    knots = {t for t, _ in opacity}
    rows = [(float(t), None) for t in grid if float(t) not in knots] + [(t, s) for t, s in opacity]
    rows.sort(key=lambda r: r[0])           # stable: a step's two opacity rows keep their order
    out = []
    for t, sigma in rows:
        colour = [float(np.interp(t, grid, rgb[:, c])) for c in range(3)]
        out.append((t, *colour, float(np.interp(t, op_t, op_s)) if sigma is None else sigma))
    return tuple(out)


def data_range(scene, scalar: np.ndarray) -> tuple[float, float, str]:
    """(lo, hi, how) for a scene's transfer function over the node values `scalar`."""
    if scene.transfer_range is not None:
        return scene.transfer_range[0], scene.transfer_range[1], "scene"
    if scalar.size == 0:
        return 0.0, 1.0, "default"
    if scene.transfer_percentiles is not None:
        p_lo, p_hi = scene.transfer_percentiles
        lo, hi = np.percentile(scalar, [p_lo, p_hi])
        return float(lo), float(hi), f"percentile {p_lo:g}-{p_hi:g}"
    return float(scalar.min()), float(scalar.max()), "minmax"


def parse_transfer(tr: dict, w: str):
    """[transfer] -> (range or None, percentiles or None, points, colormap name or None); the colormap form
    expanded here."""
    if not isinstance(tr, dict):
        raise DzsimError(f"{w}: should be a table")
    unknown(tr, {"range", "percentiles", "points", "colormap", "opacity"}, w)
    rng = percentiles = None
    r = tr.get("range", "minmax")
    if r == "percentile":
        percentiles = DEFAULT_PERCENTILES
        if "percentiles" in tr:
            p = tr["percentiles"]
            if (not isinstance(p, list) or len(p) != 2 or not all(finite_number(x) for x in p)
                    or not 0 <= p[0] < p[1] <= 100):
                raise DzsimError(f"{w}: percentiles = {p!r} should be [low, high] with 0 <= low < high <= 100")
            percentiles = (float(p[0]), float(p[1]))
    elif "percentiles" in tr:
        raise DzsimError(f"{w}: percentiles is for range = \"percentile\"")
    elif r != "minmax":
        if (not isinstance(r, list) or len(r) != 2 or not all(finite_number(x) and abs(x) <= MAX_SCALAR for x in r)
                or r[1] < r[0]):
            raise DzsimError(f"{w}: range = {short(r)} should be [lo, hi] with lo <= hi, both finite and at most "
                             f"{MAX_SCALAR:g} in magnitude, \"minmax\" or \"percentile\"")
        rng = (float(r[0]), float(r[1]))
    if "colormap" in tr:
        if "points" in tr:
            raise DzsimError(f"{w}: give points or colormap (with opacity), not both")
        points = expand_colormap(tr["colormap"], tr.get("opacity", [list(x) for x in DEFAULT_OPACITY]), w)
        check_points_bounds(points, w)
        return rng, percentiles, points, tr["colormap"]
    if "opacity" in tr:
        raise DzsimError(f"{w}: opacity goes with colormap = \"NAME\"; the points form has sigma as its 5th column")
    points = DEFAULT_POINTS
    if "points" in tr:
        p = tr["points"]
        ok = isinstance(p, list) and len(p) >= 1 and all(
            isinstance(row, list) and len(row) == 5 and all(finite_number(x) for x in row) for row in p)
        if not ok:
            raise DzsimError(f"{w}: points should be a list of [t, r, g, b, sigma] rows of 5 finite numbers")
        if len(p) > MAX_TRANSFER_POINTS:
            raise DzsimError(f"{w}: points has {len(p):,} rows; at most {MAX_TRANSFER_POINTS:,}")
        points = tuple(tuple(float(x) for x in row) for row in p)
        ts = [row[0] for row in points]
        if any(b < a for a, b in zip(ts, ts[1:])) or ts[0] < 0 or ts[-1] > 1:
            raise DzsimError(f"{w}: points' t values should rise from 0 to 1, got {ts}")
        check_points_bounds(points, w)
    return rng, percentiles, points, None


def check_points_bounds(points, w: str) -> None:
    """Colours in [0, MAX_COLOUR], sigma in [0, MAX_SIGMA]: an image stays finite."""
    for row in points:
        if not all(0.0 <= c <= MAX_COLOUR for c in row[1:4]):
            raise DzsimError(f"{w}: points row {list(row)}: r, g, b should be between 0 and {MAX_COLOUR:g}")
        if not 0.0 <= row[4] <= MAX_SIGMA:
            raise DzsimError(f"{w}: points row {list(row)}: sigma (5th column) should be between 0 and {MAX_SIGMA:g}")


@njit(cache=True, inline="always")
def transfer(s, lo, hi, points):
    """Piecewise-linear transfer function: s -> (r, g, b, sigma); points (P, 5) rows t, r, g, b, sigma."""
    t = 0.0 if hi == lo else min(max((s - lo) / (hi - lo), 0.0), 1.0)
    n = points.shape[0]
    if t <= points[0, 0]:
        return points[0, 1], points[0, 2], points[0, 3], points[0, 4]
    for k in range(1, n):
        if t <= points[k, 0]:
            t0, t1 = points[k - 1, 0], points[k, 0]
            w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            return (points[k - 1, 1] + w * (points[k, 1] - points[k - 1, 1]),
                    points[k - 1, 2] + w * (points[k, 2] - points[k - 1, 2]),
                    points[k - 1, 3] + w * (points[k, 3] - points[k - 1, 3]),
                    points[k - 1, 4] + w * (points[k, 4] - points[k - 1, 4]))
    return points[n - 1, 1], points[n - 1, 2], points[n - 1, 3], points[n - 1, 4]
