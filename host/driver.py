"""The host driver: prepare a scene's faces, stream them to the unit pass by pass, read back,
decode ids and hand each layer to the compositor.

The driver talks to the unit only through `hwsim.unit.Unit` (load_faces, start_pass,
read_back), so every fidelity level is driven the same way.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from host.camera import Camera, make_camera
from host.composite import Compositor
from host.errors import DzsimError
from host.faces import FaceTable, check_face_ids, check_id_capacity, decode_rgb, grid_faces, merge_tables
from host.loaders import load_grid, scene_scalars
from host.meshcheck import check_grids
from host.scene import Scene
from host.transfer import data_range
from hwsim.config import HardwareConfig, load_config
from hwsim.setup import MAX_IMAGE_SIDE, TRIANGLE_DTYPE
from hwsim.unit import PassResult, Unit, make_unit
from microcode.assembler import Program, builtin_program, load_program


@dataclass(frozen=True)
class Prepared:
    """A scene made ready for the unit: faces, node scalars, camera and screen-space triangles."""

    scene: Scene
    faces: FaceTable | None          # None for the triangle soup (no cells)
    scalar: np.ndarray | None
    camera: Camera | None
    triangles: np.ndarray            # TRIANGLE_DTYPE, in id order
    transfer_lo: float
    transfer_hi: float
    transfer_points: np.ndarray      # (P, 5)
    transfer_range_from: str = "scene"      # how lo, hi were chosen: scene | minmax | percentile P-Q
    cell_scalar: np.ndarray | None = None    # (n_cells,) when the scalar is a VTK cell array
    mesh_warnings: tuple[str, ...] = ()      # host.meshcheck findings, already printed on stderr

    @property
    def width(self) -> int:
        return self.scene.camera["width"]

    @property
    def height(self) -> int:
        return self.scene.camera["height"]


def screen_triangles(faces: FaceTable, camera: Camera) -> np.ndarray:
    """The faces' triangles projected to the screen, as the unit's TRIANGLE_DTYPE records, in id order
    (`FaceTable.triangles`)."""
    x, y, z = camera.project(faces.nodes)
    n_tri = (faces.tri_nodes[:, :, 0] >= 0) & faces.valid[:, None]
    out = np.empty(int(n_tri.sum()), TRIANGLE_DTYPE)
    _gather_triangles(faces.valid, faces.tri_nodes, x, y, z, out["x"], out["y"], out["z"], out["id"])
    return out


@njit(cache=True)
def _gather_triangles(valid, tri_nodes, x, y, z, out_x, out_y, out_z, out_id):
    """Into the record array's field views (strided): each valid face's triangles, in id order."""
    n = 0
    for f in range(valid.shape[0]):
        if not valid[f]:
            continue
        for k in range(2):
            if tri_nodes[f, k, 0] < 0:
                continue
            for v in range(3):
                node = tri_nodes[f, k, v]
                out_x[n, v], out_y[n, v], out_z[n, v] = x[node], y[node], z[node]
            out_id[n] = f
            n += 1


def prepare(scene: Scene, config: HardwareConfig) -> Prepared:
    """Load grids, number faces, place the camera and project every face (SPEC §1-§4)."""
    cam = scene.camera
    if scene.is_soup:
        from host.synthetic import make_triangle_soup
        tris = make_triangle_soup(scene.grids[0].keys, scene.grids[0].where, cam["width"], cam["height"])
        check_id_capacity(int(tris["id"].max(initial=0)), int(config.get("memory.id_bits")), scene.path)
        return Prepared(scene, None, None, None, tris, 0.0, 1.0, np.array(scene.transfer_points), "default")
    grids = [load_grid(spec) for spec in scene.grids]
    check_face_ids(grids)
    tables = [grid_faces(g) for g in grids]
    faces = merge_tables(tables)
    if faces.n_faces == 0:
        raise DzsimError(f"{scene.path}: the grid has no faces to draw")
    check_id_capacity(faces.max_id, int(config.get("memory.id_bits")), scene.path)
    scalar, cell_scalar = scene_scalars(grids, scene.grids)
    camera = make_camera(faces.nodes, cam["projection"], cam["azimuth"], cam["elevation"], cam["fov"],
                         cam["width"], cam["height"], scene.render["depth_margin"],
                         f"{Path(scene.path).name} [render]", cam["zoom"])
    lo, hi, how = data_range(scene, scalar if cell_scalar is None else cell_scalar)
    notes = check_grids(grids, tables, [spec.where for spec in scene.grids])
    return Prepared(scene, faces, scalar, camera, screen_triangles(faces, camera), lo, hi,
                    np.array(scene.transfer_points, np.float64), how, cell_scalar, notes)


def resolve_program(scene: Scene) -> Program:
    """[render] program: double_z (in the scene's order), classic, or a path to a .mc file."""
    name, order = scene.render["program"], scene.render["order"]
    if name == "double_z":
        return builtin_program(f"double_z_{order}")
    if name == "classic":
        return builtin_program("classic")
    prog = load_program(name)
    if prog.reads_previous_z and prog.order != order:
        raise DzsimError(f"{name}: the program is written for .order {prog.order} but the scene's "
                         f"[render] order is {order}")
    return prog


def resolve_config(scene: Scene, hw: str | None = None, overrides=()) -> HardwareConfig:
    """--hw beats the scene's [hardware] config; the default is the ws1991 preset."""
    spec = hw or scene.hardware
    base = None if hw else scene.base_dir
    return load_config(spec, list(overrides), base_dir=base, where=f"{Path(scene.path).name} [hardware]")


def build_unit(prepared: Prepared, config: HardwareConfig, program: Program, fidelity: str) -> Unit:
    r = prepared.scene.render
    if max(prepared.width, prepared.height) > MAX_IMAGE_SIDE:
        raise DzsimError(f"image side should be at most {MAX_IMAGE_SIDE} pixels")
    return make_unit(fidelity, config, program, prepared.width, prepared.height, r["z_bits"], r["subpixel_bits"])


def compositor_for(prepared: Prepared) -> Compositor | None:
    if prepared.faces is None:
        return None
    origin, direction = prepared.camera.rays()
    r = prepared.scene.render
    return Compositor(prepared.faces, prepared.scalar, prepared.transfer_points, prepared.transfer_lo,
                      prepared.transfer_hi, 2.0 * prepared.camera.radius, origin, direction,
                      r["thickness"] == "exact", r["order"] == "front_to_back", prepared.cell_scalar)


class Progress:
    """One status line on stderr for long runs (only when stderr is a terminal)."""

    def __init__(self, label: str, enabled: bool | None = None):
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.label, self.t0 = label, time.perf_counter()

    def update(self, text: str) -> None:
        if self.enabled:
            sys.stderr.write(f"\r{self.label}: {text}  [{time.perf_counter() - self.t0:.1f} s]\x1b[K")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def run_peel(prepared: Prepared, unit: Unit, compositor: Compositor | None = None, on_layer=None,
             progress: Progress | None = None) -> list[PassResult]:
    """The seed's while loop: passes until one writes nothing (or one pass for a non-peeling program).

    `on_layer(k, ids, z)` receives every pass's decoded ids and normalized z (1 where none),
    the last, empty pass included.
    """
    unit.load_faces(prepared.triangles)
    peels = unit.program.reads_previous_z
    max_passes = len(prepared.triangles) + 2
    passes: list[PassResult] = []
    while True:
        result = unit.start_pass()
        passes.append(result)
        rgb, stored = unit.read_back()
        ids = decode_rgb(rgb)
        z = np.where(ids > 0, unit.depth.decode(stored), 1.0)
        if on_layer is not None:
            on_layer(result.index, ids, z)
        if progress is not None:
            progress.update(f"pass {result.index + 1}, {result.fragments:,} fragments, {result.z_writes:,} written")
        if not result.modified or not peels:
            break
        if compositor is not None:
            compositor.add_layer(ids, prepared.camera.denormalize(z))
        if len(passes) >= max_passes:
            raise DzsimError(f"program {unit.program.source}: still writing after {max_passes} passes; a peeling "
                             f"program must only write depths strictly behind previous_Z")
    return passes


def run_sorted(prepared: Prepared, unit, compositor: Compositor | None = None, on_layer=None,
               progress: Progress | None = None) -> list[PassResult]:
    """The exact fast path on a `hwsim.layers.LayersUnit`: rasterize once, sort every pixel's fragments,
    composite each pixel's whole list in one kernel (`Compositor.add_lists`), no per-pass work.

    Same passes, layers and image as `run_peel` on the unit, bit for bit: the layers are the peel's
    and the compositor folds them per pixel in the same order with the same arithmetic.  Only with
    `on_layer` (layer dumps) are the passes' buffers filled, from the sorted lists.
    """
    unit.load_faces(prepared.triangles)
    if on_layer is not None:
        passes = run_peel(prepared, unit, None, on_layer, progress)
    else:
        passes = unit.pass_results()
    if compositor is not None:
        start, layers, stored, face = unit.layer_lists()
        compositor.add_lists(start, layers, face, prepared.camera.denormalize(unit.depth.decode(stored)))
    if progress is not None:
        progress.update(f"{len(passes)} passes from one sort, {unit.fragments_per_pass:,} fragments")
    return passes
