"""Polygon surfaces in a scene, `[[surfaces]]` (docs/additional-uses.md): triangle meshes with a colour
and an opacity, read from a .vtk / .vtu file or built by a generator (sphere; box: 12 triangles;
plane: 2 triangles).  Every triangle gets its own face id (the item buffer's polygon id), numbered
after the grids'.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.errors import DzsimError
from host.faces import MAX_FACE_IDS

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


@dataclass(frozen=True)
class Mesh:
    """Triangles of a surface or primitive: nodes (N, 3) and triangles (T, 3) node indices."""

    nodes: np.ndarray
    tris: np.ndarray
    outward: np.ndarray | None = None     # (T, 3) outward normals (closed primitives), else None


def number(table, key, default, where, positive=False, unit_range=False):
    if key not in table:
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise DzsimError(f"{where}: {key} = {v!r} should be a finite number")
    v = float(v)
    if positive and not v > 0:
        raise DzsimError(f"{where}: {key} = {v!r} should be > 0")
    if unit_range and not 0.0 <= v <= 1.0:
        raise DzsimError(f"{where}: {key} = {v!r} should be between 0 and 1")
    return v


def vector(table, key, default, where, n=3, unit_range=False):
    if key not in table:
        return default
    v = table[key]
    if (not isinstance(v, list) or len(v) != n or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                      or not math.isfinite(x) for x in v)):
        raise DzsimError(f"{where}: {key} = {v!r} should be a list of {n} finite numbers")
    if unit_range and any(not 0.0 <= x <= 1.0 for x in v):
        raise DzsimError(f"{where}: {key} = {v!r} should have values between 0 and 1")
    return tuple(float(x) for x in v)


def integer(table, key, default, where, lo=None, hi=None):
    if key not in table:
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise DzsimError(f"{where}: {key} = {v!r} should be an integer")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise DzsimError(f"{where}: {key} = {v} should be between {lo} and {hi}")
    return v


def existing_file(table, key, where, base: Path, kind: str = "") -> Path | None:
    """The file table[key] names, relative to `base`; None when the key is absent.  `kind` is a
    hint for the error when the value is not a string."""
    if key not in table:
        return None
    v = table[key]
    if not isinstance(v, str):
        raise DzsimError(f"{where}: {key} = {v!r} should be a string{f' ({kind})' if kind else ''}")
    path = base / v
    if not path.is_file():
        raise DzsimError(f"{where}: {key} = {v!r}: {path} does not exist")
    return path


def parse_surfaces(tables, name: str, base: Path) -> tuple[SurfaceSpec, ...]:
    if tables is None:
        return ()
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise DzsimError(f"{name} [[surfaces]]: should be one or more tables")
    return tuple(_surface(t, f"{name} [[surfaces]] #{n + 1}", base) for n, t in enumerate(tables))


def _surface(t: dict, where: str, base: Path) -> SurfaceSpec:
    for k in t:
        if k not in SURFACE_KEYS:
            raise DzsimError(f"{where}: unknown key {k!r}; expected one of {', '.join(sorted(SURFACE_KEYS))}")
    color = vector(t, "color", (1.0, 1.0, 1.0), where, unit_range=True)
    opacity = number(t, "opacity", 1.0, where, unit_range=True)
    first_id = integer(t, "first_id", None, where, 1, MAX_FACE_IDS - 1)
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
    g = {"centre": vector(t, "centre", (0.0, 0.0, 0.0), where)}
    if kind == "sphere":
        g["radius"] = number(t, "radius", 1.0, where, positive=True)
        g["segments"] = integer(t, "segments", 24, where, 4, 1024)
    elif kind == "box":
        g["size"] = vector(t, "size", (1.0, 1.0, 1.0), where)
        if any(s <= 0 for s in g["size"]):
            raise DzsimError(f"{where}: size = {list(g['size'])} should be > 0 on every axis")
    else:
        g["normal"] = vector(t, "normal", (0.0, 0.0, 1.0), where)
        if np.linalg.norm(g["normal"]) == 0:
            raise DzsimError(f"{where}: normal = {list(g['normal'])} should not be zero")
        g["size"] = number(t, "size", 1.0, where, positive=True)
    return SurfaceSpec(where, None, kind, g, color, opacity, first_id)


# ---------------------------------------------------------------- meshes

def sphere_mesh(centre, radius, segments) -> Mesh:
    rings = max(segments // 2, 2)
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([np.sin(theta)[:, None] * np.cos(phi), np.sin(theta)[:, None] * np.sin(phi),
                     np.broadcast_to(np.cos(theta)[:, None], (len(theta), segments))], axis=-1).reshape(-1, 3)
    nodes = np.concatenate([[[0, 0, 1]], ring, [[0, 0, -1]]]) * radius + np.asarray(centre)
    south = len(nodes) - 1
    tris = []
    for j in range(segments):
        jn = (j + 1) % segments
        tris.append((0, 1 + j, 1 + jn))
        for r in range(len(theta) - 1):
            a, b = 1 + r * segments + j, 1 + r * segments + jn
            c, d = a + segments, b + segments
            tris += [(a, c, d), (a, d, b)]
        last = 1 + (len(theta) - 1) * segments
        tris.append((last + j, south, last + jn))
    return Mesh(nodes.astype(np.float64), np.asarray(tris, np.int64))


def box_mesh(centre, size) -> Mesh:
    c, h = np.asarray(centre), np.asarray(size) / 2
    corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], np.float64) * h + c
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tris = [t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))]
    return Mesh(corners, np.asarray(tris, np.int64))


def plane_mesh(centre, normal, size) -> Mesh:
    n = np.asarray(normal, np.float64)
    n /= np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    h = size / 2
    c = np.asarray(centre)
    nodes = np.array([c - h * u - h * w, c + h * u - h * w, c + h * u + h * w, c - h * u + h * w])
    return Mesh(nodes, np.array([(0, 1, 2), (0, 2, 3)], np.int64))


def file_mesh(path: Path, where: str) -> Mesh:
    import meshio
    try:
        m = meshio.read(path)
    except Exception as e:      # meshio raises many kinds
        raise DzsimError(f"{where}: cannot read {path.name} as a VTK mesh ({e})") from None
    tris = []
    for block in m.cells:
        conn = np.asarray(block.data, np.int64)
        if block.type == "triangle":
            tris.append(conn)
        elif block.type == "quad":
            tris += [conn[:, [0, 1, 2]], conn[:, [0, 2, 3]]]
        elif block.type in ("vertex", "line"):
            continue
        else:
            raise DzsimError(f"{where}: {path.name} has {block.type} cells; a surface takes triangles and quads "
                             f"(volume meshes belong in [[grids]])")
    if not tris:
        raise DzsimError(f"{where}: {path.name} has no triangle or quad cells")
    return Mesh(np.asarray(m.points, np.float64)[:, :3], np.concatenate(tris))


def surface_mesh(spec: SurfaceSpec) -> Mesh:
    if spec.file is not None:
        return file_mesh(spec.file, spec.where)
    g = spec.geometry
    if spec.synthetic == "sphere":
        return sphere_mesh(g["centre"], g["radius"], g["segments"])
    if spec.synthetic == "box":
        return box_mesh(g["centre"], g["size"])
    return plane_mesh(g["centre"], g["normal"], g["size"])
