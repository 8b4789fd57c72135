"""Built-in synthetic grids with analytic node fields, and the triangle-soup workload.

Every grid carries node fields "x", "y", "z" (coordinates) and "analytic", a smooth
function of world position in [0, 1] that `box_field` / `shell_field` evaluate anywhere:

- warped_box: analytic = exp(-|p - (0.5, 0.5, 0.5)|^2 / (2 * 0.25^2)), a Gaussian blob.
- spherical_shell: with r = |p|, t = (r - inner) / (outer - inner) clamped to [0, 1],
  azimuth phi and polar angle theta of p,
  analytic = sin^2(pi t) * (0.5 + 0.5 * cos(3 phi) * sin(theta)).

Scene files reach the grids through `make(name, keys, where)`; `GENERATORS` maps the
scene names to the generator functions.
"""
from __future__ import annotations

import inspect
import math

import numpy as np

from host import budget
from host.errors import DzsimError
from host.geometry.grid import Q_NAMES, StructuredBlock, StructuredGrid, UnstructuredGrid
from host.scene.values import MAX_FACE_ID

MAX_RADIUS = 1e6            # spherical_shell inner / outer, world units
BLOB_SIGMA = 0.25

# Kuhn decomposition of a VTK-ordered hexahedron: the 6 monotone edge paths from local
# node 0 = (i, j, k) to local node 6 = (i+1, j+1, k+1).  Translation invariant, hence conforming.
_HEX_OFFSETS = ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))
_HEX_TETS = np.array([(0, 1, 2, 6), (0, 1, 5, 6), (0, 3, 2, 6), (0, 3, 7, 6), (0, 4, 5, 6), (0, 4, 7, 6)])


# ---------------------------------------------------------------- analytic fields

def box_field(xyz: np.ndarray) -> np.ndarray:
    """warped_box's analytic field at points xyz (..., 3): a Gaussian blob at the cube centre, in (0, 1]."""
    d2 = np.sum((np.asarray(xyz, dtype=np.float64) - 0.5) ** 2, axis=-1)
    return np.exp(-d2 / (2 * BLOB_SIGMA ** 2))


def shell_field(xyz: np.ndarray, inner: float = 0.5, outer: float = 1.0) -> np.ndarray:
    """spherical_shell's analytic field at points xyz (..., 3), in [0, 1]; zero on both spheres."""
    xyz = np.asarray(xyz, dtype=np.float64)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    r = np.sqrt(x * x + y * y + z * z)
    t = np.clip((r - inner) / (outer - inner), 0.0, 1.0)
    sin_theta = np.divide(np.hypot(x, y), r, out=np.zeros_like(r), where=r > 0)
    return np.sin(np.pi * t) ** 2 * (0.5 + 0.5 * np.cos(3 * np.arctan2(y, x)) * sin_theta)


def _block(dims: tuple[int, int, int], x: np.ndarray, y: np.ndarray, z: np.ndarray,
           analytic) -> StructuredBlock:
    """A block from coordinate arrays shaped (nk, nj, ni); `analytic` maps (N, 3) points to (N,)."""
    xyz = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    fields = {"x": xyz[:, 0].copy(), "y": xyz[:, 1].copy(), "z": xyz[:, 2].copy(), "analytic": analytic(xyz)}
    return StructuredBlock(dims=dims, xyz=xyz, fields=fields)


# ---------------------------------------------------------------- key validation

def _dims(value):
    if (not isinstance(value, (list, tuple)) or len(value) != 3
            or not all(isinstance(d, (int, np.integer)) and not isinstance(d, bool) for d in value)):
        raise ValueError("a list of 3 integers [ni, nj, nk]")
    dims = tuple(int(d) for d in value)
    if min(dims) < 2:
        raise ValueError("3 integers each at least 2")
    return dims


def _number(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False):
    interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def check(value):
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
        v = float(value) if ok else math.nan
        if not (ok and (lo < v if lo_open else lo <= v) and (v < hi if hi_open else v <= hi)):
            raise ValueError(f"a number in {interval}")
        return v
    return check


def _integer(lo: int, hi: int):
    def check(value):
        if (not isinstance(value, (int, np.integer)) or isinstance(value, bool)
                or not lo <= value <= hi):
            raise ValueError(f"an integer from {lo} to {hi}")
        return int(value)
    return check


def _angle_pair(value):
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(a, (int, float, np.integer, np.floating)) and not isinstance(a, bool)
                       for a in value)):
        raise ValueError("a list of 2 polar angles [from, to] in degrees")
    a, b = float(value[0]), float(value[1])
    if not 0 < a < b < 180:
        raise ValueError("2 polar angles in degrees with 0 < from < to < 180")
    return (a, b)


def _shell_cross(v: dict):
    if not v["outer"] > v["inner"]:
        return "outer", f"a radius greater than inner = {v['inner']:g}"
    if not v["sweep"] / (v["dims"][1] - 1) < 180:
        return "dims", f"nj large enough that each cell spans under 180 degrees of the {v['sweep']:g} degree sweep"
    return None


_CHECKS = {
    "warped_box": ({"dims": _dims, "warp": _number(-0.25, 0.25)}, None),
    "spherical_shell": ({"dims": _dims, "inner": _number(0, MAX_RADIUS, lo_open=True),
                         "outer": _number(0, MAX_RADIUS, lo_open=True),
                         "sweep": _number(0, 360, lo_open=True), "polar": _angle_pair}, _shell_cross),
    "triangle_soup": ({"count": _integer(1, MAX_FACE_ID), "pixels": _number(0, math.inf, True, True),
                       "width": _integer(1, 1 << 16), "height": _integer(1, 1 << 16),
                       "seed": _integer(0, (1 << 63) - 1)}, None),
}


def _validated(name: str, keys: dict, where: str) -> dict:
    """All of `name`'s arguments (defaults filled in), checked and converted; DzsimError naming `where`."""
    params = inspect.signature(_PUBLIC[name]).parameters
    for key in keys:
        if key not in params:
            raise DzsimError(f"{where}: unknown key '{key}' for synthetic '{name}', "
                             f"expected one of: {', '.join(params)}")
    values = {k: p.default for k, p in params.items()} | dict(keys)
    checks, cross = _CHECKS[name]
    for key, check in checks.items():
        try:
            values[key] = check(values[key])
        except ValueError as e:
            raise DzsimError(f"{where}: key '{key}' = {values[key]!r}, expected {e}") from None
    problem = cross(values) if cross else None
    if problem:
        key, expected = problem
        raise DzsimError(f"{where}: key '{key}' = {values[key]!r}, expected {expected}")
    return values


# ---------------------------------------------------------------- generators

def warped_box(dims=(17, 17, 17), warp=0.15) -> StructuredGrid:
    """The unit cube with parameters (u, v, w) in [0, 1]^3 mapped by
    x = u + warp sin(pi v) sin(pi w), y = v + warp sin(pi w) sin(pi u), z = w + warp sin(pi u) sin(pi v).

    For |warp| <= 0.25 the map's Jacobian is strictly diagonally dominant, so no cell inverts.
    """
    a = _validated("warped_box", {"dims": dims, "warp": warp}, "warped_box()")
    ni, nj, nk = a["dims"]
    u = np.linspace(0.0, 1.0, ni)[None, None, :]
    v = np.linspace(0.0, 1.0, nj)[None, :, None]
    w = np.linspace(0.0, 1.0, nk)[:, None, None]
    su, sv, sw = np.sin(np.pi * u), np.sin(np.pi * v), np.sin(np.pi * w)
    shape = (nk, nj, ni)
    x = np.broadcast_to(u + a["warp"] * sv * sw, shape)
    y = np.broadcast_to(v + a["warp"] * sw * su, shape)
    z = np.broadcast_to(w + a["warp"] * su * sv, shape)
    return StructuredGrid((_block(a["dims"], x, y, z, box_field),), "synthetic:warped_box")


def spherical_shell(dims=(9, 33, 17), inner=0.5, outer=1.0, sweep=360.0, polar=(30.0, 150.0)) -> StructuredGrid:
    """A spherical shell (a grid with a hole: rays leave it at the cavity and re-enter).

    i runs over radius inner..outer, j over azimuth 0..sweep degrees (from +x toward +y),
    k over polar angle polar[0]..polar[1] degrees from +z.  With sweep == 360 the j = nj-1
    plane is a bitwise copy of j = 0: an O-grid seam.
    """
    a = _validated("spherical_shell", {"dims": dims, "inner": inner, "outer": outer, "sweep": sweep,
                                       "polar": polar}, "spherical_shell()")
    ni, nj, nk = a["dims"]
    r = np.linspace(a["inner"], a["outer"], ni)[None, None, :]
    phi = np.radians(np.linspace(0.0, a["sweep"], nj))[None, :, None]
    theta = np.radians(np.linspace(a["polar"][0], a["polar"][1], nk))[:, None, None]
    x = r * np.sin(theta) * np.cos(phi)
    y = r * np.sin(theta) * np.sin(phi)
    z = np.broadcast_to(r * np.cos(theta), x.shape).copy()
    if a["sweep"] == 360.0:
        for c in (x, y, z):
            c[:, -1, :] = c[:, 0, :]
    block = _block(a["dims"], x, y, z, lambda p: shell_field(p, a["inner"], a["outer"]))
    return StructuredGrid((block,), "synthetic:spherical_shell")


def tetrahedralize(grid: StructuredGrid) -> UnstructuredGrid:
    """Split every hexahedral cell into 6 positively oriented tetrahedra around its (i,j,k)-(i+1,j+1,k+1) diagonal.

    Points are the structured nodes, block after block (seam duplicates stay distinct);
    tets come hex by hex (i fastest, then j, then k), 6 per hex.  Node fields (and q, as
    Q_NAMES) present in every block become point data.
    """
    points, tets, start = [], [], 0
    for b in grid.blocks:
        ni, nj, nk = b.dims
        corner = np.arange(b.n_nodes).reshape(nk, nj, ni)[:-1, :-1, :-1].ravel()
        offsets = np.array([di + ni * (dj + nj * dk) for di, dj, dk in _HEX_OFFSETS])
        hexes = start + corner[:, None] + offsets[None, :]
        tets.append(hexes[:, _HEX_TETS].reshape(-1, 4))
        points.append(b.xyz)
        start += b.n_nodes
    points = np.concatenate(points).astype(np.float64)
    tets = np.concatenate(tets).astype(np.int64)
    p = points[tets]
    volume6 = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    tets[volume6 < 0] = tets[volume6 < 0][:, [0, 2, 1, 3]]

    names = set.intersection(*(set(b.fields) for b in grid.blocks))
    point_data = {n: np.concatenate([b.fields[n] for b in grid.blocks]).astype(np.float64)
                  for n in sorted(names)}
    if all(b.q is not None for b in grid.blocks):
        q = np.concatenate([b.q for b in grid.blocks])
        point_data.update({n: q[:, c].astype(np.float64) for c, n in enumerate(Q_NAMES)})
    return UnstructuredGrid(points, (("tetra", tets),), point_data, grid.source + ":tets")


def warped_box_tets(dims=(17, 17, 17), warp=0.15) -> UnstructuredGrid:
    """`warped_box` split into tetrahedra."""
    return tetrahedralize(warped_box(dims, warp))


def spherical_shell_tets(dims=(9, 33, 17), inner=0.5, outer=1.0, sweep=360.0,
                         polar=(30.0, 150.0)) -> UnstructuredGrid:
    """`spherical_shell` split into tetrahedra."""
    return tetrahedralize(spherical_shell(dims, inner, outer, sweep, polar))


def triangle_soup(count=100000, pixels=50.0, width=256, height=256, seed=1) -> np.ndarray:
    """`count` independent screen-facing equilateral triangles of area `pixels` pixel^2.

    Returns a structured array with fields x, y ((3,) float64 pixels, row 0 at the top),
    z ((3,) float64 normalised depth, one value per triangle, in (0.01, 0.99)) and id
    (uint32, 1..count).  Centres, rotations and depths come from numpy's default_rng(seed)
    in that order; every vertex lies inside [0, width] x [0, height].  All triangles
    wind counter-clockwise as seen on screen.
    """
    a = _validated("triangle_soup", {"count": count, "pixels": pixels, "width": width,
                                     "height": height, "seed": seed}, "triangle_soup()")
    return _soup(a, "triangle_soup()")


def make_triangle_soup(keys: dict, where: str, width: int, height: int) -> np.ndarray:
    """`triangle_soup` from scene keys (count, pixels, seed) and the camera's image size."""
    for key in ("width", "height"):
        if key in keys:
            raise DzsimError(f"{where}: unknown key '{key}' for synthetic 'triangle_soup', "
                             "expected count, pixels or seed (the image size comes from [camera])")
    a = _validated("triangle_soup", dict(keys, width=width, height=height), where)
    per_triangle = budget.BYTES_PER_TRIANGLE + min(a["pixels"], width * height) * budget.BYTES_PER_FRAGMENT
    budget.check(where, f"count = {a['count']:,} triangles of {a['pixels']:g} pixels", a["count"] * per_triangle)
    return _soup(a, where)


def _soup(a: dict, where: str) -> np.ndarray:
    n, area, w, h = a["count"], a["pixels"], a["width"], a["height"]
    radius = math.sqrt(4 * area / (3 * math.sqrt(3)))
    if 2 * radius > min(w, h):
        biggest = 3 * math.sqrt(3) / 4 * (min(w, h) / 2) ** 2
        raise DzsimError(f"{where}: key 'pixels' = {area!r}, expected at most {biggest:.6g} "
                         f"so that a triangle fits in the {w} x {h} image")
    rng = np.random.default_rng(a["seed"])
    cx = rng.uniform(radius, w - radius, n)
    cy = rng.uniform(radius, h - radius, n)
    angle = rng.uniform(0.0, 2 * np.pi, n)[:, None] + np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
    depth = rng.uniform(0.01, 0.99, n)
    soup = np.zeros(n, dtype=[("x", np.float64, 3), ("y", np.float64, 3), ("z", np.float64, 3), ("id", np.uint32)])
    soup["x"] = cx[:, None] + radius * np.cos(angle)
    soup["y"] = cy[:, None] - radius * np.sin(angle)
    soup["z"] = depth[:, None]
    soup["id"] = np.arange(1, n + 1, dtype=np.uint32)
    return soup


_PUBLIC = {"warped_box": warped_box, "spherical_shell": spherical_shell, "triangle_soup": triangle_soup}

GENERATORS = {
    "warped_box": warped_box,
    "spherical_shell": spherical_shell,
    "warped_box_tets": warped_box_tets,
    "spherical_shell_tets": spherical_shell_tets,
}
_BASE = {"warped_box": "warped_box", "spherical_shell": "spherical_shell",
         "warped_box_tets": "warped_box", "spherical_shell_tets": "spherical_shell"}


def make(name: str, keys: dict, where: str) -> StructuredGrid | UnstructuredGrid:
    """Build the synthetic grid `name` from scene keys (dims = [ni, nj, nk] plus its own keys)."""
    if name not in GENERATORS:
        raise DzsimError(f"{where}: unknown synthetic grid '{name}', expected one of: "
                         f"{', '.join(GENERATORS)} (or triangle_soup)")
    args = _validated(_BASE[name], keys, where)
    nodes = math.prod(args["dims"])
    ids_per_node = 12 if name.endswith("_tets") else 3          # 6 tetrahedra per hexahedron: ~12 faces per node
    budget.check(where, f"dims = {list(args['dims'])}: {nodes:,} nodes",
                 nodes * ids_per_node * budget.BYTES_PER_FACE_ID)
    return GENERATORS[name](**args)


def box_nodes(dims, spacing=(1.0, 1.0, 1.0)) -> np.ndarray:
    """(N, 3) nodes of an axis-aligned lattice with node dims (ni, nj, nk), i fastest."""
    ni, nj, nk = dims
    k, j, i = np.meshgrid(np.arange(nk), np.arange(nj), np.arange(ni), indexing="ij")
    return np.stack([i.ravel() * spacing[0], j.ravel() * spacing[1], k.ravel() * spacing[2]], axis=1).astype(float)
