"""Scene files (SPEC §1; the extensions in docs/transfer.md, docs/meshes.md and docs/additional-uses.md):
parse and check a TOML scene into plain frozen dataclasses.

Every mistake is a `DzsimError` naming the file, the table and key, and what was expected.
Relative paths are relative to the scene file's folder.  `DEFAULT_SCENE` is the built-in
scene the README's first command renders.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from host.errors import DzsimError
from host.surfaces import existing_file
from host.transfer import finite_number as _finite
from hwsim.setup import MAX_IMAGE_SIDE
from microcode.textfile import parse_toml, read_text

DEFAULT_SCENE = """\
# dzsim's built-in default scene: a spherical shell (a curvilinear grid with a hole) cut open by a
# 90-degree wedge, holding a three-lobed analytic field (host/synthetic.py).  Rays leave the shell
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
DEFAULT_POINTS = ((0.0, 0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 0.8, 0.6, 8.0))
GRID_KEYS = {"file", "q", "scalar", "synthetic", "dims"}
SOUP_KEYS = {"synthetic", "count", "pixels", "seed"}
USES_GRID_KEYS = ("priority", "iblank", "translate", "scale")     # README "Additional uses"
USES_RENDER_KEYS = {"transparency": "full", "discard_irrelevant": True}
# Limits, checked before anything is allocated.
BYTES_PER_PIXEL = 250               # measured peak memory per image pixel (unit buffers, fragment stream, compositor)
MAX_PIXELS = 1 << 22                # width x height: 2048 x 2048, about 1 GB
MAX_SCALAR = 1e150                  # |transfer range| (hi - lo stays finite)
MAX_COLOUR = 1e4                    # transfer r, g, b (HDR allowed, an EXR half holds 65504)
MAX_SIGMA = 1e6                     # transfer sigma (extinction per bounding-box diagonal)
MAX_TRANSFER_POINTS = 1 << 16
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
    surfaces: tuple = ()            # host.surfaces.SurfaceSpec, [[surfaces]] (README "Additional uses")
    primitives: tuple = ()          # host.primitives.PrimitiveSpec, [[primitives]]
    transfer_percentiles: tuple[float, float] | None = None   # range = "percentile" (host.transfer)
    transfer_colormap: str | None = None    # the colormap the points were expanded from, if any

    @property
    def is_mixed(self) -> bool:
        """A scene for the additional-uses path: surfaces, primitives, several grids or overset keys."""
        return bool(self.surfaces or self.primitives or len(self.grids) > 1
                    or any(g.has_uses_keys for g in self.grids))

    @property
    def is_soup(self) -> bool:
        return len(self.grids) == 1 and self.grids[0].synthetic == "triangle_soup"

    def with_render(self, **changes) -> "Scene":
        return replace(self, render={**self.render, **changes})


def _type_name(t):
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list"}[t]


def _get(table: dict, key: str, kind, default, where: str):
    if key not in table:
        return default
    v = table[key]
    if kind is float and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if not isinstance(v, kind) or (kind is not bool and isinstance(v, bool)):
        raise DzsimError(f"{where}: {key} = {v!r} should be {_type_name(kind)}")
    if kind is float and not math.isfinite(v):
        raise DzsimError(f"{where}: {key} = {v!r} should be a finite number")
    return v


def _choice(value, options, key, where):
    if value not in options:
        raise DzsimError(f"{where}: {key} = {value!r}; expected one of {', '.join(map(repr, options))}")
    return value


def _unknown(table: dict, allowed, where: str):
    for k in table:
        if k not in allowed:
            raise DzsimError(f"{where}: unknown key {k!r}; expected one of {', '.join(sorted(allowed))}")


def _grid(table: dict, where: str, base: Path) -> GridSpec:
    if not isinstance(table, dict):
        raise DzsimError(f"{where}: should be a table")
    if table.get("synthetic") != "triangle_soup" and any(k in table for k in USES_GRID_KEYS):
        from host.multigrid import parse_grid_uses_keys
        extra = parse_grid_uses_keys({k: table[k] for k in USES_GRID_KEYS if k in table}, where, base)
        spec = _grid({k: v for k, v in table.items() if k not in USES_GRID_KEYS}, where, base)
        return replace(spec, **extra)
    synthetic = _get(table, "synthetic", str, None, where)
    if synthetic == "triangle_soup":
        _unknown(table, SOUP_KEYS, where)
        keys = {k: v for k, v in table.items() if k != "synthetic"}
        return GridSpec(where, synthetic=synthetic, keys=keys)
    if synthetic is not None:
        keys = {k: v for k, v in table.items() if k not in ("synthetic", "scalar")}
        if "file" in table or "q" in table:
            raise DzsimError(f"{where}: give either file or synthetic, not both")
        return GridSpec(where, scalar=_get(table, "scalar", str, None, where), synthetic=synthetic, keys=keys)
    _unknown(table, GRID_KEYS - {"synthetic", "dims"}, where)
    path = existing_file(table, "file", where, base)
    if path is None:
        raise DzsimError(f"{where}: needs file = \"...\" (PLOT3D or VTK) or synthetic = \"NAME\"")
    return GridSpec(where, file=path, q=existing_file(table, "q", where, base),
                    scalar=_get(table, "scalar", str, None, where))


def parse_transfer(tr: dict, w: str):
    """[transfer] -> (range or None, percentiles or None, points, colormap name or None); host.transfer."""
    from host.transfer import DEFAULT_OPACITY, DEFAULT_PERCENTILES, expand_colormap
    if not isinstance(tr, dict):
        raise DzsimError(f"{w}: should be a table")
    _unknown(tr, {"range", "percentiles", "points", "colormap", "opacity"}, w)
    rng = percentiles = None
    r = tr.get("range", "minmax")
    if r == "percentile":
        percentiles = DEFAULT_PERCENTILES
        if "percentiles" in tr:
            p = tr["percentiles"]
            if (not isinstance(p, list) or len(p) != 2 or not all(_finite(x) for x in p)
                    or not 0 <= p[0] < p[1] <= 100):
                raise DzsimError(f"{w}: percentiles = {p!r} should be [low, high] with 0 <= low < high <= 100")
            percentiles = (float(p[0]), float(p[1]))
    elif "percentiles" in tr:
        raise DzsimError(f"{w}: percentiles is for range = \"percentile\"")
    elif r != "minmax":
        if (not isinstance(r, list) or len(r) != 2 or not all(_finite(x) and abs(x) <= MAX_SCALAR for x in r)
                or r[1] < r[0]):
            raise DzsimError(f"{w}: range = {_short(r)} should be [lo, hi] with lo <= hi, both finite and at most "
                             f"{MAX_SCALAR:g} in magnitude, \"minmax\" or \"percentile\"")
        rng = (float(r[0]), float(r[1]))
    if "colormap" in tr:
        if "points" in tr:
            raise DzsimError(f"{w}: give points or colormap (with opacity), not both")
        points = expand_colormap(tr["colormap"], tr.get("opacity", [list(x) for x in DEFAULT_OPACITY]), w)
        _check_points_bounds(points, w)
        return rng, percentiles, points, tr["colormap"]
    if "opacity" in tr:
        raise DzsimError(f"{w}: opacity goes with colormap = \"NAME\"; the points form has sigma as its 5th column")
    points = DEFAULT_POINTS
    if "points" in tr:
        p = tr["points"]
        ok = isinstance(p, list) and len(p) >= 1 and all(
            isinstance(row, list) and len(row) == 5 and all(_finite(x) for x in row) for row in p)
        if not ok:
            raise DzsimError(f"{w}: points should be a list of [t, r, g, b, sigma] rows of 5 finite numbers")
        if len(p) > MAX_TRANSFER_POINTS:
            raise DzsimError(f"{w}: points has {len(p):,} rows; at most {MAX_TRANSFER_POINTS:,}")
        points = tuple(tuple(float(x) for x in row) for row in p)
        ts = [row[0] for row in points]
        if any(b < a for a, b in zip(ts, ts[1:])) or ts[0] < 0 or ts[-1] > 1:
            raise DzsimError(f"{w}: points' t values should rise from 0 to 1, got {ts}")
        _check_points_bounds(points, w)
    return rng, percentiles, points, None


def _check_points_bounds(points, w: str) -> None:
    """Colours in [0, MAX_COLOUR], sigma in [0, MAX_SIGMA]: an image stays finite."""
    for row in points:
        if not all(0.0 <= c <= MAX_COLOUR for c in row[1:4]):
            raise DzsimError(f"{w}: points row {list(row)}: r, g, b should be between 0 and {MAX_COLOUR:g}")
        if not 0.0 <= row[4] <= MAX_SIGMA:
            raise DzsimError(f"{w}: points row {list(row)}: sigma (5th column) should be between 0 and {MAX_SIGMA:g}")


def parse_scene(text: str, path: str = "<built-in default scene>", base_dir: Path | None = None) -> Scene:
    """Parse scene TOML text; `path` names it in messages, `base_dir` anchors relative paths."""
    name = Path(path).name
    base = base_dir if base_dir is not None else Path(path).resolve().parent
    doc = parse_toml(text, str(path), DzsimError)
    for t in ("grid", "camera", "transfer", "render", "hardware"):
        if t in doc and not isinstance(doc[t], dict):
            raise DzsimError(f"{name}: {t} = {_short(doc[t])} should be a table [{t}]")
    _unknown(doc, {"grid", "grids", "camera", "transfer", "render", "hardware", "surfaces", "primitives"}, name)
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

    cam_t = doc.get("camera", {})
    w = f"{name} [camera]"
    _unknown(cam_t, CAMERA_DEFAULTS, w)
    camera = {k: _get(cam_t, k, type(v), v, w) for k, v in CAMERA_DEFAULTS.items()}
    _choice(camera["projection"], ("orthographic", "perspective"), "projection", w)
    for k in ("width", "height"):
        if not 1 <= camera[k] <= MAX_IMAGE_SIDE:
            raise DzsimError(f"{w}: {k} = {camera[k]} should be between 1 and {MAX_IMAGE_SIDE} pixels")
    if camera["width"] * camera["height"] > MAX_PIXELS:
        raise DzsimError(f"{w}: width x height = {camera['width'] * camera['height']:,} pixels; at most "
                         f"{MAX_PIXELS:,} (2048 x 2048: the unit's buffers and the compositor take about "
                         f"{BYTES_PER_PIXEL} bytes per pixel)")
    if not abs(camera["azimuth"]) <= 36000.0:
        raise DzsimError(f"{w}: azimuth = {camera['azimuth']} should be between -36000 and 36000 degrees")
    if not 0.0 < camera["fov"] < 180.0:
        raise DzsimError(f"{w}: fov = {camera['fov']} should be between 0 and 180 degrees (exclusive)")
    if not -90.0 <= camera["elevation"] <= 90.0:
        raise DzsimError(f"{w}: elevation = {camera['elevation']} should be between -90 and 90 degrees")
    if not 0.1 <= camera["zoom"] <= 100.0:
        raise DzsimError(f"{w}: zoom = {camera['zoom']} should be between 0.1 and 100")

    rng, percentiles, points, cmap = parse_transfer(doc.get("transfer", {}), f"{name} [transfer]")

    ren = doc.get("render", {})
    w = f"{name} [render]"
    _unknown(ren, RENDER_DEFAULTS | USES_RENDER_KEYS, w)
    render = {}
    for k, v in RENDER_DEFAULTS.items():
        render[k] = ren.get(k, v)
    _choice(render["order"], ("front_to_back", "back_to_front"), "order", w)
    if render["z_bits"] not in (16, 24, 32, "float") or type(render["z_bits"]) not in (int, str):
        raise DzsimError(f"{w}: z_bits = {render['z_bits']!r}; expected 16, 24, 32 or \"float\"")
    _choice(render["thickness"], ("zbuffer", "exact"), "thickness", w)
    render["depth_margin"] = _get(ren, "depth_margin", float, 0.0, w)
    if not 0 <= render["depth_margin"] <= 1000.0:
        raise DzsimError(f"{w}: depth_margin = {render['depth_margin']} should be between 0 and 1000 "
                         f"(a fraction of the grid's depth extent)")
    render["program"] = _get(ren, "program", str, "double_z", w)
    if render["program"] not in ("double_z", "classic"):
        prog = base / render["program"]
        if not prog.is_file():
            raise DzsimError(f"{w}: program = {render['program']!r}: expected double_z, classic or the path of a "
                             f".mc program ({prog} does not exist)")
        render["program"] = str(prog)
    render["subpixel_bits"] = _get(ren, "subpixel_bits", int, 16, w)
    if not 4 <= render["subpixel_bits"] <= 16:
        raise DzsimError(f"{w}: subpixel_bits = {render['subpixel_bits']} should be between 4 and 16")

    if "transparency" in ren:
        render["transparency"] = _choice(ren["transparency"], ("full", "optimized"), "transparency", w)
    if "discard_irrelevant" in ren:
        render["discard_irrelevant"] = _get(ren, "discard_irrelevant", bool, True, w)

    hw = doc.get("hardware", {})
    w = f"{name} [hardware]"
    _unknown(hw, {"config"}, w)
    hardware = _get(hw, "config", str, None, w)
    surfaces = primitives = ()
    if "surfaces" in doc or "primitives" in doc:
        from host.primitives import parse_primitives
        from host.surfaces import parse_surfaces
        surfaces = parse_surfaces(doc.get("surfaces"), name, base)
        primitives = parse_primitives(doc.get("primitives"), name, base)
    scene = Scene(str(path), base, grids, camera, rng, points, render, hardware, surfaces, primitives,
                  percentiles, cmap)
    if scene.is_mixed or render.get("transparency") == "optimized":
        from host.multigrid import check_mixed_scene
        check_mixed_scene(scene)
    return scene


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


def _short(v) -> str:
    """A value for a message: its repr, cut to 60 characters."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."
