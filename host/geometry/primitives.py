"""Primitives other than grids, `[[primitives]]` (docs/additional-uses.md): cylinders and cones.

The paper: "Primitives other than grids, for example radiation beam boundaries, can also be
included by simply assigning identification numbers to them."  A primitive is a closed,
tessellated surface of revolution about the axis `start` -> `end`, composited as a coloured
`boundary` or, as a `region`, a volume with its own transfer function.  Its triangles get face ids
after the grids' and surfaces'.
"""
from __future__ import annotations

import numpy as np

from host.geometry.grid import dot3, norm3
from host.geometry.surfaces import Mesh
from host.scene.items import PrimitiveSpec


def primitive_mesh(p: PrimitiveSpec) -> Mesh:
    """Side facets, then caps; each triangle with its outward normal."""
    a, b = np.asarray(p.start, np.float64), np.asarray(p.end, np.float64)
    axis = b - a
    length = norm3(axis)
    k = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(k[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(k, helper)
    u /= norm3(u)
    w = np.cross(k, u)
    phi = np.linspace(0.0, 2 * np.pi, p.segments, endpoint=False)
    ring = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w          # (S, 3) unit
    r0, r1 = p.radii
    S = p.segments
    nodes = [a + r0 * ring, b + r1 * ring, a[None], b[None]]
    nodes = np.concatenate(nodes)
    ca, cb = 2 * S, 2 * S + 1
    tris = []
    for j in range(S):
        jn = (j + 1) % S
        if r0 > 0:
            tris.append((j, jn, S + jn))
        if r1 > 0:
            tris.append((j, S + jn, S + j))
        if p.caps and r0 > 0:
            tris.append((ca, jn, j))
        if p.caps and r1 > 0:
            tris.append((cb, S + j, S + jn))
    tris = np.asarray(tris, np.int64)
    pts = nodes[tris]
    n = np.cross(pts[:, 1] - pts[:, 0], pts[:, 2] - pts[:, 0])
    centroid = pts.mean(axis=1)
    # Outward: away from the axis for side facets, along -k / +k for the start / end caps.
    t_along = dot3(centroid - a, k)
    foot = a + np.outer(t_along, k)
    away = centroid - foot
    cap0 = np.any(tris == ca, axis=1)
    cap1 = np.any(tris == cb, axis=1)
    away[cap0] = -k
    away[cap1] = k
    # side facets of a cone lean: the outward normal has a positive component along `away`.
    s = np.where(np.einsum("ij,ij->i", n, away) < 0, -1.0, 1.0)
    outward = n * s[:, None]
    return Mesh(nodes, tris, outward)
