"""The cycle level's speed with its passes in parallel: `python -m host.studies.bench_cycle [--out DIR] [--repeat N]`.

Simulates the orthographic Blunt Fin at 256x256 (azimuth 30, elevation 20: scenes/bluntfin_ortho.toml
when the tree has it, else `BLUNTFIN_ORTHO`, the grid of scenes/bluntfin.toml) at the cycle level with 1 thread (`CycleUnit`, passes one after another),
with every core (`ParallelCycleUnit` on `ThreadPool(os.cpu_count())`) and, when dask distributed
is installed, on a local Dask cluster of one single-threaded worker process per core; and the
functional level that rasterizes every pass (`functional-raster` of `dzsim bench`).  Reports
simulated fragments per second of the unit's wall time (load, every pass, read-back and, for the
timed levels, the frame's timing, which waits for the workers; compositing excluded), and the
ratio of each cycle figure to the functional-raster time.  Every row is the fastest of `repeat`
runs with the median beside it.  Writes DIR/cycle_parallel.json and DIR/cycle_parallel.md.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from host.studies.bench import _timed_render
from host.render.driver import build_unit, prepare, resolve_config, resolve_program
from host.geometry.loaders import data_dir
from host.render.output import OutputSet, write_json
from host.render.passes import ThreadPool
from host.scene.scene import parse_scene
from hwsim.parallel import ParallelCycleUnit

BLUNTFIN_ORTHO = """
[grid]
file = "{data}/bluntfin/bluntfinxyz.bin"
q = "{data}/bluntfin/bluntfinq.bin"
scalar = "density"
[camera]
projection = "orthographic"
azimuth = 30.0
elevation = 20.0
width = {size}
height = {size}
[transfer]
range = [0.3, 2.0]
colormap = "turbo"
opacity = [[0.0, 10.0], [0.1, 2.0], [0.22, 25.0], [0.32, 0.0], [0.42, 0.0], [0.6, 6.0], [1.0, 12.0]]
[render]
order = "front_to_back"
z_bits = 24
"""


def _timed_cycle(scene, pool) -> dict:
    """One frame at the cycle level: sequential when `pool` is None."""
    config = resolve_config(scene)
    prepared = prepare(scene, config)
    program = resolve_program(scene)
    if pool is None:
        unit = build_unit(prepared, config, program, "cycle")
    else:
        r = scene.render
        unit = ParallelCycleUnit(config, program, prepared.width, prepared.height, r["z_bits"], r["subpixel_bits"],
                                 pool=pool)
    t0 = time.perf_counter()
    unit.load_faces(prepared.triangles)
    passes = fragments = 0
    while True:
        result = unit.start_pass()
        unit.read_back()
        passes += 1
        fragments += result.fragments
        if not result.modified:
            break
    timing = unit.timing_summary()
    seconds = time.perf_counter() - t0
    return {"passes": passes, "fragments": fragments, "unit_seconds": seconds, "cycles": timing["cycles"],
            "cycles_per_pass": [p.cycles for p in unit.passes], "triangles": int(len(prepared.triangles))}


def _best(runs: list[dict], name: str, workers: int) -> dict:
    runs = sorted(runs, key=lambda r: r["unit_seconds"])
    best = dict(runs[0], mode=name, workers=workers, repeats=len(runs),
                unit_seconds_all=[r["unit_seconds"] for r in runs])
    best["fragments_per_second"] = best["fragments"] / best["unit_seconds"]
    best["fragments_per_second_median"] = best["fragments"] / float(np.median(best["unit_seconds_all"]))
    best.pop("cycles_per_pass", None)
    return best


SCENE_FILE = Path(__file__).resolve().parents[2] / "scenes" / "bluntfin_ortho.toml"


def _scene(size: int):
    """scenes/bluntfin_ortho.toml at size x size when the tree has it, else the same view from BLUNTFIN_ORTHO."""
    if SCENE_FILE.is_file():
        from dataclasses import replace
        from host.scene.scene import load_scene
        scene = load_scene(str(SCENE_FILE))
        return replace(scene, camera={**scene.camera, "width": size, "height": size})
    return parse_scene(BLUNTFIN_ORTHO.format(data=data_dir(), size=size), "bench-bluntfin-ortho.toml", Path.cwd())


def _pooled(scene, pool, repeat: int, sequential: dict, name: str, workers: int) -> dict:
    """The best of `repeat` frames on `pool` (closed after), each checked against the sequential run's cycles."""
    try:
        runs = [_timed_cycle(scene, pool) for _ in range(repeat)]
    finally:
        pool.close()
    if any(r["cycles_per_pass"] != sequential["cycles_per_pass"] for r in runs):
        raise RuntimeError(f"{name}: cycles differ from the sequential run (a bug)")
    return _best(runs, name, workers)


def measure(size: int = 256, repeat: int = 3) -> dict:
    scene = _scene(size)
    cores = os.cpu_count() or 1
    small = _scene(32)
    _timed_render(small, "functional-raster")                 # JIT warm-up (numba cache loads)
    _timed_cycle(small, None)
    rows = []
    raster = [_timed_render(scene, "functional-raster") for _ in range(repeat)]
    rows.append(_best([{k: r[k] for k in ("passes", "fragments", "unit_seconds", "triangles")} for r in raster],
                      "functional-raster", 1))
    seq = [_timed_cycle(scene, None) for _ in range(repeat)]
    rows.append(_best(seq, "cycle", 1))
    rows.append(_pooled(scene, ThreadPool(cores), repeat, seq[0], "cycle, threads", cores))
    try:
        import distributed
    except ImportError:
        distributed = None
    if distributed is not None:
        from host.render.passes import DaskPool
        with distributed.LocalCluster(n_workers=cores, processes=True, threads_per_worker=1,
                                      dashboard_address=":0") as cluster:
            rows.append(_pooled(scene, DaskPool(cluster.scheduler_address), repeat, seq[0],
                                "cycle, Dask LocalCluster", cores))
    raster_s = rows[0]["unit_seconds"]
    for r in rows[1:]:
        r["ratio_to_functional_raster"] = r["unit_seconds"] / raster_s
    return {"scene": f"Blunt Fin 40x32x32, orthographic az 30 el 20, {size}x{size} "
                     f"({SCENE_FILE.name if SCENE_FILE.is_file() else 'host.studies.bench_cycle.BLUNTFIN_ORTHO'})",
            "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                        "cores": cores, "load_average": os.getloadavg()},
            "rows": rows}


def markdown(result: dict) -> str:
    lines = ["# dzsim benchmark: the cycle level's passes in parallel", "",
             f"Generated by `python -m host.studies.bench_cycle` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{result['scene']}; {result['machine']['cores']} cores, load average at the end "
             f"{', '.join(f'{x:.2f}' for x in result['machine']['load_average'])} (a shared machine: wall times are "
             "noisy). `unit s`: load, every pass, read-back and the frame's timing (which waits for the workers); "
             "compositing excluded. `frag/s` = simulated fragments / unit s. Each row is the fastest of its repeats; "
             "`median` is the median run's rate. Cycles are checked equal to the sequential run's on every run.", "",
             "| mode | workers | passes | fragments | unit s | frag/s | frag/s median | unit s / functional-raster |",
             "|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        ratio = r.get("ratio_to_functional_raster")
        lines.append(f"| {r['mode']} | {r['workers']} | {r['passes']} | {r['fragments']:,} | {r['unit_seconds']:.3f} | "
                     f"{r['fragments_per_second'] / 1e6:.1f} M | {r['fragments_per_second_median'] / 1e6:.1f} M | "
                     f"{'' if ratio is None else format(ratio, '.2f')} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m host.studies.bench_cycle", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="perf_reports/bench", help="output folder")
    p.add_argument("--size", type=int, default=256, help="image side (default 256)")
    p.add_argument("--repeat", type=int, default=3, help="runs per mode (default 3)")
    a = p.parse_args(argv)
    if not 1 <= a.repeat <= 100 or not 8 <= a.size <= 2048:
        print("bench_cycle: --repeat 1 to 100, --size 8 to 2048", file=sys.stderr)
        return 2
    with OutputSet() as outs:
        json_path, md_path = outs.files_in(Path(a.out), ("cycle_parallel.json", "cycle_parallel.md"), "--out")
        result = measure(a.size, a.repeat)
        write_json(json_path, result)
        md_path.write_text(markdown(result), encoding="utf-8")
    sys.stdout.write(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
