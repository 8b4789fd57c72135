"""dzsim's Python API, for notebooks and scripts: `from host import api` (docs/api.md).

Thin wrappers over what the `dzsim` command runs, taking and returning plain data: a scene (a
path, a dict of TOML tables or a `Scene`), hardware as a preset name or TOML path plus a dict of
overrides, images as numpy arrays, stats as dicts.  Every mistake raises the project's
`UserError` (`DzsimError`, `ConfigError`), never SystemExit, and nothing is written but what a
function names.
"""
from __future__ import annotations

import csv
import os
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from host.errors import DzsimError
from host.render.driver import load, resolve_config
from host.render.output import DEFAULT_BACKGROUND, parse_background, preview_pixels
from host.render.passes import check_jobs
from host.render.run import run_scene
from host.scene.scene import Scene, load_scene as _load_scene_file, parse_camera, parse_scene
from host.studies.sweep import read_journal, run_sweep, toml_document, toml_value
from hwsim.config import ConfigError, HardwareConfig, load_config, presets as _presets
from hwsim.unit import FIDELITIES, RESTRICTED_FIDELITIES
from microcode.errors import UserError

__all__ = ["load_scene", "render", "SceneRenderer", "simulate", "sweep", "hardware", "presets", "preview",
           "UserError", "DzsimError", "ConfigError", "RENDER_FIDELITIES", "SIMULATE_FIDELITIES"]

RENDER_FIDELITIES = ("exact", *FIDELITIES, *RESTRICTED_FIDELITIES, "auto", "sampled")  # `dzsim render --fidelity`
SIMULATE_FIDELITIES = ("analytic", "cycle", *RESTRICTED_FIDELITIES, "auto", "sampled")  # `dzsim simulate --fidelity`


def load_scene(source=None, *, base_dir=None) -> Scene:
    """A checked scene from a TOML file's path, a dict of TOML tables ({"grid": {...}, "camera": {...}}),
    a `Scene` (returned as is) or None (the built-in default scene).  A dict's relative paths are
    relative to `base_dir` (default: the current folder)."""
    if isinstance(source, Scene):
        return source
    if isinstance(source, dict):
        try:
            text = toml_document(source)
        except TypeError as e:
            raise DzsimError(f"scene dict: {e}") from None
        return parse_scene(text, "<scene dict>", Path(base_dir) if base_dir is not None else Path.cwd())
    return _load_scene_file(source)


def _sets(overrides) -> list[str]:
    """{"zunit.and_delay_ns": 2.0} -> ["zunit.and_delay_ns=2.0"], the `--set` form."""
    if overrides is None:
        return []
    if not isinstance(overrides, dict):
        raise ConfigError(f"overrides = {overrides!r}: expected a dict of hardware key -> value")
    try:
        return [f"{k}={toml_value(v)}" for k, v in overrides.items()]
    except TypeError as e:
        raise ConfigError(f"overrides: {e}") from None


def hardware(preset: str | None = None, overrides: dict | None = None) -> HardwareConfig:
    """The resolved, checked hardware config: a preset name or TOML path (default ws1991) with
    overrides {"block.key": value}.  `.values` is the nested dict, `.flat()` {"block.key": value}."""
    return load_config(preset, _sets(overrides))


def presets() -> list[str]:
    """The built-in hardware presets (hwsim/presets/)."""
    return _presets()


def _check(what: str, value, options) -> None:
    """A one-line error unless `value` is one of `options` ("sampled:E" counts as "sampled", E checked)."""
    if isinstance(value, str) and value.startswith("sampled:") and "sampled" in options:
        from hwsim.sampled import parse_target
        parse_target(value.partition(":")[2])
        return
    if value not in options:
        raise DzsimError(f"{what} = {value!r}; expected one of {', '.join(options)}")


def render(scene=None, *, hardware: str | None = None, overrides: dict | None = None, fidelity: str = "exact",
           method: str = "peel") -> tuple[np.ndarray, dict]:
    """`dzsim render`: (premultiplied RGBA image (H, W, 4) float64, stats dict).  `hardware` None
    takes the scene's [hardware] or ws1991."""
    _check("fidelity", fidelity, RENDER_FIDELITIES)
    _check("method", method, ("peel", "raycast"))
    return run_scene(load_scene(scene), method=method, fidelity=fidelity, hw=hardware, overrides=_sets(overrides),
                     progress=False)


class SceneRenderer:
    """Many views of one scene: `render(camera)` is `render` of the scene with those [camera] keys, the
    same image and stats bit for bit, but the view-independent work (resolving the hardware, loading the
    grids and scalars, the id table with its mesh checks: `host.render.driver.load`) is done once, here,
    and each render redoes only the camera, projection, triangle setup, rasterization, sort and compositing."""

    def __init__(self, scene=None, *, hardware: str | None = None, overrides: dict | None = None):
        self.scene = load_scene(scene)
        self.config = resolve_config(self.scene, hardware, _sets(overrides))
        self.kept = load(self.scene, self.config)

    def render(self, camera: dict | None = None, *, fidelity: str = "exact",
               method: str = "peel") -> tuple[np.ndarray, dict]:
        """(image, stats) of the scene seen with `camera` ({"azimuth": 45.0, "width": 512}, keys of
        [camera] replacing the scene's, checked as a scene's are; None: the scene's camera)."""
        _check("fidelity", fidelity, RENDER_FIDELITIES)
        _check("method", method, ("peel", "raycast"))
        if camera is not None and not isinstance(camera, dict):
            raise DzsimError(f"camera = {camera!r}: expected a dict of [camera] keys")
        scene = self.scene if not camera else replace(
            self.scene, camera=parse_camera({**self.scene.camera, **camera}, "camera"))
        return run_scene(scene, method=method, fidelity=fidelity, progress=False, kept=self.kept, config=self.config)


def simulate(scene=None, *, hardware: str | None = None, overrides: dict | None = None, fidelity: str = "cycle",
             tolerance: float = 0.05, jobs: int | None = None) -> tuple[np.ndarray, dict]:
    """`dzsim simulate`: (image, stats dict with cycles, clock_hz, polys_per_second, stall_cycles,
    memory_bytes, ...).  `jobs`: the cycle level's passes on that many threads (None: every core)."""
    _check("fidelity", fidelity, SIMULATE_FIDELITIES)
    if not 0 <= tolerance <= 1e6:
        raise DzsimError(f"tolerance = {tolerance}: expected a relative error from 0 to 1e6")
    check_jobs(jobs)
    return run_scene(load_scene(scene), fidelity=fidelity, hw=hardware, overrides=_sets(overrides), progress=False,
                     timed=True, tolerance=tolerance, jobs=jobs)


def sweep(spec, *, base_dir=None, out=None, jobs: int | None = 1, quiet: bool = True,
          retry_errors: bool = False) -> list[dict]:
    """`dzsim sweep` (docs/sweeps.md): the rows of its CSV as dicts, in sweep order.  `spec` is a sweep
    file's path or its TOML as a dict, whose relative paths are relative to `base_dir` (default: the
    current folder).  The CSV and its journal go to `out` (default: beside the sweep file; for a dict,
    a temporary folder, so give `out` to keep them and to resume)."""
    if not isinstance(spec, dict):
        return _rows(run_sweep(spec, jobs=jobs, out=out, quiet=quiet, retry_errors=retry_errors))
    try:
        text = toml_document({"name": "sweep", **spec})
    except TypeError as e:
        raise DzsimError(f"sweep dict: {e}") from None
    folder = Path(base_dir) if base_dir is not None else Path.cwd()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            fd, path = tempfile.mkstemp(".toml", ".dzsim-sweep-", folder)       # beside the relative paths
        except OSError as e:
            raise DzsimError(f"base_dir {str(folder)!r}: cannot write the sweep file there ({e.strerror})") from None
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            out = out if out is not None else Path(tmp) / "sweep.csv"
            return _rows(run_sweep(path, jobs=jobs, out=out, quiet=quiet, retry_errors=retry_errors))
        finally:
            os.unlink(path)


def _rows(result) -> list[dict]:
    """The journal's rows (typed values) in the CSV's order."""
    with open(result.csv, newline="", encoding="utf-8") as f:
        keys = [r["key"] for r in csv.DictReader(f)]
    journal = read_journal(result.journal)
    return [journal[k] for k in keys]


def preview(image: np.ndarray, background=DEFAULT_BACKGROUND) -> np.ndarray:
    """The `--png` preview's pixels, for `imshow`: uint8 RGB over `background` (R, G, B in [0, 1], or a
    `--background` string), or straight-alpha RGBA when it is None or "none"."""
    if isinstance(background, str):
        background = parse_background(background, "background")
    return preview_pixels(image, background)
