"""`dzsim bench`: speed of the simulator itself, written to perf_reports/bench/.

Renders Blunt Fin (from DZSIM_DATA) at several sizes and reports, per size: passes, fragments
tested, the peel's fragments per second of wall time (time inside the unit's passes only),
compositing time and total wall time.  With `--fidelity cycle` it also times the cycle-level
unit on the same scene and gives the cycle/functional wall-time ratio.
"""
from __future__ import annotations

import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from host.driver import build_unit, compositor_for, prepare, resolve_config, resolve_program
from host.errors import DzsimError
from host.faces import decode_rgb
from host.loaders import data_dir
from host.output import OutputSet, write_json
from host.scene import parse_scene

BLUNTFIN = """
[grid]
file = "{data}/bluntfin/bluntfinxyz.bin"
q = "{data}/bluntfin/bluntfinq.bin"
scalar = "density"
[camera]
projection = "perspective"
azimuth = 40.0
elevation = 25.0
fov = 35.0
[transfer]
range = [0.2, 5.0]
points = [[0.0, 0.1, 0.2, 0.8, 0.0], [0.6, 1.0, 0.9, 0.3, 6.0], [1.0, 1.0, 0.2, 0.1, 20.0]]
"""


def _timed_render(scene, fidelity: str) -> dict:
    """fidelity may be 'functional-raster': the functional unit rasterizing every pass (no fragment stream)."""
    config = resolve_config(scene)
    prepared = prepare(scene, config)
    unit = build_unit(prepared, config, resolve_program(scene), fidelity.split("-")[0])
    if fidelity == "functional-raster":
        unit.fragment_cache_limit = 0
    comp = compositor_for(prepared)
    unit.load_faces(prepared.triangles)
    t_unit = t_comp = 0.0
    passes = fragments = 0
    t0 = time.perf_counter()
    while True:
        t = time.perf_counter()
        result = unit.start_pass()
        rgb, stored = unit.read_back()
        t_unit += time.perf_counter() - t
        passes += 1
        fragments += result.fragments
        if not result.modified:
            break
        t = time.perf_counter()
        ids = decode_rgb(rgb)
        comp.add_layer(ids, prepared.camera.denormalize(np.where(ids > 0, unit.depth.decode(stored), 1.0)))
        t_comp += time.perf_counter() - t
    total = time.perf_counter() - t0
    return {"fidelity": fidelity, "passes": passes, "fragments": fragments, "unit_seconds": t_unit,
            "fragments_per_second": fragments / t_unit, "composite_seconds": t_comp, "wall_seconds": total,
            "triangles": int(len(prepared.triangles)), **({"timing": unit.timing_summary()} if fidelity != "functional" else {})}


def run_bench(sizes=(256, 512), fidelities=("functional", "functional-raster"), out_dir: str | Path = "perf_reports/bench",
              repeat: int = 3) -> dict:
    """Render Blunt Fin `repeat` times per size and fidelity; each row is the fastest render (least
    unit time) with the median render's rate beside it, since a shared machine's speed varies.
    Writes OUT/bench.json and OUT/bench.md together (OUT is created when missing)."""
    data = data_dir()
    if not (data / "bluntfin" / "bluntfinxyz.bin").is_file():
        raise DzsimError(f"{data}: Blunt Fin not found; set DZSIM_DATA to the shared data folder")
    out = Path(out_dir)
    with OutputSet() as outs:
        json_path, md_path = outs.files_in(out, ("bench.json", "bench.md"), "--out")
        result = _measure(data, sizes, fidelities, repeat)
        write_json(json_path, result)
        md_path.write_text(_markdown(result, repeat), encoding="utf-8")
    return result


def _measure(data, sizes, fidelities, repeat) -> dict:
    base = parse_scene(BLUNTFIN.format(data=data), "bench-bluntfin.toml", Path.cwd())
    rows = []
    for size in sizes:
        scene = replace(base, camera={**base.camera, "width": size, "height": size})
        _timed_render(replace(scene, camera={**scene.camera, "width": 32, "height": 32}), fidelities[0])  # JIT warm-up
        for fid in fidelities:
            runs = sorted((_timed_render(scene, fid) for _ in range(repeat)), key=lambda r: r["unit_seconds"])
            best = runs[0]
            best["size"] = size
            best["repeats"] = repeat
            best["unit_seconds_all"] = [r["unit_seconds"] for r in runs]
            best["fragments_per_second_median"] = best["fragments"] / float(np.median(best["unit_seconds_all"]))
            rows.append(best)
    result = {"scene": "Blunt Fin 40x32x32, perspective az 40 el 25, z_bits 24, front_to_back",
              "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                          "cores_used": 1},
              "rows": rows}
    func = {r["size"]: r for r in rows if r["fidelity"] == "functional"}
    for r in rows:
        if r["fidelity"] != "functional" and r["size"] in func:
            r["wall_ratio_to_functional"] = r["unit_seconds"] / func[r["size"]]["unit_seconds"]
    return result


def _markdown(result: dict, repeat: int) -> str:
    rows = result["rows"]
    lines = ["# dzsim benchmark: Blunt Fin", "", f"Generated by `dzsim bench` on {time.strftime('%Y-%m-%d')}; "
             "one core (numba kernels are single-threaded). `unit s` is the time inside the unit's passes "
             "(rasterize, compare, write, read back); `frag/s` = fragments tested / unit s. `functional` "
             "rasterizes the frame once into a fragment stream and replays it every pass (same fragments, same "
             "order, same compares); `functional-raster` rasterizes every pass, as the hardware does. Each row is "
             f"the fastest of {repeat} renders; `frag/s median` is the median render's rate (this machine's speed "
             "varies with its neighbours' load).", "",
             "| size | fidelity | passes | fragments | unit s | frag/s | frag/s median | composite s | wall s | "
             "unit s / functional |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['size']}x{r['size']} | {r['fidelity']} | {r['passes']} | {r['fragments']:,} | "
                     f"{r['unit_seconds']:.3f} | {r['fragments_per_second'] / 1e6:.1f} M | "
                     f"{r['fragments_per_second_median'] / 1e6:.1f} M | {r['composite_seconds']:.3f} | "
                     f"{r['wall_seconds']:.3f} | {r.get('wall_ratio_to_functional', '') and format(r['wall_ratio_to_functional'], '.2f')} |")
    return "\n".join(lines) + "\n"
