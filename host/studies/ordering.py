"""The paper's ordering argument, measured: Double Z ordering time against ray-casting stepping
(`dzsim ordering`, docs/studies.md).

Uselton 1991: "Assume that the work in a ray casting implementation like [Garr90] is roughly
evenly split between the ray stepping from cell to cell and the data interpolation and shading
calculations.  We estimate the time spent generating the front-to-back ordering to be less
than one tenth of its previous value so the time required to produce similar images would be
only slightly more than half that previously required."

For one scene this renders twice and counts:
- the reference ray caster (host.reference.raycast): exit and re-entry tests (stepping), interpolations
  and segments (interpolation and shading);
- the Double Z Item Buffer at a timed fidelity: the unit's simulated seconds for all passes
  including bus transfer and readback (the ordering), and the host's decodes, interpolations
  and segments (host.render.composite counters).
Operation counts become seconds through a CPU cost model (host/studies/presets/cpu1991.toml): the
ray caster and the Double Z host run on the same era's CPU, the ordering on the simulated unit.
"""
from __future__ import annotations

import math
from pathlib import Path

from host.errors import DzsimError
from host.render.run import run_scene
from host.scene.scene import Scene
from microcode.textfile import load_toml

CPU_DIR = Path(__file__).resolve().parent / "presets"


# Every CPU cost model key and its range, inclusive; a user file may give any subset (the rest
# are cpu1991's).
CPU_RANGES = {"flops_per_second": (1e3, 1e18), "flops_per_exit_test": (0.0, 1e9),
              "flops_per_reentry_test": (0.0, 1e9), "flops_per_interpolation": (0.0, 1e9),
              "flops_per_segment": (0.0, 1e9), "flops_per_layer_decode": (0.0, 1e9)}


def load_cpu(spec: str | None = None) -> dict:
    """The CPU cost model: a preset in host/studies/presets or a TOML path; every value checked finite and in range."""
    base = load_toml(CPU_DIR / "cpu1991.toml", "CPU cost model", DzsimError)
    path = CPU_DIR / f"{spec or 'cpu1991'}.toml"
    if spec and not path.exists():
        path = Path(spec)
    user = load_toml(path, "CPU cost model", DzsimError)
    for key, v in user.items():
        if key == "name":
            if not isinstance(v, str):
                raise DzsimError(f"{path}: name = {v!r} should be a string")
            continue
        if key not in CPU_RANGES:
            raise DzsimError(f"{path}: unknown key {key!r}; expected name, {', '.join(CPU_RANGES)}")
        lo, hi = CPU_RANGES[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
            raise DzsimError(f"{path}: {key} = {v!r} should be a finite number in [{lo:g}, {hi:g}]")
    return {**base, **{k: (float(v) if k != "name" else v) for k, v in user.items()}}


def check_ordering_scene(scene: Scene) -> None:
    """The comparison needs the reference ray caster, which steps through the cells of one grid."""
    if scene.is_mixed or scene.is_soup or not scene.grids:
        raise DzsimError(f"{scene.path}: ordering compares the peel with the ray caster, which needs a scene of one "
                         f"grid ([grid] or one [[grids]] table, no surfaces, primitives or overset keys)")


def ordering_comparison(scene: Scene, hw: str | None = None, overrides=(), fidelity: str = "analytic",
                        cpu: dict | None = None) -> dict:
    """Both methods on one scene under the cost model; all times in seconds."""
    check_ordering_scene(scene)
    cpu = cpu or load_cpu()
    rate = float(cpu["flops_per_second"])
    _, ray = run_scene(scene, method="raycast", hw=hw, overrides=overrides, progress=False)
    _, peel = run_scene(scene, fidelity=fidelity, hw=hw, overrides=overrides, progress=False)
    rc = ray["raycast"]
    comp = peel["composite"]
    stepping = (rc["exit_tests"] * cpu["flops_per_exit_test"] +
                rc["reentry_tests"] * cpu["flops_per_reentry_test"]) / rate
    ray_shading = (rc["interpolations"] * cpu["flops_per_interpolation"] +
                   rc["segments"] * cpu["flops_per_segment"]) / rate
    ordering = float(peel.get("frame_seconds", peel["simulated_seconds"]))   # readback included
    decode = comp["layers"] * cpu["flops_per_layer_decode"] / rate
    dz_shading = (comp["interpolations"] * cpu["flops_per_interpolation"] +
                  comp["segments"] * cpu["flops_per_segment"]) / rate
    ray_total = stepping + ray_shading
    dz_total = ordering + decode + dz_shading
    return {
        "scene": scene.path,
        "cpu": cpu.get("name", "cpu"),
        "hardware": peel["hardware"]["name"],
        "fidelity": fidelity,
        "passes": peel["passes"],
        "raycast": {"stepping_seconds": stepping, "interpolation_shading_seconds": ray_shading,
                    "total_seconds": ray_total, "stepping_share": stepping / ray_total if ray_total else 0.0,
                    "counters": rc},
        "double_z": {"ordering_seconds": ordering, "decode_seconds": decode,
                     "interpolation_shading_seconds": dz_shading, "total_seconds": dz_total,
                     "cycles": peel.get("cycles"), "polys_per_second": peel.get("polys_per_second"),
                     "composite": comp},
        "ordering_over_stepping": ordering / stepping if stepping else None,     # None: nothing to compare
        "total_over_raycast": dz_total / ray_total if ray_total else None,
        "total_over_raycast_without_decode": (ordering + dz_shading) / ray_total if ray_total else None,
    }


def describe(r: dict) -> str:
    rc, dz = r["raycast"], r["double_z"]
    return (f"{Path(r['scene']).name}: ray casting {rc['total_seconds']:.3g} s "
            f"(stepping {rc['stepping_share']:.0%} of it); "
            f"Double Z ordering {dz['ordering_seconds']:.3g} s over {r['passes']} passes = "
            f"{_ratio(r['ordering_over_stepping'], '.3f')} of stepping (paper: < 0.1); total "
            f"{dz['total_seconds']:.3g} s = {_ratio(r['total_over_raycast'], '.2f')} of ray casting "
            f"(paper: slightly more than 0.5)")


def _ratio(x, fmt: str) -> str:
    return "n/a (no ray casting work)" if x is None else format(x, fmt)
