"""`dzsim render` and `dzsim simulate`: a scene in, an image, layer dumps and stats out."""
from __future__ import annotations

import time
from functools import partial
from pathlib import Path

import numpy as np

from host.compiling import KERNEL_CLOCK
from host.errors import DzsimError
from host.faces.table import decode_rgb
from host.reference.raycast import raycast
from host.reference.sorted_reference import reference_image
from host.render import output
from host.render.driver import (Loaded, Progress, build_unit, compositor_for, prepare, resolve_config,
                                resolve_program, run_peel, run_sorted, view)
from host.render.figures import image_figure
from host.render.passes import open_pool
from host.render.records import peel_stats, scene_record, uses_record
from host.render.traces import check_machine
from host.render.transparency import run_optimized
from host.scene.scene import Scene
from hwsim.config import HardwareConfig
from hwsim.layers import supports
from hwsim.unit import choose_fidelity, is_sampled
from microcode.assembler import builtin_program


class LayerWriter:
    """Writes pass_000.exr, pass_001.exr, ... into a folder (an `OutputSet` temporary)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    def __call__(self, k: int, ids: np.ndarray, z: np.ndarray) -> None:
        output.write_layer(self.folder / f"pass_{k:03d}.exr", ids, z)


def run_scene(scene: Scene, *, method: str = "peel", fidelity: str = "functional", hw: str | None = None,
              overrides=(), layers_dir=None, progress: bool | None = None, timed: bool = False,
              tolerance: float = 0.05, trace=None, jobs: int | None = 1,
              scheduler: str | None = None, kept: Loaded | None = None,
              config: HardwareConfig | None = None) -> tuple[np.ndarray, dict]:
    """Render a scene; returns (premultiplied RGBA (H, W, 4), stats dict).  Writes only the layer files,
    into `layers_dir` (an existing folder: the command's `OutputSet` temporary).

    fidelity "exact" (the CLI's default) is the cheapest level whose image is the peel's bit for bit
    (`exact_fidelity`).  fidelity "auto" picks the cheapest level that gives images and, when `timed`,
    whole-frame cycles within `tolerance` (relative) of the cycle level: the analytic level checked
    against the cycle level on sampled passes (hwsim/auto.py), which falls back to the cycle level when
    it is off.
    `trace`: a hwsim.trace.TraceRequest, filled in by the cycle level (scenes of one grid drawn by the peel).
    `jobs` / `scheduler`: the cycle level's passes on that many threads (None: every core) or on a Dask
    cluster (host.render.passes, hwsim.parallel); scenes of one grid drawn by the peel, without `trace`.
    `kept`: the view-independent part of prepare (`host.render.driver.load`) of this scene, or of one that
    differs only in its [camera] table, reused instead of loading the grids again (a warm render:
    the same image and stats as without it, bit for bit; `prepare_seconds` is then the view's part).
    `config`: the hardware already resolved (`resolve_config(scene, hw, overrides)`), used instead of hw and
    overrides (warm renders keep it too).
    """
    t0, k0 = time.perf_counter(), KERNEL_CLOCK.seconds
    config = resolve_config(scene, hw, overrides) if config is None else config
    if kept is not None:
        kept.check_scene(scene, int(config.get("memory.id_bits")))
    program = resolve_program(scene)
    if fidelity == "exact":
        fidelity = exact_fidelity(program, method)
    if fidelity == "auto":
        fidelity = choose_fidelity(timed, str(config.values.get("unit", "hardwired")), tolerance)
    body = _render
    if trace is not None:
        if fidelity != "cycle" or method != "peel" or scene.is_mixed:
            raise DzsimError(f"{scene.path}: --trace needs the cycle level (--fidelity cycle) and a scene of one grid")
        check_machine(trace, config)
        body = partial(_render, trace=trace)
    pool = None
    if (fidelity == "cycle" or is_sampled(fidelity)) and method == "peel" and trace is None and not scene.is_mixed:
        pool = open_pool(jobs, scheduler)
        body = partial(_render, pool=pool)
    elif scheduler:
        raise DzsimError(f"{scene.path}: --scheduler needs the cycle level (--fidelity cycle) or the sampled level, "
                         f"a scene of one grid and no --trace")
    body = partial(body, kept=kept)
    bar = Progress(f"dzsim {Path(scene.path).name}", progress)
    writer = LayerWriter(layers_dir) if layers_dir is not None else None
    try:
        image, stats = body(scene, config, program, method, fidelity, writer, bar)
    finally:
        bar.close()
        if pool is not None:
            pool.close()
    stats["wall_seconds"] = time.perf_counter() - t0
    loaded, prepared = KERNEL_CLOCK.seconds - k0, stats.pop("_prepare_wall_seconds", 0.0)
    stats["stage_wall_seconds"] = {"load": loaded, "prepare": prepared,
                                   "draw": stats["wall_seconds"] - loaded - prepared, "write": 0.0}
    stats["hardware"] = {"name": config.name, "source": config.source, "values": config.values}
    if not np.all(np.isfinite(image)):
        raise DzsimError(f"{scene.path}: the render produced non-finite pixels (a bug: please report it)")
    return image, stats


def exact_fidelity(program, method: str = "peel") -> str:
    """The cheapest level whose image is bit-identical to the literal peel: the layers level (one sort,
    `host.render.driver.run_sorted`) for the double-Z programs, else functional (the classic program of
    --method raycast, user programs: the layers level does not model them)."""
    return "layers" if method == "peel" and supports(program) else "functional"


def _render(scene, config, program, method, fidelity, writer, bar, trace=None, pool=None,
            kept=None) -> tuple[np.ndarray, dict]:
    """The body of `run_scene`: prepare (or only its view part, on `kept`), then the peel (or the fast path,
    the optimized transparency, the reference), then the stats."""
    t0, k0 = time.perf_counter(), KERNEL_CLOCK.seconds
    prepared = prepare(scene, config) if kept is None else view(kept, scene.camera)
    t_prep = time.perf_counter() - t0
    k_prep = KERNEL_CLOCK.seconds - k0
    if method == "raycast":
        image, stats = _reference(prepared, config, fidelity, bar)
    elif scene.transparency == "optimized":
        image, stats = run_optimized(prepared, config, fidelity, writer, bar)
    else:
        unit = build_unit(prepared, config, program, fidelity, pool)
        if hasattr(unit, "on_collect"):
            unit.on_collect = lambda done, n: bar.update(f"cycle level: {done} of {n} passes simulated")
        if trace is not None:
            unit.trace_request = trace
        comp = compositor_for(prepared)
        one_sort = unit.sorts and not scene.is_mixed      # the mixed compositor folds layers, not lists
        passes = (run_sorted if one_sort else run_peel)(unit, prepared.triangles, comp, writer, bar)
        image = comp.finish() if comp is not None else np.zeros((prepared.height, prepared.width, 4))
        stats = peel_stats(prepared, [(unit, passes)], comp)
    if scene.is_mixed:
        stats["uses"] = uses_record(prepared)
        stats["mesh_warnings"] = list(prepared.mesh_warnings)
    stats["prepare_seconds"] = t_prep
    stats["_prepare_wall_seconds"] = t_prep - k_prep          # run_scene's stage_wall_seconds["prepare"]
    if prepared.faces is not None and not scene.is_mixed:
        stats["mesh_warnings"] = list(prepared.mesh_warnings)
        stats["nonconforming_seam_faces"] = prepared.faces.nonconforming_faces
    stats["scene"] = scene_record(prepared)
    return image, stats


def _reference(prepared, config, fidelity, bar) -> tuple[np.ndarray, dict]:
    """--method raycast: the ray caster for a scene of one grid, the sorted reference for a mixed scene."""
    if prepared.scene.is_mixed:
        return reference_image(prepared), {"method": "sorted_reference", "faces": prepared.total_faces}
    return _raycast(prepared, config, fidelity, bar)


def _raycast(prepared, config, fidelity, bar) -> tuple[np.ndarray, dict]:
    """Garrity-style reference: one classic item-buffer pass for the first faces, then cell stepping."""
    if prepared.faces is None:
        raise DzsimError(f"{prepared.scene.path}: --method raycast needs a grid; the triangle soup has no cells")
    unit = build_unit(prepared, config, builtin_program("classic"), fidelity)
    unit.load_faces(prepared.triangles)
    unit.start_pass()
    rgb, _ = unit.read_back()
    bar.update("first faces found; stepping rays")
    image, counters = raycast(prepared.faces, prepared.camera, prepared.scalar, prepared.transfer_points,
                              prepared.transfer_lo, prepared.transfer_hi, decode_rgb(rgb),
                              prepared.scene.render["order"] == "front_to_back", cell_scalar=prepared.cell_scalar)
    return image, {"method": "raycast", "faces": int(prepared.faces.n_faces), "raycast": counters}


def write_outputs(image, stats, out=None, stats_path=None, png=None, background=output.DEFAULT_BACKGROUND,
                  figure=None) -> None:
    """The EXR, the PNG preview over `background` (None: straight alpha), the --figure and the stats JSON,
    each to the given (`OutputSet` temporary) path; None skips one."""
    t0 = time.perf_counter()
    if out is not None:
        output.write_image(out, image)
    if png is not None:
        output.write_png(png, image, background)
    if figure is not None:
        output.save_figure(figure, image_figure(image, stats, background))
    if "stage_wall_seconds" in stats:
        stats["stage_wall_seconds"]["write"] = time.perf_counter() - t0
    if stats_path is not None:
        output.write_json(stats_path, stats)
