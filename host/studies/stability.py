"""The stability cases (where methods fail), runnable outside the tests for the report.

Each case builds a scene in a temporary folder, renders it with the peel (float, 24- and 16-bit
z) and the reference ray caster, and records: PSNR of each against the float-z, exact-thickness
peel, fragments the strict compare dropped as ties (layers level, 16-bit), whether every pixel is
finite, and the outcome: "ok", or the one-line error for cases that must be errors.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from host.errors import DzsimError
from host.geometry.loaders import data_dir as shared_data_dir
from host.geometry.plot3d import write_plot3d
from host.geometry.synthetic import box_nodes
from host.render.output import psnr
from host.render.run import run_scene
from host.scene.scene import parse_scene

TRANSFER = '[transfer]\npoints = [[0.0, 0.2, 0.4, 0.9, 2.0], [1.0, 1.0, 0.6, 0.2, 6.0]]\n'


def _camera(**kw) -> str:
    cam = {**dict(projection="orthographic", azimuth=30.0, elevation=25.0, width=48, height=48), **kw}
    return "[camera]\n" + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in cam.items())


def _file_case(folder: Path, xyz, dims, iblank=None, **cam) -> tuple[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    write_plot3d(folder / "g.bin", xyz, dims, iblank)
    return '[grid]\nfile = "g.bin"\nscalar = "x"\n' + _camera(**cam) + TRANSFER, folder


def cases(folder: Path, data_dir: Path | None = None) -> dict[str, tuple[str, Path]]:
    """(scene text, its folder) by case name; the files they need are written under `folder`."""
    out = {}
    box5 = '[grid]\nsynthetic = "warped_box"\ndims = [5, 5, 5]\n'
    out["coincident grids (every face tied)"] = (box5.replace("[grid]", "[[grids]]") * 2 + _camera() + TRANSFER +
                                                  "[render]\ndiscard_irrelevant = false\n", folder)
    thin = box_nodes((4, 4, 6))
    thin[:, 2] = np.where(thin[:, 2] >= 3, thin[:, 2] - 1 + 5e-6, thin[:, 2])
    out["cells thinner than one Z step"] = _file_case(folder / "thin", thin, (4, 4, 6), azimuth=10.0, elevation=60.0)
    out["hole and concave boundary (C shell)"] = ('[grid]\nsynthetic = "spherical_shell"\ndims = [5, 19, 9]\n'
                                                 'sweep = 270.0\n' + _camera(projection="perspective") + TRANSFER,
                                                 folder)
    out["perspective, eye close (fov 150)"] = _file_case(folder / "eye", box_nodes((5, 5, 5)), (5, 5, 5),
                                                         projection="perspective", fov=150.0)
    flat = box_nodes((5, 4, 4))
    flat[:, 0] = np.where(flat[:, 0] >= 3, flat[:, 0] - 1, flat[:, 0])
    out["zero-volume cells"] = _file_case(folder / "flat", flat, (5, 4, 4))
    out["single cell"] = _file_case(folder / "one", box_nodes((2, 2, 2)), (2, 2, 2), azimuth=0.0, elevation=0.0)
    out["every cell blanked (empty)"] = _file_case(folder / "blank", box_nodes((4, 4, 4)), (4, 4, 4), np.zeros(64, int))
    inv = box_nodes((4, 4, 4))
    i = np.arange(len(inv)) % 4
    inv[i == 1, 0], inv[i == 2, 0] = 2.0, 1.0
    out["inverted cells (must be an error)"] = _file_case(folder / "inv", inv, (4, 4, 4))
    out["ids past the id buffer (must be an error)"] = (box5.replace("5, 5, 5", "9, 9, 9") + _camera() +
                                                         '[hardware]\nconfig = "narrow.toml"\n', folder)
    (folder / "narrow.toml").write_text('base = "ws1991"\n[memory]\nid_bits = 8\n')
    if data_dir is not None and (data_dir / "oxygen_post" / "post.vtk").is_file():
        out["tetrahedral seam defect (post.vtk)"] = (f'[grid]\nfile = "{data_dir}/oxygen_post/post.vtk"\n'
                                                     f'scalar = "Pressure"\n' + _camera() + TRANSFER, folder)
    return out


def run_cases(data_dir: Path | None = None) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, (text, folder) in cases(Path(tmp), data_dir or shared_data_dir()).items():
            row = {"case": name}
            try:
                scene = parse_scene(text, str(folder / "case.toml"))
                ref, _ = run_scene(scene.with_render(z_bits="float", thickness="exact"), progress=False)
                peel, _ = run_scene(scene.with_render(z_bits="float"), progress=False)
                ray, _ = run_scene(scene.with_render(z_bits="float"), method="raycast", progress=False)
                p24, _ = run_scene(scene.with_render(z_bits=24), progress=False)
                p16, s16 = run_scene(scene.with_render(z_bits=16), fidelity="layers", progress=False)
                row.update(psnr_float_vs_ray=f"{psnr(peel, ray):.1f}", psnr_24=f"{psnr(ref, p24):.1f}",
                           psnr_16=f"{psnr(ref, p16):.1f}", dropped_ties_16=s16.get("dropped_ties", 0),
                           finite=bool(all(np.isfinite(x).all() for x in (ref, peel, ray, p24, p16))), outcome="ok")
            except DzsimError as e:
                row.update(psnr_float_vs_ray="-", psnr_24="-", psnr_16="-", dropped_ties_16="-", finite="-",
                           outcome=f"error: {str(e).split(': ', 1)[-1][:90]}")
            rows.append(row)
    return rows
