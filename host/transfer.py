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

from host.errors import DzsimError

COLORMAP_SAMPLES = 65
COLORMAP_TOLERANCE = 0.03   # max |colour - colormap(t)| over t (tested); matplotlib's own 256-entry tables step
                            # by up to 0.028 between neighbours (turbo), so finer sampling gains little
DEFAULT_OPACITY = ((0.0, 0.0), (1.0, 8.0))      # the sigma ramp of SPEC's default points
DEFAULT_PERCENTILES = (1.0, 99.0)
MAX_OPACITY_ROWS = 1024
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
