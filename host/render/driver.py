"""The host driver: prepare a scene's faces, stream them to the unit pass by pass, read back,
decode ids and hand each layer to the compositor.

The driver talks to the unit only through `hwsim.unit.Unit` (load_faces, start_pass,
read_back), so every fidelity level is driven the same way.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, replace
from functools import cached_property, partial
from pathlib import Path

import numpy as np
from numba import prange

from host import budget
from host.errors import DzsimError
from host.faces.ids import IdTable, id_table, relevant_ids
from host.faces.overset import apply_priority
from host.faces.table import FaceTable, check_id_capacity, decode_rgb
from host.geometry.fields import node_scalar
from host.geometry.grid import bounds, norm3
from host.geometry.loaders import load_grid_uses, scene_scalars
from host.geometry.synthetic import make_triangle_soup
from host.render.camera import Camera, make_camera
from host.render.composite import Compositor, GridCompositor, LayerDepth
from host.render.mixed import MixedCompositor
from host.scene.scene import Scene
from host.scene.transfer import data_range
from hwsim.config import HardwareConfig, load_config
from hwsim.kernels import parallel_kernel
from hwsim.parallel import ParallelCycleUnit
from hwsim.setup import ITEM_BLOCK, MAX_IMAGE_SIDE, TRIANGLE_DTYPE
from hwsim.unit import PassResult, Unit, make_unit
from hwsim.zunit import DepthFormat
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
    mesh_warnings: tuple[str, ...] = ()      # host.faces.meshcheck findings, already printed on stderr
    ids: IdTable | None = None               # the scene's one id table (None for the triangle soup)
    total_faces: int = 0                     # ids before discarding irrelevant grid faces

    @property
    def width(self) -> int:
        return self.scene.camera["width"]

    @property
    def height(self) -> int:
        return self.scene.camera["height"]

    @property
    def discarded(self) -> int:
        """Irrelevant grid faces not streamed (`[render] discard_irrelevant`)."""
        return self.total_faces - (self.faces.n_faces if self.faces is not None else 0)

    @cached_property
    def diagonal(self) -> float:
        """The grids' bounding-box diagonal (every node's when the scene has no grid): the mixed compositor's D."""
        nodes = self.faces.nodes[:self.ids.grid_nodes] if self.ids.grid_nodes else self.faces.nodes
        lo, hi = bounds(nodes)
        return norm3(hi - lo)


def screen_triangles(faces: FaceTable, camera: Camera) -> np.ndarray:
    """The faces' triangles projected to the screen, as the unit's TRIANGLE_DTYPE records, in id order
    (`FaceTable.triangles`)."""
    x, y, z = camera.project(faces.nodes)
    first = _triangle_offsets(faces.valid, faces.tri_nodes)
    out = np.empty(int(first[-1]), TRIANGLE_DTYPE)
    _gather_triangles(faces.valid, faces.tri_nodes, first, x, y, z, out["x"], out["y"], out["z"], out["id"])
    return out


@parallel_kernel
def _triangle_offsets(valid, tri_nodes):
    """(blocks + 1,): the first output triangle of each block of ITEM_BLOCK face ids, then the total."""
    n_blocks = (valid.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK
    first = np.empty(n_blocks + 1, np.int64)
    first[0] = 0
    for blk in prange(n_blocks):
        n = 0
        for f in range(blk * ITEM_BLOCK, min(valid.shape[0], (blk + 1) * ITEM_BLOCK)):
            if valid[f]:
                n += (1 if tri_nodes[f, 0, 0] >= 0 else 0) + (1 if tri_nodes[f, 1, 0] >= 0 else 0)
        first[blk + 1] = n
    for blk in range(n_blocks):
        first[blk + 1] += first[blk]
    return first


@parallel_kernel
def _gather_triangles(valid, tri_nodes, first, x, y, z, out_x, out_y, out_z, out_id):
    """Into the record array's field views (strided): each valid face's triangles, in id order, block by
    block of ITEM_BLOCK ids from `_triangle_offsets`."""
    for blk in prange(first.shape[0] - 1):
        n = first[blk]
        for f in range(blk * ITEM_BLOCK, min(valid.shape[0], (blk + 1) * ITEM_BLOCK)):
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


@dataclass(frozen=True)
class Loaded:
    """The view-independent part of `prepare`, kept to render other views of the same scene
    (`view`, `run_scene(kept=...)`, `host.api.SceneRenderer`): the loaded grids' one id table with its
    mesh checks, the streamed faces and the scalars.  Nothing in it depends on the [camera] table."""

    scene: Scene
    id_bits: int                             # memory.id_bits the table was checked against
    faces: FaceTable | None = None           # the streamed faces (None for the triangle soup)
    scalar: np.ndarray | None = None
    transfer_lo: float = 0.0
    transfer_hi: float = 1.0
    transfer_range_from: str = "default"
    cell_scalar: np.ndarray | None = None
    ids: IdTable | None = None

    def check_scene(self, scene: Scene, id_bits: int) -> None:
        """A one-line error unless `scene` is this one with, at most, another [camera] table."""
        if replace(scene, camera=self.scene.camera) != self.scene or id_bits != self.id_bits:
            raise DzsimError(f"{scene.path}: the kept scene data are for {self.scene.path} with other grids, "
                             f"transfer, render or memory.id_bits settings; only the [camera] table may differ")


def prepare(scene: Scene, config: HardwareConfig) -> Prepared:
    """Load grids, build the scene's one id table, place the camera and project every streamed face
    (SPEC §1-§4; README "Additional uses" for the mixed scenes' ids, overset priority and discarding):
    `view(load(scene, config))`."""
    return view(load(scene, config))


def load(scene: Scene, config: HardwareConfig) -> Loaded:
    """The view-independent part of `prepare`: load grids, build the one id table (mesh checks,
    overset priority, discarding) and the node scalars and transfer range.

    A scene of one grid is the table's simplest case: its faces only, nothing discarded."""
    id_bits = int(config.get("memory.id_bits"))
    if scene.is_soup:
        return Loaded(scene, id_bits)
    loaded = [load_grid_uses(spec) for spec in scene.grids]
    grids = [g for g, _ in loaded]
    ids = id_table(scene, grids, [ib for _, ib in loaded], id_bits)
    table = ids.table
    if table.n_faces == 0:
        what = "the scene has no faces or polygons to draw" if scene.is_mixed else "the grid has no faces to draw"
        raise DzsimError(f"{scene.path}: {what}")
    check_id_capacity(table.max_id, id_bits, scene.path)
    apply_priority(ids)
    discard = scene.is_mixed and scene.discard_irrelevant
    ids.streamed = relevant_ids(ids) if discard else table.valid.copy()
    streamed = replace(table, valid=ids.streamed) if discard else table
    if scene.is_mixed:
        scalar = np.concatenate([node_scalar(g, s.scalar, s.where) for g, s in zip(grids, scene.grids)]
                                or [np.zeros(0)])
        cell_scalar = None
        lo, hi, how = data_range(scene, scalar)
        scalar = np.concatenate([scalar, np.zeros(len(table.nodes) - len(scalar))])
    else:
        scalar, cell_scalar = scene_scalars(grids, scene.grids)
        lo, hi, how = data_range(scene, scalar if cell_scalar is None else cell_scalar)
    return Loaded(scene, id_bits, streamed, scalar, lo, hi, how, cell_scalar, ids)


def view(kept: Loaded, camera: dict | None = None) -> Prepared:
    """The view-dependent part of `prepare`: place the camera (`camera`, a checked [camera] table;
    None: the kept scene's) and project every streamed face; the triangle soup is made at the image's size."""
    scene = kept.scene if camera is None else replace(kept.scene, camera=camera)
    cam = scene.camera
    if scene.is_soup:
        tris = make_triangle_soup(scene.grids[0].keys, scene.grids[0].where, cam["width"], cam["height"])
        check_id_capacity(int(tris["id"].max(initial=0)), kept.id_bits, scene.path)
        return Prepared(scene, None, None, None, tris, 0.0, 1.0, np.array(scene.transfer_points), "default")
    table = kept.ids.table
    placed = make_camera(table.nodes, cam["projection"], cam["azimuth"], cam["elevation"], cam["fov"],
                         cam["width"], cam["height"], scene.render["depth_margin"],
                         f"{Path(scene.path).name} [render]", cam["zoom"])
    return Prepared(scene, kept.faces, kept.scalar, placed, screen_triangles(kept.faces, placed), kept.transfer_lo,
                    kept.transfer_hi, np.array(scene.transfer_points, np.float64), kept.transfer_range_from,
                    kept.cell_scalar, kept.ids.mesh_warnings, kept.ids, table.n_faces)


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


def build_unit(prepared: Prepared, config: HardwareConfig, program: Program, fidelity: str, pool=None) -> Unit:
    """The unit at `fidelity`; with a `pool` (host.render.passes) the cycle level with its passes on the
    pool's workers (hwsim.parallel.ParallelCycleUnit), or the sampled level with its sampled passes there."""
    r = prepared.scene.render
    if max(prepared.width, prepared.height) > MAX_IMAGE_SIDE:
        raise DzsimError(f"image side should be at most {MAX_IMAGE_SIDE} pixels")
    if pool is not None and fidelity == "cycle":
        unit = ParallelCycleUnit(config, program, prepared.width, prepared.height, r["z_bits"], r["subpixel_bits"],
                                 pool=pool)
    else:
        unit = make_unit(fidelity, config, program, prepared.width, prepared.height, r["z_bits"], r["subpixel_bits"])
        if pool is not None:
            unit.pool = pool
    unit.memory_check = partial(budget.check, Path(prepared.scene.path).name)       # picklable for a pool
    return unit


def compositor_for(prepared: Prepared) -> Compositor | None:
    """The scene's `Compositor`: the single-grid one (SPEC §5), the mixed-scene one (README "Additional
    uses"), or None for the triangle soup."""
    if prepared.faces is None:
        return None
    r = prepared.scene.render
    depth = LayerDepth(DepthFormat.parse(r["z_bits"]), prepared.camera)
    if prepared.scene.is_mixed:
        return MixedCompositor(prepared, depth, r["order"] == "back_to_front")
    origin, direction = prepared.camera.rays()
    return GridCompositor(prepared.faces, prepared.scalar, prepared.transfer_points, prepared.transfer_lo,
                          prepared.transfer_hi, 2.0 * prepared.camera.radius, origin, direction,
                          r["thickness"] == "exact", r["order"] == "front_to_back", depth, prepared.cell_scalar)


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


@dataclass
class PassClock:
    """Wall time a peel spends: loading the faces, inside start_pass (the pass), start_pass + read_back
    (the unit), and in decoding and compositing the layers (`dzsim bench`)."""

    load_seconds: float = 0.0
    pass_seconds: float = 0.0
    unit_seconds: float = 0.0
    composite_seconds: float = 0.0


def run_peel(unit: Unit, triangles: np.ndarray, compositor=None, on_layer=None, progress: Progress | None = None,
             previous_z: np.ndarray | None = None, clock: PassClock | None = None,
             stop_after: int | None = None, repeat: bool = False) -> list[PassResult]:
    """The seed's while loop, the only pass loop: passes until one writes nothing (or one pass for a
    non-peeling program), each written layer to `compositor.add_layer(ids, stored)`.

    `on_layer(k, ids, z)` receives every pass's decoded ids and normalized z (1 where none), the last,
    empty pass included.  `previous_z` (stored depths) replaces the first pass's previous_Z (a host
    depth write: the optimized transparency's bound).  `stop_after`: at most that many passes.
    `repeat`: a non-peeling program's pass is drawn again (the frame redrawn, as timing studies of the
    display list do) until `stop_after` passes or one that writes nothing.
    """
    clock = clock if clock is not None else PassClock()
    t0 = time.perf_counter()
    unit.load_faces(triangles)
    if previous_z is not None:
        unit.previous_z[...] = previous_z
    clock.load_seconds += time.perf_counter() - t0
    peels = unit.program.reads_previous_z
    max_passes = len(triangles) + 2
    passes: list[PassResult] = []
    while True:
        t0 = time.perf_counter()
        result = unit.start_pass()
        t1 = time.perf_counter()
        rgb, stored = unit.read_back()
        t2 = time.perf_counter()
        clock.pass_seconds += t1 - t0
        clock.unit_seconds += t2 - t0
        passes.append(result)
        ids = decode_rgb(rgb) if on_layer is not None or compositor is not None else None
        if on_layer is not None:
            on_layer(result.index, ids, np.where(ids > 0, unit.depth.decode(stored), 1.0))
        if progress is not None:
            progress.update(f"pass {result.index + 1}, {result.fragments:,} fragments, {result.z_writes:,} written")
        if not result.modified or not (peels or repeat) or len(passes) == stop_after:
            clock.composite_seconds += time.perf_counter() - t2
            break
        if compositor is not None:
            compositor.add_layer(ids, stored)
        clock.composite_seconds += time.perf_counter() - t2
        if len(passes) >= max_passes:
            raise DzsimError(f"program {unit.program.source}: still writing after {max_passes} passes; a peeling "
                             f"program must only write depths strictly behind previous_Z")
    return passes


def run_sorted(unit, triangles: np.ndarray, compositor: GridCompositor | None = None, on_layer=None,
               progress: Progress | None = None) -> list[PassResult]:
    """The exact fast path on a `hwsim.layers.LayersUnit`: rasterize once, sort every pixel's fragments,
    composite each pixel's whole list in one kernel (`GridCompositor.add_lists`), no per-pass work.

    Same passes, layers and image as `run_peel` on the unit, bit for bit: the layers are the peel's
    and the compositor folds them per pixel in the same order with the same arithmetic.  Only with
    `on_layer` (layer dumps) are the passes' buffers filled, from the sorted lists.
    """
    unit.load_faces(triangles)
    if on_layer is not None:
        passes = run_peel(unit, triangles, None, on_layer, progress)
    else:
        passes = unit.pass_results()
    if compositor is not None:
        start, layers, stored, face = unit.layer_lists()
        compositor.add_lists(start, layers, face, stored)
    if progress is not None:
        progress.update(f"{len(passes)} passes from one sort, {unit.fragments_per_pass:,} fragments")
    return passes
