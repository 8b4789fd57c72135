"""Generated workload x preset x knob cases for checking the analytic level against the cycle level.

`cases(n, seed)` draws `n` cases from a seeded generator: a workload (triangle soups of 2 to 1000
pixels per triangle, warped boxes and spherical shells projected at a random view, tetrahedralized
boxes), a preset, a program and at most one `--set` change of a bank, raster-unit or FIFO knob.
`run_case(case, fidelity)` draws the whole peel at that level and returns the unit.
Used by tests/test_analytic.py (a seeded subset in CI, the whole sweep marked slow).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from host.render.camera import make_camera
from host.render.driver import run_peel
from host.faces.table import face_table
from host.geometry.synthetic import spherical_shell, triangle_soup, warped_box, warped_box_tets
from hwsim.config import load_config
from hwsim.setup import TRIANGLE_DTYPE
from hwsim.unit import make_unit
from microcode.assembler import builtin_program

PRESETS = ("ws1991", "ws1991_microcoded", "modern")
PROGRAMS = ("classic", "double_z_front_to_back", "double_z_back_to_front")
KNOBS = {
    "memory.banks_x": (1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 32),
    "memory.banks_y": (1, 2, 3, 4, 8, 16),
    "memory.shared_banks": ("true", "false"),
    "zunit.raster_units": (1, 2, 3, 4, 5, 6, 8),
    "host.command_fifo_depth": (1, 2, 4, 64),
    "setup.fifo_depth": (1, 2, 4, 32),
    "span_gen.fifo_depth": (1, 2, 4, 32),
    "zunit.fragment_fifo_depth": (1, 2, 4, 32),
}
SIZE = 64               # image side of the generated cases (pixels)


@dataclass(frozen=True)
class Case:
    workload: tuple         # ("soup", count, pixels, seed) | ("box" | "shell" | "tets", dims, azimuth, elevation)
    preset: str
    program: str
    sets: tuple             # ("key=value",) or ()

    def __str__(self):
        w = "-".join(str(x) for x in self.workload)
        return f"{w}/{self.preset}/{self.program}/{','.join(self.sets) or 'default'}"


def project(grid, azimuth, elevation, size):
    """Every face of a grid as the host projects it: triangles for the unit (TRIANGLE_DTYPE)."""
    table = face_table([grid])
    cam = make_camera(table.nodes, width=size, height=size, azimuth=azimuth, elevation=elevation)
    x, y, z = cam.project(table.nodes)
    nodes, ids = table.triangles()
    tris = np.empty(len(ids), TRIANGLE_DTYPE)
    tris["x"], tris["y"], tris["z"], tris["id"] = x[nodes], y[nodes], z[nodes], ids
    return tris


@lru_cache(maxsize=64)
def triangles(workload: tuple, size: int = SIZE) -> np.ndarray:
    """The triangles of a workload description (cached: cases share workloads)."""
    kind = workload[0]
    if kind == "soup":
        _, count, pixels, seed = workload
        soup = triangle_soup(count=count, pixels=pixels, width=size, height=size, seed=seed)
        tris = np.zeros(len(soup), TRIANGLE_DTYPE)
        for k in ("x", "y", "z", "id"):
            tris[k] = soup[k]
        return tris
    _, dims, azimuth, elevation = workload
    grid = {"box": warped_box, "shell": spherical_shell, "tets": warped_box_tets}[kind](dims)
    return project(grid, azimuth, elevation, size)


def _workload(rng) -> tuple:
    kind = rng.choice(["soup", "soup", "box", "shell", "tets"])
    if kind == "soup":
        pixels = float(rng.choice([2, 5, 12, 30, 50, 120, 300, 1000]))
        depth = float(rng.uniform(0.5, 4.0))          # mean depth complexity
        count = int(max(4, min(1500, depth * SIZE * SIZE / pixels)))
        return ("soup", count, pixels, int(rng.integers(1, 1000)))
    az, el = float(rng.uniform(0, 360)), float(rng.uniform(-60, 60))
    if kind == "box":
        n = int(rng.integers(3, 9))
        return ("box", (n, n, int(rng.integers(3, 9))), az, el)
    if kind == "shell":
        return ("shell", (int(rng.integers(3, 6)), int(rng.integers(9, 17)), int(rng.integers(5, 9))), az, el)
    n = int(rng.integers(3, 6))
    return ("tets", (n, n, n), az, el)


def cases(n: int, seed: int = 9) -> list[Case]:
    """`n` cases: every preset in turn, a random workload and program, a knob change on 3 of 4."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        preset = PRESETS[k % len(PRESETS)]
        program = str(rng.choice(PROGRAMS))
        sets: tuple = ()
        if rng.uniform() < 0.75:
            key = str(rng.choice(list(KNOBS)))
            sets = (f"{key}={rng.choice(KNOBS[key])}",)
        out.append(Case(_workload(rng), preset, program, sets))
    return out


def _deep_workload(rng) -> tuple:
    """A workload of many passes at DEEP_SIZE: warped boxes, shells and tetrahedralized boxes seen along a
    random direction, or soups of high depth complexity."""
    kind = rng.choice(["soup", "box", "box", "shell", "tets"])
    if kind == "soup":
        pixels = float(rng.choice([5, 12, 30, 50, 120]))
        depth = float(rng.uniform(8.0, 24.0))
        return ("soup", int(min(3000, depth * DEEP_SIZE * DEEP_SIZE / pixels)), pixels, int(rng.integers(1, 1000)))
    az, el = float(rng.uniform(0, 360)), float(rng.uniform(-60, 60))
    if kind == "box":
        return ("box", tuple(int(v) for v in rng.integers(8, 19, 3)), az, el)
    if kind == "shell":
        return ("shell", (int(rng.integers(6, 11)), int(rng.integers(17, 33)), int(rng.integers(9, 17))), az, el)
    n = int(rng.integers(6, 10))
    return ("tets", (n, n, n), az, el)


DEEP_SIZE = 40          # image side of the deep cases (pixels)


def deep_cases(n: int, seed: int = 19) -> list[Case]:
    """`n` cases of many passes (the sampled level's test): every preset in turn, a double-Z program, a deep
    workload (`_deep_workload`) and a knob change on 3 of 4."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        program = str(rng.choice(PROGRAMS[1:]))
        sets: tuple = ()
        if rng.uniform() < 0.75:
            key = str(rng.choice(list(KNOBS)))
            sets = (f"{key}={rng.choice(KNOBS[key])}",)
        out.append(Case(_deep_workload(rng), PRESETS[k % len(PRESETS)], program, sets))
    return out


def run_case(case: Case, fidelity: str, **unit_attrs):
    """The unit at `fidelity` after drawing the case's whole peel (at most 64 passes)."""
    cfg = load_config(case.preset, list(case.sets))
    program = builtin_program(case.program)
    unit = make_unit(fidelity, cfg, program, SIZE, SIZE, 24)
    for k, v in unit_attrs.items():
        setattr(unit, k, v)
    run_peel(unit, triangles(case.workload), stop_after=64)
    return unit
