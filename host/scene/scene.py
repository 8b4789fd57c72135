"""Scene files (SPEC §1; the extensions in docs/transfer.md, docs/meshes.md and docs/additional-uses.md):
parse and check a TOML scene into plain frozen dataclasses.

Every mistake is a `DzsimError` naming the file, the table and key, and what was expected.
Relative paths are relative to the scene file's folder.  `DEFAULT_SCENE` is the built-in
scene the README's first command renders.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from host import budget
from host.errors import DzsimError
from host.scene.items import check_mixed_scene, parse_grid_uses_keys, parse_primitives, parse_surfaces
from host.scene.transfer import parse_transfer
from host.scene.values import choice, existing_file, get, short, unknown
from hwsim.setup import MAX_IMAGE_SIDE
from microcode.textfile import parse_toml, read_text

DEFAULT_SCENE = """\
# dzsim's built-in default scene: a spherical shell (a curvilinear grid with a hole) cut open by a
# 90-degree wedge, holding a three-lobed analytic field (host/geometry/synthetic.py).  Rays leave the shell
# into its cavity and re-enter it, so the peel finds up to four boundary crossings per ray.
[grid]
synthetic = "spherical_shell"
dims = [9, 49, 25]
inner = 0.5
outer = 1.0
sweep = 270.0
scalar = "analytic"

[camera]
projection = "perspective"
azimuth = 15.0
elevation = 50.0
fov = 30.0
zoom = 1.3
width = 256
height = 256

[transfer]
range = [0.0, 1.0]
colormap = "plasma"
opacity = [[0.0, 1.5], [0.2, 1.5], [0.5, 6.0], [1.0, 30.0]]

[render]
order = "front_to_back"
z_bits = 24
"""

CAMERA_DEFAULTS = dict(projection="orthographic", azimuth=30.0, elevation=20.0, fov=30.0, width=256, height=256,
                       zoom=1.0)
RENDER_DEFAULTS = dict(order="front_to_back", z_bits=24, thickness="zbuffer", depth_margin=0.0,
                       program="double_z", subpixel_bits=16)
GRID_KEYS = {"file", "q", "scalar", "synthetic", "dims"}
SOUP_KEYS = {"synthetic", "count", "pixels", "seed"}
USES_GRID_KEYS = ("priority", "iblank", "translate", "scale")     # README "Additional uses"
USES_RENDER_KEYS = {"transparency": "full", "discard_irrelevant": True}
MAX_GRIDS = 4096                    # [[grids]] tables


@dataclass(frozen=True)
class GridSpec:
    """One [grid] / [[grids]] table: a file (PLOT3D or VTK) or a synthetic generator."""

    where: str                      # "scene.toml [grid]" for messages
    file: Path | None = None
    q: Path | None = None
    scalar: str | None = None
    synthetic: str | None = None
    keys: dict = field(default_factory=dict)    # generator keys (dims included)
    # Additional uses (README "Additional uses"): overset priority, a separate IBLANK file, a placement.
    priority: int | None = None     # higher wins where grids overlap; None = 0 (ties: first listed wins)
    iblank: Path | None = None      # .npy or text file of one integer per node (PLOT3D IBLANK convention)
    translate: tuple[float, float, float] | None = None
    scale: float | None = None

    @property
    def has_uses_keys(self) -> bool:
        return any(v is not None for v in (self.priority, self.iblank, self.translate, self.scale))


@dataclass(frozen=True)
class Scene:
    path: str
    base_dir: Path
    grids: tuple[GridSpec, ...]
    camera: dict
    transfer_range: tuple[float, float] | None
    transfer_points: tuple[tuple[float, float, float, float, float], ...]
    render: dict
    hardware: str | None
    surfaces: tuple = ()            # host.scene.items.SurfaceSpec, [[surfaces]] (README "Additional uses")
    primitives: tuple = ()          # host.scene.items.PrimitiveSpec, [[primitives]]
    transfer_percentiles: tuple[float, float] | None = None   # range = "percentile" (host.scene.transfer)
    transfer_colormap: str | None = None    # the colormap the points were expanded from, if any

    @property
    def is_mixed(self) -> bool:
        """A scene for the additional-uses path: surfaces, primitives, several grids or overset keys."""
        return bool(self.surfaces or self.primitives or len(self.grids) > 1
                    or any(g.has_uses_keys for g in self.grids))

    @property
    def is_soup(self) -> bool:
        return len(self.grids) == 1 and self.grids[0].synthetic == "triangle_soup"

    @property
    def transparency(self) -> str:
        """[render] transparency: "full" (every polygon peeled) or "optimized" (opaque first)."""
        return self.render.get("transparency", USES_RENDER_KEYS["transparency"])

    @property
    def discard_irrelevant(self) -> bool:
        """[render] discard_irrelevant: stream only the grid faces with an active cell on a side."""
        return self.render.get("discard_irrelevant", USES_RENDER_KEYS["discard_irrelevant"])

    def with_render(self, **changes) -> "Scene":
        return replace(self, render={**self.render, **changes})


def _grid(table: dict, where: str, base: Path) -> GridSpec:
    if not isinstance(table, dict):
        raise DzsimError(f"{where}: should be a table")
    if table.get("synthetic") != "triangle_soup" and any(k in table for k in USES_GRID_KEYS):
        extra = parse_grid_uses_keys({k: table[k] for k in USES_GRID_KEYS if k in table}, where, base)
        spec = _grid({k: v for k, v in table.items() if k not in USES_GRID_KEYS}, where, base)
        return replace(spec, **extra)
    synthetic = get(table, "synthetic", str, None, where)
    if synthetic == "triangle_soup":
        unknown(table, SOUP_KEYS, where)
        keys = {k: v for k, v in table.items() if k != "synthetic"}
        return GridSpec(where, synthetic=synthetic, keys=keys)
    if synthetic is not None:
        keys = {k: v for k, v in table.items() if k not in ("synthetic", "scalar")}
        if "file" in table or "q" in table:
            raise DzsimError(f"{where}: give either file or synthetic, not both")
        return GridSpec(where, scalar=get(table, "scalar", str, None, where), synthetic=synthetic, keys=keys)
    unknown(table, GRID_KEYS - {"synthetic", "dims"}, where)
    path = existing_file(table, "file", where, base)
    if path is None:
        raise DzsimError(f"{where}: needs file = \"...\" (PLOT3D or VTK) or synthetic = \"NAME\"")
    return GridSpec(where, file=path, q=existing_file(table, "q", where, base),
                    scalar=get(table, "scalar", str, None, where))


def parse_scene(text: str, path: str = "<built-in default scene>", base_dir: Path | None = None) -> Scene:
    """Parse scene TOML text; `path` names it in messages, `base_dir` anchors relative paths."""
    name = Path(path).name
    base = base_dir if base_dir is not None else Path(path).resolve().parent
    doc = parse_toml(text, str(path), DzsimError)
    for t in ("grid", "camera", "transfer", "render", "hardware"):
        if t in doc and not isinstance(doc[t], dict):
            raise DzsimError(f"{name}: {t} = {short(doc[t])} should be a table [{t}]")
    unknown(doc, {"grid", "grids", "camera", "transfer", "render", "hardware", "surfaces", "primitives"}, name)
    grids = _grids(doc, name, base)
    camera = parse_camera(doc.get("camera", {}), f"{name} [camera]")
    rng, percentiles, points, cmap = parse_transfer(doc.get("transfer", {}), f"{name} [transfer]")
    render = _render(doc.get("render", {}), f"{name} [render]", base)
    hw = doc.get("hardware", {})
    w = f"{name} [hardware]"
    unknown(hw, {"config"}, w)
    hardware = get(hw, "config", str, None, w)
    surfaces = parse_surfaces(doc.get("surfaces"), name, base)
    primitives = parse_primitives(doc.get("primitives"), name, base)
    scene = Scene(str(path), base, grids, camera, rng, points, render, hardware, surfaces, primitives,
                  percentiles, cmap)
    if scene.is_mixed or scene.transparency == "optimized":
        check_mixed_scene(scene)
    return scene


def _grids(doc: dict, name: str, base: Path) -> tuple[GridSpec, ...]:
    """[grid] or [[grids]] (none for a polygon scene of surfaces and primitives)."""
    if "grid" in doc and "grids" in doc:
        raise DzsimError(f"{name}: give [grid] or [[grids]], not both")
    if "grid" in doc:
        grids = (_grid(doc["grid"], f"{name} [grid]", base),)
    elif "grids" in doc:
        if not isinstance(doc["grids"], list) or not doc["grids"]:
            raise DzsimError(f"{name} [[grids]]: should be one or more tables")
        if len(doc["grids"]) > MAX_GRIDS:
            raise DzsimError(f"{name} [[grids]]: {len(doc['grids']):,} grids; at most {MAX_GRIDS:,}")
        grids = tuple(_grid(t, f"{name} [[grids]] #{n + 1}", base) for n, t in enumerate(doc["grids"]))
    elif "surfaces" in doc or "primitives" in doc:
        grids = ()                  # a polygon scene (README "Additional uses")
    else:
        raise DzsimError(f"{name}: no [grid] table; a scene needs a grid")
    if any(g.synthetic == "triangle_soup" for g in grids) and len(grids) > 1:
        raise DzsimError(f"{name}: synthetic = \"triangle_soup\" cannot be combined with other grids")
    return grids


def parse_camera(cam_t: dict, w: str) -> dict:
    """[camera]: every key of CAMERA_DEFAULTS, checked."""
    unknown(cam_t, CAMERA_DEFAULTS, w)
    camera = {k: get(cam_t, k, type(v), v, w) for k, v in CAMERA_DEFAULTS.items()}
    choice(camera["projection"], ("orthographic", "perspective"), "projection", w)
    for k in ("width", "height"):
        if not 1 <= camera[k] <= MAX_IMAGE_SIDE:
            raise DzsimError(f"{w}: {k} = {camera[k]} should be between 1 and {MAX_IMAGE_SIDE} pixels")
    pixels = camera["width"] * camera["height"]
    budget.check(w, f"width x height = {pixels:,} pixels", pixels * budget.BYTES_PER_PIXEL)
    if not abs(camera["azimuth"]) <= 36000.0:
        raise DzsimError(f"{w}: azimuth = {camera['azimuth']} should be between -36000 and 36000 degrees")
    if not 0.0 < camera["fov"] < 180.0:
        raise DzsimError(f"{w}: fov = {camera['fov']} should be between 0 and 180 degrees (exclusive)")
    if not -90.0 <= camera["elevation"] <= 90.0:
        raise DzsimError(f"{w}: elevation = {camera['elevation']} should be between -90 and 90 degrees")
    if not 0.1 <= camera["zoom"] <= 100.0:
        raise DzsimError(f"{w}: zoom = {camera['zoom']} should be between 0.1 and 100")
    return camera


def _render(ren: dict, w: str, base: Path) -> dict:
    """[render]: every key of RENDER_DEFAULTS, checked, and the additional uses' keys when given."""
    unknown(ren, RENDER_DEFAULTS | USES_RENDER_KEYS, w)
    render = {}
    for k, v in RENDER_DEFAULTS.items():
        render[k] = ren.get(k, v)
    choice(render["order"], ("front_to_back", "back_to_front"), "order", w)
    if render["z_bits"] not in (16, 24, 32, "float") or type(render["z_bits"]) not in (int, str):
        raise DzsimError(f"{w}: z_bits = {render['z_bits']!r}; expected 16, 24, 32 or \"float\"")
    choice(render["thickness"], ("zbuffer", "exact"), "thickness", w)
    render["depth_margin"] = get(ren, "depth_margin", float, RENDER_DEFAULTS["depth_margin"], w)
    if not 0 <= render["depth_margin"] <= 1000.0:
        raise DzsimError(f"{w}: depth_margin = {render['depth_margin']} should be between 0 and 1000 "
                         f"(a fraction of the grid's depth extent)")
    render["program"] = get(ren, "program", str, RENDER_DEFAULTS["program"], w)
    if render["program"] not in ("double_z", "classic"):
        prog = base / render["program"]
        if not prog.is_file():
            raise DzsimError(f"{w}: program = {render['program']!r}: expected double_z, classic or the path of a "
                             f".mc program ({prog} does not exist)")
        render["program"] = str(prog)
    render["subpixel_bits"] = get(ren, "subpixel_bits", int, RENDER_DEFAULTS["subpixel_bits"], w)
    if not 4 <= render["subpixel_bits"] <= 16:
        raise DzsimError(f"{w}: subpixel_bits = {render['subpixel_bits']} should be between 4 and 16")
    if "transparency" in ren:
        render["transparency"] = choice(ren["transparency"], ("full", "optimized"), "transparency", w)
    if "discard_irrelevant" in ren:
        render["discard_irrelevant"] = get(ren, "discard_irrelevant", bool, USES_RENDER_KEYS["discard_irrelevant"], w)
    return render


def load_scene(path: str | Path | None) -> Scene:
    """A scene file, or the built-in default scene when `path` is None."""
    if path is None:
        return parse_scene(DEFAULT_SCENE, base_dir=Path.cwd())
    p = Path(path)
    return parse_scene(read_text(p, "scene file", DzsimError), str(p), p.resolve().parent)


def scene_inputs(scene: Scene) -> list[Path]:
    """The files a scene reads (grids, q, IBLANK, surface meshes, a program): no output may replace them."""
    files = [Path(scene.path)] if Path(scene.path).is_file() else []
    for g in scene.grids:
        files += [f for f in (g.file, g.q, g.iblank) if f is not None]
    files += [s.file for s in scene.surfaces if s.file is not None]
    if scene.render["program"] not in ("double_z", "classic"):
        files.append(Path(scene.render["program"]))
    if scene.hardware and (scene.base_dir / scene.hardware).is_file():
        files.append(scene.base_dir / scene.hardware)
    return files


