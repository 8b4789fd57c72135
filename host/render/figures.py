"""Captioned figures with matplotlib (Agg, no pyplot): `dzsim render --figure` and `dzsim layers --figure`
(docs/transfer.md).

Each builder returns a `matplotlib.figure.Figure`, so tests can inspect it before
`host.render.output.save_figure` writes it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from host.errors import DzsimError
from host.render.output import DEFAULT_BACKGROUND, over_background, read_exr
from host.scene.transfer import transfer

# Units of the scalars dzsim names (SPEC §1); PLOT3D Q variables are nondimensional.
SCALAR_UNITS = {
    "density": "nondimensional", "x-momentum": "nondimensional", "y-momentum": "nondimensional",
    "z-momentum": "nondimensional", "energy": "nondimensional", "velocity_magnitude": "nondimensional",
    "pressure": "nondimensional", "x": "grid units", "y": "grid units", "z": "grid units",
}


def scalar_label(stats: dict) -> str:
    """'density (nondimensional)': the scene's scalar name, with its units where they are known."""
    grids = stats.get("scene", {}).get("grids") or [{}]
    name = grids[0].get("scalar") or "scalar"
    unit = SCALAR_UNITS.get(name, "nondimensional" if name[1:].isdigit() and name[0] == "q" else "")
    return f"{name} ({unit})" if unit else name


def caption(stats: dict, wall_time: bool = True) -> str:
    """One line: passes, faces, method and level, cycles if timed, wall time (unless `wall_time` is False)."""
    parts = []
    if "passes" in stats:
        parts.append(f"{stats['passes']} passes")
    parts.append(f"{stats.get('faces', 0):,} faces")
    parts.append(stats.get("method", "peel") + (f", {stats['fidelity']}" if "fidelity" in stats else ""))
    if "cycles" in stats:
        parts.append(f"{stats['cycles']:,} cycles")
    if wall_time:
        parts.append(f"{stats.get('wall_seconds', 0.0):.2f} s")
    return " · ".join(parts)


def _transfer_samples(points: np.ndarray, n: int = 256):
    """(t, rgb (n, 3), sigma (n,)) of the piecewise-linear transfer function, by the compositor's own kernel."""
    t = np.linspace(0.0, 1.0, n)
    vals = np.array([transfer(x, 0.0, 1.0, points) for x in t])
    return t, np.clip(vals[:, :3], 0.0, 1.0), vals[:, 3]


def _transfer_bar(fig, cax, stats: dict) -> None:
    """A horizontal colour bar of the transfer function over its range, with sigma drawn over it."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize
    tr = stats["scene"]["transfer"]
    lo, hi = tr["range"]
    t, rgb, sigma = _transfer_samples(np.asarray(tr["points"], np.float64))
    span = (lo, hi) if hi > lo else (lo, lo + 1.0)
    bar = fig.colorbar(ScalarMappable(Normalize(*span), ListedColormap(rgb)), cax=cax, orientation="horizontal")
    how = tr.get("range_from")
    bar.set_label(f"{scalar_label(stats)}; range [{lo:.4g}, {hi:.4g}]"
                  + (f" ({how})" if how and how != "scene" else "")
                  + (f"; colormap {tr['colormap']}" if tr.get("colormap") else ""), fontsize=8)
    bar.ax.tick_params(labelsize=7)
    sax = cax.twinx()
    x = span[0] + t * (span[1] - span[0])
    sax.plot(x, sigma, color="white", lw=2.2)
    sax.plot(x, sigma, color="black", lw=1.0)
    sax.set_ylim(0.0, max(float(sigma.max()), 1e-9) * 1.08)
    sax.set_xlim(*span)
    sax.set_ylabel("sigma", fontsize=7)
    sax.tick_params(labelsize=6)


def image_figure(image: np.ndarray, stats: dict, background=DEFAULT_BACKGROUND, title: str | None = None,
                 wall_time: bool = True):
    """The image over `background` (white for None), a colour bar of the transfer function with sigma drawn
    over it, and a caption line (`caption`)."""
    from matplotlib.figure import Figure
    h, w = image.shape[:2]
    volume = any(g.get("synthetic") != "triangle_soup" for g in stats["scene"].get("grids", []))
    fig = Figure(figsize=(5.0, 4.55 * h / w + (1.3 if volume else 0.7)), dpi=100, layout="constrained")
    grid = fig.add_gridspec(2 if volume else 1, 1, height_ratios=[5.0 * h / w, 0.35] if volume else [1.0])
    ax = fig.add_subplot(grid[0])
    shown = over_background(image, background if background is not None else (1.0, 1.0, 1.0))
    ax.imshow(np.clip(shown, 0.0, 1.0), interpolation="nearest")
    ax.set_axis_off()
    ax.set_title(title or Path(stats["scene"]["path"]).name, fontsize=10)
    if volume:                  # polygon-only scenes and the triangle soup have no transfer function to show
        _transfer_bar(fig, fig.add_subplot(grid[1]), stats)
    fig.text(0.5, 0.0, caption(stats, wall_time), ha="center", va="bottom", fontsize=8)
    fig.get_layout_engine().set(h_pad=0.12)
    return fig


# ---------------------------------------------------------------- layers (--layers DIR)

MAX_LAYER_PASSES = 100_000


def read_layers(folder) -> tuple[np.ndarray, np.ndarray]:
    """ids (P, H, W) uint32 and z (P, H, W) of `render --layers DIR`: pass_000.exr, ... in order."""
    d = Path(folder)
    if not d.is_dir():
        raise DzsimError(f"{d}: not a folder (expected one written by dzsim render --layers DIR)")
    files = sorted(d.glob("pass_*.exr"))
    if not files:
        raise DzsimError(f"{d}: no pass_NNN.exr files (expected a folder written by dzsim render --layers DIR)")
    if len(files) > MAX_LAYER_PASSES:
        raise DzsimError(f"{d}: {len(files)} pass files; at most {MAX_LAYER_PASSES} are read")
    expected = [f"pass_{k:03d}.exr" for k in range(len(files))]
    if [f.name for f in files] != expected:
        missing = sorted(set(expected) - {f.name for f in files})
        raise DzsimError(f"{d}: pass files should run pass_000.exr, pass_001.exr, ... without gaps"
                         + (f"; {missing[0]} is missing" if missing else ""))
    ids, zs = [], []
    for f in files:
        try:
            ch = read_exr(f)
        except Exception as e:             # noqa: BLE001 - OpenEXR raises plain exceptions for damaged files
            raise DzsimError(f"{f}: cannot read it as OpenEXR ({e})") from None
        if "id" not in ch or "z" not in ch:
            raise DzsimError(f"{f}: expected channels id and z (SPEC §6 layer dump), got {sorted(ch)}")
        if ids and ch["id"].shape != ids[0].shape:
            raise DzsimError(f"{f}: size {ch['id'].shape[::-1]} differs from pass_000.exr's {ids[0].shape[::-1]}")
        ids.append(np.asarray(ch["id"], np.uint32))
        zs.append(np.asarray(ch["z"], np.float32))
    return np.stack(ids), np.stack(zs)


def depth_complexity(ids: np.ndarray) -> np.ndarray:
    """Layers per pixel (H, W): the passes that wrote a face there.  Passes = 1 + its maximum (SPEC §5)."""
    return np.count_nonzero(ids, axis=0)


def layers_figure(ids: np.ndarray, z: np.ndarray, first: int = 8, title: str = "layers"):
    """A mosaic of the first `first` layers' depth images, the depth-complexity map and its histogram."""
    from matplotlib.figure import Figure
    passes = ids.shape[0]
    dc = depth_complexity(ids)
    shown = min(first, passes)
    cols = min(4, max(shown, 1))
    rows = -(-shown // cols)
    fig = Figure(figsize=(2.2 * cols + 0.6, 2.2 * rows + 3.6), dpi=100, layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=[2.2 * rows + 0.3, 3.3])
    axes = np.atleast_1d(top.subplots(rows, cols, squeeze=False)).ravel()
    im = None
    for k, ax in enumerate(axes):
        ax.set_axis_off()
        if k < shown:
            im = ax.imshow(np.ma.masked_where(ids[k] == 0, z[k]), cmap="viridis", vmin=0.0, vmax=1.0,
                           interpolation="nearest")
            ax.set_title(f"pass {k}: {np.count_nonzero(ids[k]):,} px", fontsize=8)
    if im is not None:
        top.colorbar(im, ax=axes.tolist(), shrink=0.8, label="normalized depth z")
    top.suptitle(f"{title}: the first {shown} of {passes} passes' depth images", fontsize=10)
    left, right = bottom.subplots(1, 2)
    m = left.imshow(dc, cmap="magma", interpolation="nearest", vmin=0)
    left.set_axis_off()
    most = int(dc.max())
    left.set_title(f"depth complexity: max {most}" + (f", passes = 1 + max = {passes}" if passes == most + 1 else
                                                      f", {passes} passes"), fontsize=8)
    bottom.colorbar(m, ax=left, label="layers per pixel")
    covered = dc[dc > 0]
    counts = np.bincount(dc.ravel(), minlength=int(dc.max()) + 1)
    right.bar(np.arange(1, len(counts)), counts[1:], width=1.0, color="tab:blue")
    right.set_xlabel("layers per pixel")
    right.set_ylabel("pixels")
    right.set_title(f"{covered.size:,} covered pixels, mean {covered.mean() if covered.size else 0:.1f} layers",
                    fontsize=8)
    return fig
