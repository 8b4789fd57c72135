"""The scene tables of the additional uses (docs/additional-uses.md): [[surfaces]], [[primitives]] and
the overset keys of [[grids]], parsed and checked into frozen records."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from host.errors import DzsimError
from host.scene.transfer import parse_transfer
from host.scene.values import MAX_COORDINATE, MAX_FACE_ID, existing_file, integer, number, vector

SURFACE_KEYS = {"file", "synthetic", "centre", "radius", "segments", "size", "normal", "color", "opacity",
                "first_id"}


SYNTHETIC_SURFACES = ("sphere", "box", "plane")


@dataclass(frozen=True)
class SurfaceSpec:
    where: str
    file: Path | None
    synthetic: str | None
    geometry: dict
    color: tuple[float, float, float]
    opacity: float
    first_id: int | None = None


def _array_of_tables(tables, name: str, key: str) -> list[tuple[dict, str]]:
    """A scene's [[key]] array (None: absent) -> (table, where) per entry; a one-line error unless tables."""
    if tables is None:
        return []
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise DzsimError(f"{name} [[{key}]]: should be one or more tables")
    return [(t, f"{name} [[{key}]] #{n + 1}") for n, t in enumerate(tables)]


def parse_surfaces(tables, name: str, base: Path) -> tuple[SurfaceSpec, ...]:
    return tuple(_surface(t, where, base) for t, where in _array_of_tables(tables, name, "surfaces"))


def _surface(t: dict, where: str, base: Path) -> SurfaceSpec:
    for k in t:
        if k not in SURFACE_KEYS:
            raise DzsimError(f"{where}: unknown key {k!r}; expected one of {', '.join(sorted(SURFACE_KEYS))}")
    color = vector(t, "color", (1.0, 1.0, 1.0), where, unit_range=True)
    opacity = number(t, "opacity", 1.0, where, unit_range=True)
    first_id = integer(t, "first_id", None, where, 1, MAX_FACE_ID)
    if ("file" in t) == ("synthetic" in t):
        raise DzsimError(f"{where}: give either file = \"mesh.vtk\" or synthetic = \"sphere\" | \"box\" | \"plane\"")
    if "file" in t:
        path = existing_file(t, "file", where, base)
        if path.suffix.lower() not in (".vtk", ".vtu"):
            raise DzsimError(f"{where}: file = {t['file']!r} should be a .vtk or .vtu surface mesh")
        extra = set(t) - {"file", "color", "opacity", "first_id"}
        if extra:
            raise DzsimError(f"{where}: {sorted(extra)[0]!r} is a generator key; a file surface takes only "
                             f"file, color, opacity, first_id")
        return SurfaceSpec(where, path, None, {}, color, opacity, first_id)
    kind = t["synthetic"]
    if kind not in SYNTHETIC_SURFACES:
        raise DzsimError(f"{where}: synthetic = {kind!r}; expected one of {', '.join(map(repr, SYNTHETIC_SURFACES))}")
    allowed = {"sphere": {"centre", "radius", "segments"}, "box": {"centre", "size"},
               "plane": {"centre", "normal", "size"}}[kind]
    extra = set(t) - allowed - {"synthetic", "color", "opacity", "first_id"}
    if extra:
        raise DzsimError(f"{where}: unknown key {sorted(extra)[0]!r} for synthetic {kind!r}; expected "
                         f"{', '.join(sorted(allowed))}")
    g = {"centre": vector(t, "centre", (0.0, 0.0, 0.0), where, limit=MAX_COORDINATE)}
    if kind == "sphere":
        g["radius"] = number(t, "radius", 1.0, where, positive=True, limit=MAX_COORDINATE)
        g["segments"] = integer(t, "segments", 24, where, 4, 1024)
    elif kind == "box":
        g["size"] = vector(t, "size", (1.0, 1.0, 1.0), where, limit=MAX_COORDINATE)
        if any(s <= 0 for s in g["size"]):
            raise DzsimError(f"{where}: size = {list(g['size'])} should be > 0 on every axis")
    else:
        g["normal"] = vector(t, "normal", (0.0, 0.0, 1.0), where)
        if math.hypot(*g["normal"]) == 0:
            raise DzsimError(f"{where}: normal = {list(g['normal'])} should not be zero")
        g["size"] = number(t, "size", 1.0, where, positive=True, limit=MAX_COORDINATE)
    return SurfaceSpec(where, None, kind, g, color, opacity, first_id)


PRIMITIVE_KEYS = {"shape", "start", "end", "radius", "radii", "segments", "caps", "mode", "color", "opacity",
                  "transfer", "value", "first_id"}


@dataclass(frozen=True)
class PrimitiveSpec:
    where: str
    shape: str
    start: tuple
    end: tuple
    radii: tuple[float, float]
    segments: int
    caps: bool
    mode: str                       # boundary | region
    color: tuple = (1.0, 1.0, 1.0)
    opacity: float = 1.0
    transfer_range: tuple | None = None
    transfer_points: tuple | None = None
    value: float | None = None
    first_id: int | None = None


def parse_primitives(tables, name: str, base: Path) -> tuple[PrimitiveSpec, ...]:
    return tuple(_primitive(t, where) for t, where in _array_of_tables(tables, name, "primitives"))


def _primitive(t: dict, where: str) -> PrimitiveSpec:
    for k in t:
        if k not in PRIMITIVE_KEYS:
            raise DzsimError(f"{where}: unknown key {k!r}; expected one of {', '.join(sorted(PRIMITIVE_KEYS))}")
    shape = t.get("shape")
    if shape not in ("cylinder", "cone"):
        raise DzsimError(f"{where}: shape = {shape!r}; expected 'cylinder' or 'cone'")
    for k in ("start", "end"):
        if k not in t:
            raise DzsimError(f"{where}: needs {k} = [x, y, z] (an end of the axis)")
    start, end = (vector(t, k, None, where, limit=MAX_COORDINATE) for k in ("start", "end"))
    if math.hypot(*(e - s for s, e in zip(start, end))) == 0:
        raise DzsimError(f"{where}: start and end should differ (the axis has zero length)")
    if shape == "cylinder":
        if "radii" in t:
            raise DzsimError(f"{where}: a cylinder takes radius = r, not radii")
        r = number(t, "radius", None, where, positive=True, limit=MAX_COORDINATE)
        if r is None:
            raise DzsimError(f"{where}: a cylinder needs radius = r")
        radii = (r, r)
    else:
        if "radius" in t:
            raise DzsimError(f"{where}: a cone takes radii = [r_start, r_end], not radius")
        if "radii" not in t:
            raise DzsimError(f"{where}: a cone needs radii = [r_start, r_end]")
        radii = vector(t, "radii", None, where, n=2, limit=MAX_COORDINATE)
        if min(radii) < 0 or max(radii) <= 0:
            raise DzsimError(f"{where}: radii = {list(radii)} should be >= 0 with at least one > 0")
    segments = integer(t, "segments", 32, where, 3, 4096)
    caps = t.get("caps", True)
    if not isinstance(caps, bool):
        raise DzsimError(f"{where}: caps = {caps!r} should be a boolean")
    mode = t.get("mode", "boundary")
    if mode not in ("boundary", "region"):
        raise DzsimError(f"{where}: mode = {mode!r}; expected 'boundary' or 'region'")
    first_id = integer(t, "first_id", None, where, 1, MAX_FACE_ID)
    if mode == "boundary":
        for k in ("transfer", "value"):
            if k in t:
                raise DzsimError(f"{where}: {k} is for mode = \"region\"; a boundary takes color and opacity")
        return PrimitiveSpec(where, shape, start, end, radii, segments, caps, mode,
                             vector(t, "color", (1.0, 1.0, 1.0), where, unit_range=True),
                             number(t, "opacity", 1.0, where, unit_range=True), first_id=first_id)
    for k in ("color", "opacity"):
        if k in t:
            raise DzsimError(f"{where}: {k} is for mode = \"boundary\"; a region takes [primitives.transfer]")
    if "transfer" not in t:
        raise DzsimError(f"{where}: mode = \"region\" needs a transfer function ([primitives.transfer] with "
                         f"points = [[t, r, g, b, sigma], ...])")
    if not caps:
        raise DzsimError(f"{where}: a region must be closed; caps = false is only for a boundary")
    rng, points = parse_transfer_table(t["transfer"], f"{where} [primitives.transfer]")
    value = number(t, "value", None, where)
    return PrimitiveSpec(where, shape, start, end, radii, segments, caps, mode, transfer_range=rng,
                         transfer_points=points, value=value, first_id=first_id)


def parse_grid_uses_keys(t: dict, where: str, base: Path) -> dict:
    """The [[grids]] keys of the additional uses: priority, iblank, translate, scale."""
    out = {}
    if "priority" in t:
        out["priority"] = integer(t, "priority", 0, where, -(1 << 31), (1 << 31) - 1)
    if "iblank" in t:
        out["iblank"] = existing_file(t, "iblank", where, base, "a .npy or text file")
    if "translate" in t:
        out["translate"] = vector(t, "translate", None, where, limit=MAX_COORDINATE)
    if "scale" in t:
        out["scale"] = number(t, "scale", None, where, positive=True)
    return out


def check_mixed_scene(scene) -> None:
    """Combinations that are errors before anything is loaded."""
    name = Path(scene.path).name
    if scene.transparency == "optimized":
        if scene.grids or any(p.mode == "region" for p in scene.primitives):
            raise DzsimError(f"{name} [render]: transparency = \"optimized\" is for polygon scenes (surfaces and "
                             f"boundary primitives only); a scene with grids or regions uses \"full\"")
    if scene.is_mixed and any(g.synthetic == "triangle_soup" for g in scene.grids):
        raise DzsimError(f"{name}: synthetic = \"triangle_soup\" cannot be combined with other grids, surfaces "
                         f"or primitives")


def parse_transfer_table(t, where):
    """(range or None, points) of a region's transfer table: the scene's [transfer] rules and messages."""
    if not isinstance(t, dict):
        raise DzsimError(f"{where}: should be a table")
    if "points" not in t and "colormap" not in t:
        raise DzsimError(f"{where}: needs points = [[t, r, g, b, sigma], ...] or colormap = \"NAME\"")
    rng, percentiles, points, _ = parse_transfer(t, where)
    if percentiles is not None:
        raise DzsimError(f"{where}: range = \"percentile\" is for the scene's [transfer]; give [lo, hi] or leave it "
                         f"out for the scene's range")
    return rng, points
