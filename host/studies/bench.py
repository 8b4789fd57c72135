"""`dzsim bench`: speed of the simulator itself, written to perf_reports/bench/.

Renders the orthographic Blunt Fin (scenes/bluntfin_ortho.toml, data from DZSIM_DATA) at several
sizes and reports, per size: the exact fast path's wall time (render's default), and for the peel
passes, fragments tested, fragments per second of wall time (time inside the unit's passes only),
compositing time and total wall time; `exact` and `functional` with one thread and all cores (the
speed-up).  With `--fidelity cycle` it also times the cycle-level unit on the same scene and gives
the cycle/functional wall-time ratio; with `--peer vtk`, VTK's ray caster on the same scene.
"""
from __future__ import annotations

import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from host.render.driver import PassClock, build_unit, compositor_for, prepare, resolve_config, resolve_program, run_peel
from host.errors import DzsimError
from host.geometry.loaders import data_dir
from host.render.output import OutputSet, write_json
from host.render.run import run_scene
from host.scene.scene import parse_scene

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "bluntfin_ortho.toml"


def bench_scene(data: Path):
    """scenes/bluntfin_ortho.toml (orthographic Blunt Fin, azimuth 30, elevation 20) on the data in `data`."""
    if not SCENE.is_file():
        raise DzsimError(f"{SCENE}: the bench scene is missing (dzsim bench runs from a checkout)")
    text = SCENE.read_text().replace("../../shared/data", data.as_posix())
    return parse_scene(text, "bench-bluntfin_ortho.toml", Path.cwd())


def _timed_exact(scene) -> dict:
    """The exact fast path (render's default) end to end: run_scene's wall time, loading and prepare included."""
    image, stats = run_scene(scene, fidelity="exact", progress=False)
    return {"fidelity": "exact", "passes": stats["passes"], "fragments": stats["fragments_total"],
            "wall_seconds": stats["wall_seconds"], "prepare_seconds": stats["prepare_seconds"],
            "unit_seconds": stats["wall_seconds"],
            "fragments_per_second": stats["fragments_total"] / stats["wall_seconds"],
            "triangles": stats["triangles"], "image": image}


def _timed_render(scene, fidelity: str) -> dict:
    """fidelity may be 'functional-raster': the functional unit rasterizing every pass (no fragment stream)."""
    config = resolve_config(scene)
    prepared = prepare(scene, config)
    unit = build_unit(prepared, config, resolve_program(scene), fidelity.split("-")[0])
    if fidelity == "functional-raster":
        unit.fragment_cache_limit = 0
    comp = compositor_for(prepared)
    clock = PassClock()
    t0 = time.perf_counter()
    results = run_peel(unit, prepared.triangles, comp, clock=clock)
    total = time.perf_counter() - t0 - clock.load_seconds
    passes, fragments = len(results), sum(r.fragments for r in results)
    t_unit, t_replay, t_comp = clock.unit_seconds, clock.pass_seconds, clock.composite_seconds
    return {"fidelity": fidelity, "passes": passes, "fragments": fragments, "unit_seconds": t_unit,
            "pass_seconds": t_replay, "pass_fragments_per_second": fragments / t_replay,
            "fragments_per_second": fragments / t_unit, "composite_seconds": t_comp, "wall_seconds": total,
            "triangles": int(len(prepared.triangles)), **({"timing": unit.timing_summary()} if fidelity != "functional" else {})}


def _best_of(runs, key="unit_seconds") -> dict:
    runs = sorted(runs, key=lambda r: r[key])
    best = dict(runs[0])
    best["repeats"] = len(runs)
    best[f"{key}_all"] = [r[key] for r in runs]
    best["fragments_per_second_median"] = best["fragments"] / float(np.median(best[f"{key}_all"]))
    if "pass_seconds" in best:
        best["pass_fragments_per_second"] = best["fragments"] / min(r["pass_seconds"] for r in runs)
    best.pop("image", None)
    return best


def run_bench(sizes=(256, 512), fidelities=("functional", "functional-raster"), out_dir: str | Path = "perf_reports/bench",
              repeat: int = 3, peer: str | None = None) -> dict:
    """Render Blunt Fin `repeat` times per size and fidelity; each row is the fastest render (least
    unit time) with the median render's rate beside it, since a shared machine's speed varies.

    Rows: the exact fast path (`exact`, render's default) and the literal peel (`functional`) with one
    thread and with all cores; the other fidelities with all cores.  With `peer="vtk"`, VTK's
    unstructured-grid ray caster renders the same scene in this process (host.studies.peer_vtk) and each size
    gets the ratio of dzsim's exact wall time (all cores) to VTK's warm render.
    Writes OUT/bench.json and OUT/bench.md together (OUT is created when missing).
    """
    if peer == "vtk":
        from host.studies.peer_vtk import import_vtk
        import_vtk()
    data = data_dir()
    if not (data / "bluntfin" / "bluntfinxyz.bin").is_file():
        raise DzsimError(f"{data}: Blunt Fin not found; set DZSIM_DATA to the shared data folder")
    out = Path(out_dir)
    with OutputSet() as outs:
        json_path, md_path = outs.files_in(out, ("bench.json", "bench.md"), "--out")
        result = _measure(data, sizes, fidelities, repeat, peer)
        write_json(json_path, result)
        md_path.write_text("\n".join(_markdown(result, repeat)) + "\n", encoding="utf-8")
    return result


def _measure(data, sizes, fidelities, repeat, peer) -> dict:
    import numba
    from host.threads import threading_layer
    base = bench_scene(data)
    cores = numba.get_num_threads()
    thread_counts = tuple(dict.fromkeys((1, cores)))
    rows, peers = [], []
    try:
        for size in sizes:
            scene = replace(base, camera={**base.camera, "width": size, "height": size})
            small = replace(scene, camera={**scene.camera, "width": 32, "height": 32})
            _timed_render(small, fidelities[0])     # JIT warm-up
            _timed_exact(small)
            for threads in thread_counts:
                numba.set_num_threads(threads)
                for fid in ("exact",) + fidelities:
                    if threads != cores and fid not in ("exact", "functional"):
                        continue
                    if fid == "exact":
                        best = _best_of([_timed_exact(scene) for _ in range(repeat)])
                    else:
                        best = _best_of([_timed_render(scene, fid) for _ in range(repeat)])
                    best["size"], best["threads"] = size, threads
                    rows.append(best)
            numba.set_num_threads(cores)
            if peer == "vtk":
                peers.append(_vtk_row(scene, size, repeat, rows))
    finally:
        numba.set_num_threads(cores)
    result = {"scene": "Blunt Fin 40x32x32 (scenes/bluntfin_ortho.toml): orthographic az 30 el 20, z_bits 24, "
                       "front_to_back",
              "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                          "cores_used": cores, "threading_layer": threading_layer()},
              "rows": rows, "peers": peers}
    func = {(r["size"], r["threads"]): r for r in rows if r["fidelity"] == "functional"}
    for r in rows:
        f = func.get((r["size"], r["threads"]))
        if r["fidelity"] not in ("functional", "exact") and f is not None:
            r["wall_ratio_to_functional"] = r["unit_seconds"] / f["unit_seconds"]
        one = next((q for q in rows if q["size"] == r["size"] and q["fidelity"] == r["fidelity"] and q["threads"] == 1),
                   None)
        if one is not None and r["threads"] != 1:
            r["speedup_over_one_thread"] = one["unit_seconds"] / r["unit_seconds"]
    return result


def _vtk_row(scene, size: int, repeat: int, rows: list) -> dict:
    from host.geometry.loaders import load_grid
    from host.render.output import psnr
    from host.studies.peer_vtk import vtk_render
    prepared = prepare(scene, resolve_config(scene))
    v = vtk_render(prepared, load_grid(scene.grids[0]), repeat)
    image, _ = run_scene(scene, fidelity="exact", progress=False)
    v["psnr_db_against_dzsim"] = float(psnr(np.clip(image[..., :3], 0.0, 1.0), v.pop("image")))
    exact = next(r for r in rows if r["size"] == size and r["fidelity"] == "exact" and r["threads"] == max(
        q["threads"] for q in rows))
    v.update(size=size, peer="vtk", dzsim_exact_seconds=exact["wall_seconds"],
             ratio_dzsim_to_vtk_warm=exact["wall_seconds"] / v["warm_seconds"])
    return v


def _markdown(result: dict, repeat: int) -> list[str]:
    m = result["machine"]
    lines = ["# dzsim benchmark: Blunt Fin", "", f"Generated by `dzsim bench` on {time.strftime('%Y-%m-%d')}: "
             f"{result['scene']}; {m['cores_used']} cores, numba threading layer `{m['threading_layer']}`. "
             "`exact` is render's default, the exact fast path (the layers level: one rasterization, a sort per "
             "pixel, one compositing kernel; the image is the literal peel's bit for bit); its `unit s` is "
             "run_scene's whole wall time (grid loading and prepare included). For the peel levels `unit s` is the "
             "time inside the unit's passes (rasterize, compare, write, read back), `pass frag/s` = fragments tested "
             "/ time inside start_pass (the replay itself, no read back). `functional` rasterizes the frame once "
             "into a fragment stream and replays it every pass (same fragments, same order, same compares); "
             "`functional-raster` rasterizes every pass, as the hardware does. Each row is the fastest of "
             f"{repeat} renders; `frag/s median` is the median render's rate (this machine's speed varies with its "
             "neighbours' load). `speed-up` is the 1-thread time over this row's.", "",
             "| size | fidelity | threads | passes | fragments | unit s | frag/s | frag/s median | pass frag/s | "
             "composite s | wall s | unit s / functional | speed-up |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def _mega(x):
        return "" if x is None else f"{x / 1e6:.1f} M"

    def f(r, k, fmt):
        return format(r[k], fmt) if k in r else ""
    for r in result["rows"]:
        lines.append(f"| {r['size']}x{r['size']} | {r['fidelity']} | {r['threads']} | {r['passes']} | "
                     f"{r['fragments']:,} | {r['unit_seconds']:.3f} | {r['fragments_per_second'] / 1e6:.1f} M | "
                     f"{r['fragments_per_second_median'] / 1e6:.1f} M | "
                     f"{_mega(r.get('pass_fragments_per_second'))} | "
                     f"{f(r, 'composite_seconds', '.3f')} | {r['wall_seconds']:.3f} | "
                     f"{f(r, 'wall_ratio_to_functional', '.2f')} | {f(r, 'speedup_over_one_thread', '.2f')} |")
    if result["peers"]:
        lines += ["", "## VTK peer (`--peer vtk`), same process", "",
                  "vtkUnstructuredGridVolumeRayCastMapper on the tetrahedralized grid, offscreen (EGL), the same "
                  "camera and transfer function (host/studies/peer_vtk.py). `first s` builds the mapper's structures; "
                  f"`warm s` is the fastest of {repeat} later renders. `ratio` = dzsim exact wall s (all cores, "
                  "loading and prepare included) / VTK warm s. PSNR: the two images, RGB (VTK's integrator is not "
                  "SPEC's segment model).", "",
                  "| size | tetrahedra | VTK first s | VTK warm s | dzsim exact s | ratio | PSNR dB |",
                  "|---|---|---|---|---|---|---|"]
        for v in result["peers"]:
            lines.append(f"| {v['size']}x{v['size']} | {v['tetrahedra']:,} | {v['first_seconds']:.3f} | "
                         f"{v['warm_seconds']:.3f} | {v['dzsim_exact_seconds']:.3f} | "
                         f"{v['ratio_dzsim_to_vtk_warm']:.2f} | {v['psnr_db_against_dzsim']:.1f} |")
    return lines
