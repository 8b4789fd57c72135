"""`dzsim bench`: speed of the simulator itself, written to perf_reports/bench/.

Renders the orthographic Blunt Fin (scenes/bluntfin_ortho.toml, data from DZSIM_DATA) at several
sizes and reports, per size: the exact fast path's wall time (render's default), and for the peel
passes, fragments tested, fragments per second of wall time (time inside the unit's passes only),
compositing time and total wall time; `exact` and `functional` with one thread and all cores (the
speed-up).  With `--fidelity cycle`, at the smallest size, the cycle level with its passes one
after another on one thread and simulated in parallel on every core (hwsim.parallel: threads, and
a local Dask cluster when dask distributed is installed), against the functional level that
rasterizes every pass.  With `--peer vtk`, VTK's ray caster on the same scene, its warm renders
alternating with dzsim's exact renders.
"""
from __future__ import annotations

import os
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from host.render.driver import (PassClock, build_unit, compositor_for, load, prepare, resolve_config,
                                resolve_program, run_peel, view)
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


def _timed_exact(scene, kept=None, config=None) -> dict:
    """The exact fast path (render's default) end to end: run_scene's wall time, loading and prepare included;
    with `kept` (host.render.driver.load of the scene) and `config` (its resolved hardware) a warm render: only
    prepare's view part (camera, projection) and the rest, the hardware, grids, scalars, id table and mesh
    checks kept."""
    image, stats = run_scene(scene, fidelity="exact", progress=False, kept=kept, config=config)
    return {"fidelity": "exact", "passes": stats["passes"], "fragments": stats["fragments_total"],
            "wall_seconds": stats["wall_seconds"], "prepare_seconds": stats["prepare_seconds"],
            "unit_seconds": stats["wall_seconds"], "triangles": stats["triangles"], "image": image}


def _timed_render(scene, fidelity: str, pool=None) -> dict:
    """One frame through a unit, timing the unit's passes apart from compositing.

    fidelity 'functional-raster': the functional unit rasterizing every pass (no fragment stream).
    fidelity 'cycle': `pool` None simulates the passes one after another (CycleUnit); with a pool
    (host.render.passes) they run on its workers (hwsim.parallel.ParallelCycleUnit), so the unit time
    includes the wait for the last pass in `timing_summary` (for every timed level the unit time includes
    `timing_summary`: the analytic level computes its cycles there).  The cycle level is timed without
    compositing: the workers would go on simulating while the host composites.
    """
    config = resolve_config(scene)
    prepared = prepare(scene, config)
    program = resolve_program(scene)
    unit = build_unit(prepared, config, program, fidelity.split("-")[0], pool)
    if fidelity == "functional-raster":
        unit.fragment_cache_limit = 0
    timed = fidelity not in ("functional", "functional-raster")
    comp = None if fidelity == "cycle" else compositor_for(prepared)
    clock = PassClock()
    t0 = time.perf_counter()
    results = run_peel(unit, prepared.triangles, comp, clock=clock)
    row = {"fidelity": fidelity, "passes": len(results), "fragments": sum(r.fragments for r in results),
           "triangles": int(len(prepared.triangles)), "load_seconds": clock.load_seconds}
    t_unit = clock.unit_seconds
    if timed:
        t = time.perf_counter()
        row["timing"] = unit.timing_summary()
        t_unit += time.perf_counter() - t
        row["cycles_per_pass"] = [p.cycles for p in unit.passes]
    row.update(unit_seconds=t_unit, pass_seconds=clock.pass_seconds,
               wall_seconds=time.perf_counter() - t0 - clock.load_seconds)
    if comp is not None:
        row["composite_seconds"] = clock.composite_seconds
    return row


def _best_of(runs, key="unit_seconds") -> dict:
    """The fastest run, with every run's time, the median run's rate and (pass_seconds) the fastest replay."""
    runs = sorted(runs, key=lambda r: r[key])
    best = dict(runs[0])
    best["repeats"] = len(runs)
    best[f"{key}_all"] = [r[key] for r in runs]
    best[f"{key}_median"] = float(np.median(best[f"{key}_all"]))
    best["fragments_per_second"] = best["fragments"] / best[key]
    best["fragments_per_second_median"] = best["fragments"] / best[f"{key}_median"]
    if "pass_seconds" in best:
        best["pass_fragments_per_second"] = best["fragments"] / min(r["pass_seconds"] for r in runs)
    for k in ("image", "cycles_per_pass"):
        best.pop(k, None)
    return best


def run_bench(sizes=(256, 512), fidelities=("functional", "functional-raster"),
              out_dir: str | Path = "perf_reports/bench", repeat: int = 3, peer: str | None = None) -> dict:
    """Render Blunt Fin `repeat` times per size and fidelity; each row is the fastest render (least
    unit time) with the median render's rate beside it, since a shared machine's speed varies.

    Rows: the exact fast path (`exact`, render's default) and the literal peel (`functional`) with one
    thread and with all cores; the other fidelities with all cores.  With 'cycle' in `fidelities`, at
    the smallest size: the cycle level on one thread (passes one after another), with its passes in
    parallel on every core (threads), and on a local Dask cluster of one single-threaded worker per
    core when dask distributed is installed; each checked to give the sequential run's cycles.
    With `peer="vtk"`, VTK's unstructured-grid ray caster renders the same scene in this process
    (host.studies.peer_vtk), its warm renders alternating with dzsim's exact renders (all cores), and each
    size gets the ratio of the fastest and of the median times, and the median of the rounds' ratios.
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
    peel = tuple(f for f in fidelities if f != "cycle")
    rows, peers, commands = [], [], []
    try:
        for size in sizes:
            scene = replace(base, camera={**base.camera, "width": size, "height": size})
            small = replace(scene, camera={**scene.camera, "width": 32, "height": 32})
            _timed_render(small, peel[0])     # JIT warm-up
            _timed_exact(small)
            for threads in thread_counts:
                numba.set_num_threads(threads)
                for fid in ("exact",) + peel:
                    if threads != cores and fid not in ("exact", "functional"):
                        continue
                    if fid == "exact":
                        best = _best_of([_timed_exact(scene) for _ in range(repeat)])
                    else:
                        best = _best_of([_timed_render(scene, fid) for _ in range(repeat)])
                    best["size"], best["threads"] = size, threads
                    rows.append(best)
            numba.set_num_threads(cores)
            if "cycle" in fidelities and size == min(sizes):
                rows += _cycle_rows(scene, small, repeat, thread_counts)
            if peer == "vtk":
                peers.append(_vtk_row(scene, size, repeat))
            commands += _command_rows(data, size, repeat, "cycle" in fidelities and size == min(sizes), rows)
    finally:
        numba.set_num_threads(cores)
    result = {"scene": "Blunt Fin 40x32x32 (scenes/bluntfin_ortho.toml): orthographic az 30 el 20, z_bits 24, "
                       "front_to_back",
              "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                          "cores_used": cores, "threading_layer": threading_layer(), "load_average": os.getloadavg()},
              "rows": rows, "peers": peers, "commands": commands}
    _ratios(rows)
    return result


def _ratios(rows: list) -> None:
    """Each row's unit time against the functional level's (same size and threads) and against the
    functional level that rasterizes every pass (all cores); the 1-thread time over each row's."""
    func = {(r["size"], r["threads"]): r for r in rows if r["fidelity"] == "functional"}
    raster = {r["size"]: r for r in rows if r["fidelity"] == "functional-raster"}
    for r in rows:
        f = func.get((r["size"], r["threads"]))
        if r["fidelity"] not in ("functional", "exact") and f is not None:
            r["wall_ratio_to_functional"] = r["unit_seconds"] / f["unit_seconds"]
        if r["fidelity"].startswith("cycle") and r["size"] in raster:
            r["wall_ratio_to_functional_raster"] = r["unit_seconds"] / raster[r["size"]]["unit_seconds"]
        one = next((q for q in rows if q["size"] == r["size"] and q["fidelity"] == r["fidelity"] and q["threads"] == 1),
                   None)
        if one is not None and r["threads"] != 1:
            r["speedup_over_one_thread"] = one["unit_seconds"] / r["unit_seconds"]


COMMANDS = (("render", ["render"], "exact"), ("render --fidelity functional", ["render", "--fidelity", "functional"],
                                                "functional"),
            ("simulate", ["simulate"], "cycle"))


def _command_rows(data, size: int, repeat: int, with_simulate: bool, rows: list) -> list[dict]:
    """The commands as a user runs them: `dzsim render` (and, with `with_simulate`, `dzsim render --fidelity
    functional` and `dzsim simulate`, the cycle level on all cores) of the bench scene at `size`, each in a new
    process, `repeat` rounds, the commands alternating in each round.  Each row: the command's wall time seen
    from here (interpreter start, imports, loading the compiled kernels, the render, the files written), best and
    median, its stats' `stage_wall_seconds` in the fastest run, and the in-process figure of the same work beside
    it (`kernel_seconds`: the all-cores row of its fidelity, run_scene's whole wall time for exact, the unit's time
    for the others).  `simulate`'s row also gives its time over `render --fidelity functional`'s (medians)."""
    import json
    import subprocess
    import sys
    import tempfile
    names = [c for c in COMMANDS if with_simulate or c[0] == "render"]
    times = {name: [] for name, _, _ in names}
    stages = {}
    with tempfile.TemporaryDirectory(prefix="dzsim-bench-") as tmp:
        scene = Path(tmp) / "bluntfin.toml"
        scene.write_text(SCENE.read_text().replace("../../shared/data", data.resolve().as_posix())
                         .replace("width = 256", f"width = {size}").replace("height = 256", f"height = {size}"))
        for _ in range(repeat):
            for name, argv, _ in names:
                out = ["-o", str(Path(tmp) / "out.exr")]
                cmd = [sys.executable, "-m", "host.cli", *argv, str(scene), *out, "--stats",
                       str(Path(tmp) / "stats.json"), "--quiet"]
                t0 = time.perf_counter()
                r = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
                seconds = time.perf_counter() - t0
                if r.returncode != 0:
                    raise RuntimeError(f"bench: dzsim {name} failed: {r.stderr.strip()}")
                if not times[name] or seconds < min(times[name]):
                    stages[name] = json.loads((Path(tmp) / "stats.json").read_text())["stage_wall_seconds"]
                times[name].append(seconds)
    cores = max(r["threads"] for r in rows)
    out_rows = []
    for name, _, fid in names:
        kernel = next((r for r in rows if r["size"] == size and r["fidelity"] == fid and r["threads"] == cores), None)
        row = {"size": size, "command": f"dzsim {name}", "seconds": min(times[name]), "seconds_all": times[name],
               "seconds_median": float(np.median(times[name])), "stage_wall_seconds": stages[name]}
        if kernel is not None:
            row["kernel_seconds"] = kernel["unit_seconds"]
            row["ratio_to_kernel"] = row["seconds"] / kernel["unit_seconds"]
        out_rows.append(row)
    if with_simulate:
        functional = out_rows[1]
        out_rows[2]["ratio_to_functional_render_median"] = out_rows[2]["seconds_median"] / functional["seconds_median"]
    return out_rows


def _cycle_rows(scene, small, repeat: int, thread_counts) -> list[dict]:
    """The cycle level on one thread, then with its passes on every core (threads; a Dask LocalCluster
    when distributed is installed).  Every parallel run must give the sequential run's cycles."""
    import numba
    from host.render.passes import ThreadPool
    cores = thread_counts[-1]
    numba.set_num_threads(1)
    _timed_render(small, "cycle")                                  # JIT warm-up
    seq = [_timed_render(scene, "cycle") for _ in range(repeat)]
    numba.set_num_threads(cores)
    want = seq[0]["cycles_per_pass"]
    rows = [dict(_best_of(seq), size=scene.camera["width"], threads=1, workers=1, pool="sequential")]

    def pooled(pool, fidelity, name):
        try:
            runs = [_timed_render(scene, "cycle", pool) for _ in range(repeat)]
        finally:
            pool.close()
        if any(r["cycles_per_pass"] != want for r in runs):
            raise RuntimeError(f"bench: {name}: cycles differ from the sequential run (a bug)")
        best = dict(_best_of(runs), size=scene.camera["width"], threads=cores, workers=pool.workers, pool=name)
        best["fidelity"] = fidelity
        best.pop("pass_fragments_per_second", None)       # start_pass returns before its pass is simulated
        return best
    if cores > 1:
        rows.append(pooled(ThreadPool(cores), "cycle", "threads"))
    try:
        import distributed
    except ImportError:
        return rows
    from host.render.passes import DaskPool
    with distributed.LocalCluster(n_workers=cores, processes=True, threads_per_worker=1,
                                  dashboard_address=":0") as cluster:
        rows.append(pooled(DaskPool(cluster.scheduler_address), "cycle-dask", "Dask LocalCluster"))
    return rows


def _vtk_row(scene, size: int, repeat: int) -> dict:
    """VTK's first render, then `repeat` rounds of one cold dzsim exact render (run_scene whole), one warm
    dzsim exact render (the hardware config and the view-independent part of prepare kept, as VTK keeps its
    structures) and one VTK warm render each, so all see the same machine load; the fastest and the median
    of each and their ratios to VTK's warm render.  The warm image must be the cold one bit for bit."""
    from host.geometry.loaders import load_grid
    from host.render.output import psnr
    from host.studies.peer_vtk import VtkPeer
    config = resolve_config(scene)
    kept = load(scene, config)
    vtk = VtkPeer(view(kept), load_grid(scene.grids[0]))
    try:
        first = vtk.render()
        image, _ = run_scene(scene, fidelity="exact", progress=False)
        cold, warm_dz, warm = [], [], []
        for _ in range(repeat):
            cold.append(_timed_exact(scene)["wall_seconds"])
            w = _timed_exact(scene, kept, config)
            if w["image"].tobytes() != image.tobytes():
                raise RuntimeError("bench: the warm render's image differs from the cold one (a bug)")
            warm_dz.append(w["wall_seconds"])
            warm.append(vtk.render())
        peer_image = vtk.image()
        facts = vtk.facts()
    finally:
        vtk.close()
    v = dict(facts, size=size, peer="vtk", first_seconds=first, warm_seconds=min(warm), warm_seconds_all=warm,
             warm_seconds_median=float(np.median(warm)),
             psnr_db_against_dzsim=float(psnr(np.clip(image[..., :3], 0.0, 1.0), peer_image)))
    v.update(_against_vtk("dzsim_exact", cold, warm, "ratio_dzsim_to_vtk_warm", "ratio_per_round"))
    v.update(_against_vtk("dzsim_warm", warm_dz, warm, "ratio_warm_to_vtk_warm", "ratio_warm_per_round"))
    return v


def _against_vtk(name: str, dz: list, warm: list, ratio: str, per_round: str) -> dict:
    """dzsim's times `dz` beside VTK's warm times `warm` (paired by round): the fastest, the median, the
    ratio of the fastest, of the medians, and each round's own ratio with their median."""
    rounds = [d / w for d, w in zip(dz, warm)]           # paired: the same load in a round
    return {f"{name}_seconds": min(dz), f"{name}_seconds_all": dz, f"{name}_seconds_median": float(np.median(dz)),
            ratio: min(dz) / min(warm), f"{ratio}_median": float(np.median(dz)) / float(np.median(warm)),
            per_round: rounds, f"{per_round}_median": float(np.median(rounds))}


def _markdown(result: dict, repeat: int) -> list[str]:
    m = result["machine"]
    lines = ["# dzsim benchmark: Blunt Fin", "",
             f"Generated by `dzsim bench` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: "
             f"{result['scene']}; {m['cores_used']} cores, numba threading layer `{m['threading_layer']}`, load "
             f"average at the end {', '.join(f'{x:.2f}' for x in m['load_average'])} (a shared machine: wall times "
             "are noisy, hence the fastest and the median of every measurement). "
             "`exact` is render's default, the exact fast path (the layers level: one rasterization, a sort per "
             "pixel, one compositing kernel; the image is the literal peel's bit for bit); its `unit s` is "
             "run_scene's whole wall time (grid loading and prepare included). For the peel levels `unit s` is the "
             "time inside the unit (rasterize, compare, write, read back, not loading the faces; for the timed "
             "levels also the frame's timing: the analytic level's recurrences, the wait for the cycle level's last "
             "pass), `pass frag/s` = fragments tested / time inside start_pass (the replay itself and, in the first "
             "pass, the frame's one rasterization into the stream; no read back). `functional` rasterizes the frame "
             "once "
             "into a fragment stream and replays it every pass (same fragments, same order, same compares); "
             "`functional-raster` rasterizes every pass, as the hardware does. `cycle` with 1 thread simulates the "
             "passes one after another; with all cores its passes run in parallel on that many threads "
             "(hwsim/parallel.py, `simulate --jobs`), and `cycle-dask` on a local Dask cluster of one "
             "single-threaded worker process per core (`simulate --scheduler`); both are checked to give the "
             "sequential run's cycles, and the cycle level is timed without compositing. Each row is the fastest "
             f"of {repeat} renders; `frag/s median` is the median render's rate. `speed-up` is the 1-thread "
             "time over this row's.", "",
             "| size | fidelity | threads | passes | fragments | unit s | frag/s | frag/s median | pass frag/s | "
             "composite s | wall s | unit s / functional | unit s / functional-raster | speed-up |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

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
                     f"{f(r, 'wall_ratio_to_functional', '.2f')} | {f(r, 'wall_ratio_to_functional_raster', '.2f')} | "
                     f"{f(r, 'speedup_over_one_thread', '.2f')} |")
    if result.get("commands"):
        lines += ["", "## The commands, each in a new process", "",
                  "Each command run as a user runs it, `python -m host.cli ... --quiet`, its wall time seen from the "
                  "bench (interpreter start, imports, loading the compiled kernels from numba's cache, the render, "
                  "the EXR and stats written), the commands alternating in each of the rounds; `load`, `prepare`, "
                  "`draw`, `write`: the fastest run's `stage_wall_seconds` (load: imports and the kernels loaded). "
                  "`kernel s` is the same work in this process, from the table above (all cores; exact: run_scene "
                  "whole; functional, cycle: the unit's time).", "",
                  "| size | command | best s | median s | load | prepare | draw | write | kernel s | best / kernel |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for c in result["commands"]:
            st = c["stage_wall_seconds"]
            lines.append(f"| {c['size']}x{c['size']} | `{c['command']}` | {c['seconds']:.3f} | "
                         f"{c['seconds_median']:.3f} | {st['load']:.3f} | {st['prepare']:.3f} | {st['draw']:.3f} | "
                         f"{st['write']:.3f} | "
                         f"{c['kernel_seconds']:.3f} | {c['ratio_to_kernel']:.2f} |")
        for c in result["commands"]:
            if "ratio_to_functional_render_median" in c:
                lines += ["", f"`dzsim simulate` over `dzsim render --fidelity functional` at {c['size']}x{c['size']} "
                          f"(medians): {c['ratio_to_functional_render_median']:.2f}x."]
    if result["peers"]:
        lines += ["", "## VTK peer (`--peer vtk`), same process", "",
                  "vtkUnstructuredGridVolumeRayCastMapper on the tetrahedralized grid, offscreen (EGL), the same "
                  "camera and transfer function (host/studies/peer_vtk.py). `first s` builds the mapper's structures; "
                  "its later renders (`VTK warm`) reuse them and redo only the view. Then "
                  f"{repeat} rounds each render the scene three times: dzsim `cold` (exact, all cores, run_scene's "
                  "whole wall time: reading the grid files, the face table and mesh checks, the id table, the camera, "
                  "projection, triangle setup, rasterization, sort and compositing), dzsim `warm` (the same render "
                  "with the resolved hardware config and the view-independent part of prepare kept from an earlier "
                  "one, `run_scene(kept=..., config=...)`, as "
                  "`api.SceneRenderer` renders many views: the camera, projection, triangle setup, rasterization, "
                  "sort and compositing redone; the image is the cold one's bit for bit, checked), and VTK warm, so "
                  "all see the same load. `best` is the fastest of each, `median` the median; each ratio is dzsim s / "
                  "VTK warm s: of the bests, of the medians, and the median of the rounds' own ratios (paired: a "
                  "round's renders see the same load). PSNR: the two images, RGB (VTK's integrator is not SPEC's "
                  "segment model).", "",
                  "| size | tetrahedra | VTK first s | VTK warm s best / median | dzsim cold s best / median | "
                  "cold / VTK: bests, medians, per round | dzsim warm s best / median | "
                  "warm / VTK: bests, medians, per round | PSNR dB |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for v in result["peers"]:
            lines.append(f"| {v['size']}x{v['size']} | {v['tetrahedra']:,} | {v['first_seconds']:.3f} | "
                         f"{v['warm_seconds']:.3f} / {v['warm_seconds_median']:.3f} | "
                         f"{v['dzsim_exact_seconds']:.3f} / {v['dzsim_exact_seconds_median']:.3f} | "
                         f"{v['ratio_dzsim_to_vtk_warm']:.2f}, {v['ratio_dzsim_to_vtk_warm_median']:.2f}, "
                         f"{v['ratio_per_round_median']:.2f} | "
                         f"{v['dzsim_warm_seconds']:.3f} / {v['dzsim_warm_seconds_median']:.3f} | "
                         f"{v['ratio_warm_to_vtk_warm']:.2f}, {v['ratio_warm_to_vtk_warm_median']:.2f}, "
                         f"{v['ratio_warm_per_round_median']:.2f} | {v['psnr_db_against_dzsim']:.1f} |")
    return lines
