"""Primitives other than grids, `[[primitives]]` (docs/additional-uses.md): cylinders and cones.

The paper: "Primitives other than grids, for example radiation beam boundaries, can also be
included by simply assigning identification numbers to them."  A primitive is a closed,
tessellated surface of revolution about the axis `start` -> `end`, composited as a coloured
`boundary` or, as a `region`, a volume with its own transfer function.  Its triangles get face ids
after the grids' and surfaces'.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.errors import DzsimError
from host.faces import MAX_FACE_IDS
from host.surfaces import Mesh, integer, number, vector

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
    if tables is None:
        return ()
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise DzsimError(f"{name} [[primitives]]: should be one or more tables")
    return tuple(_primitive(t, f"{name} [[primitives]] #{n + 1}") for n, t in enumerate(tables))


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
    start, end = vector(t, "start", None, where), vector(t, "end", None, where)
    if np.linalg.norm(np.subtract(end, start)) == 0:
        raise DzsimError(f"{where}: start and end should differ (the axis has zero length)")
    if shape == "cylinder":
        if "radii" in t:
            raise DzsimError(f"{where}: a cylinder takes radius = r, not radii")
        r = number(t, "radius", None, where, positive=True)
        if r is None:
            raise DzsimError(f"{where}: a cylinder needs radius = r")
        radii = (r, r)
    else:
        if "radius" in t:
            raise DzsimError(f"{where}: a cone takes radii = [r_start, r_end], not radius")
        if "radii" not in t:
            raise DzsimError(f"{where}: a cone needs radii = [r_start, r_end]")
        radii = vector(t, "radii", None, where, n=2)
        if min(radii) < 0 or max(radii) <= 0:
            raise DzsimError(f"{where}: radii = {list(radii)} should be >= 0 with at least one > 0")
    segments = integer(t, "segments", 32, where, 3, 4096)
    caps = t.get("caps", True)
    if not isinstance(caps, bool):
        raise DzsimError(f"{where}: caps = {caps!r} should be a boolean")
    mode = t.get("mode", "boundary")
    if mode not in ("boundary", "region"):
        raise DzsimError(f"{where}: mode = {mode!r}; expected 'boundary' or 'region'")
    first_id = integer(t, "first_id", None, where, 1, MAX_FACE_IDS - 1)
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


def parse_transfer_table(t, where):
    """(range or None, points) of a transfer table, by the scene's [transfer] parser (its rules and messages)."""
    from host.scene import parse_transfer
    if not isinstance(t, dict):
        raise DzsimError(f"{where}: should be a table")
    if "points" not in t and "colormap" not in t:
        raise DzsimError(f"{where}: needs points = [[t, r, g, b, sigma], ...] or colormap = \"NAME\"")
    rng, percentiles, points, _ = parse_transfer(t, where)
    if percentiles is not None:
        raise DzsimError(f"{where}: range = \"percentile\" is for the scene's [transfer]; give [lo, hi] or leave it "
                         f"out for the scene's range")
    return rng, points


def primitive_mesh(p: PrimitiveSpec) -> Mesh:
    """Side facets, then caps; each triangle with its outward normal."""
    a, b = np.asarray(p.start, np.float64), np.asarray(p.end, np.float64)
    axis = b - a
    length = np.linalg.norm(axis)
    k = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(k[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(k, helper)
    u /= np.linalg.norm(u)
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
    t_along = (centroid - a) @ k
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
