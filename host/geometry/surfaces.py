"""Polygon surfaces in a scene, `[[surfaces]]` (docs/additional-uses.md): triangle meshes with a colour
and an opacity, read from a .vtk / .vtu file or built by a generator (sphere; box: 12 triangles;
plane: 2 triangles).  Every triangle gets its own face id (the item buffer's polygon id), numbered
after the grids'.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.errors import DzsimError
from host.geometry.grid import as_float64, norm3
from host.scene.items import SurfaceSpec


@dataclass(frozen=True)
class Mesh:
    """Triangles of a surface or primitive: nodes (N, 3) and triangles (T, 3) node indices."""

    nodes: np.ndarray
    tris: np.ndarray
    outward: np.ndarray | None = None     # (T, 3) outward normals (closed primitives), else None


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
    n /= norm3(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, helper)
    u /= norm3(u)
    w = np.cross(n, u)
    h = size / 2
    c = np.asarray(centre)
    nodes = np.array([c - h * u - h * w, c + h * u - h * w, c + h * u + h * w, c - h * u + h * w])
    return Mesh(nodes, np.array([(0, 1, 2), (0, 2, 3)], np.int64))


def file_mesh(path: Path, where: str) -> Mesh:
    import meshio
    try:
        m = meshio.read(path)
    except Exception as e:      # noqa: BLE001 - meshio raises many kinds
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
    return Mesh(as_float64(m.points)[:, :3], np.concatenate(tris))


def surface_mesh(spec: SurfaceSpec) -> Mesh:
    if spec.file is not None:
        return file_mesh(spec.file, spec.where)
    g = spec.geometry
    if spec.synthetic == "sphere":
        return sphere_mesh(g["centre"], g["radius"], g["segments"])
    if spec.synthetic == "box":
        return box_mesh(g["centre"], g["size"])
    return plane_mesh(g["centre"], g["normal"], g["size"])
