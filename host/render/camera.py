"""Camera and depth (SPEC §4): view frame, per-pixel rays, projection, hither/yon, normalized z.

Screen coordinates are pixels: x to the right, y downward, pixel (px, py)'s centre at
(px + 1/2, py + 1/2).  Every ray is written P(d) = origin + d * direction with the direction's
component along the view vector v equal to 1, so d is the SPEC's depth in both projections.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from host.errors import DzsimError
from host.geometry.grid import bounds, dot3, norm3
from host.scene.values import MIN_EXTENT
from hwsim.kernels import parallel_kernel


@dataclass(frozen=True)
class Camera:
    projection: str          # orthographic | perspective
    width: int               # pixels
    height: int              # pixels
    centre: np.ndarray       # (3,) bounding-box centre C
    radius: float            # half the bounding-box diagonal r
    view: np.ndarray         # (3,) unit view direction v (toward the scene)
    right: np.ndarray        # (3,) unit
    up: np.ndarray           # (3,) unit (up')
    fov: float               # degrees, full angle of the shorter image side (perspective)
    hither: float            # n, depth units (world)
    yon: float               # f
    zoom: float = 1.0        # [camera] zoom (README extension of SPEC §4): the image shows 1/zoom of 2r

    @property
    def pixel_size(self) -> float:
        """s = 2r / (zoom min(width, height)): world units per pixel at the centre plane (zoom 1: SPEC §4)."""
        return 2.0 * self.radius / (self.zoom * min(self.width, self.height))

    @property
    def eye(self) -> np.ndarray:
        """Perspective eye point; for orthographic, the centre of the ray-start plane."""
        if self.projection == "perspective":
            return self.centre - self.view * self.radius / math.sin(math.radians(self.fov) / 2)
        return self.centre - 2.0 * self.radius * self.view

    @property
    def _tan_scale(self) -> float:
        return math.tan(math.radians(self.fov) / 2) / self.radius

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel (origin, direction), each (height, width, 3); dot(direction, view) = 1.

        Pixel (px, py) sits at u = (px + 1/2 - width/2) s right and w = (height/2 - (py + 1/2)) s up of the
        centre, s = `pixel_size`; orthographic rays start there on the ray-start plane and run along v,
        perspective rays start at the eye with direction v + (u k) right + (w k) up, k = tan(fov/2) / r."""
        origin, direction = np.empty((self.height, self.width, 3)), np.empty((self.height, self.width, 3))
        perspective = self.projection != "orthographic"
        _rays(self.eye, self.view, self.right, self.up, self.pixel_size, self._tan_scale if perspective else 0.0,
              perspective, origin, direction)
        return origin, direction

    def depth(self, points: np.ndarray) -> np.ndarray:
        """Depth d of world points (..., 3) along v from the ray-start plane or the eye."""
        return dot3(points - self.eye, self.view)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World points (N, 3) -> screen x, y (pixels) and normalized depth z."""
        rel = points - self.eye
        d = dot3(rel, self.view)
        u = dot3(rel, self.right)
        w = dot3(rel, self.up)
        if self.projection == "perspective":
            k = self._tan_scale
            u = u / (d * k)
            w = w / (d * k)
        s = self.pixel_size
        return u / s + self.width / 2, self.height / 2 - w / s, self.normalize(d)

    def normalize(self, d):
        """Depth -> normalized z in [0, 1] over [hither, yon] (SPEC §4)."""
        n, f = self.hither, self.yon
        if self.projection == "perspective":
            return (1.0 / n - 1.0 / d) / (1.0 / n - 1.0 / f)
        return (d - n) / (f - n)

    def denormalize(self, z):
        """Normalized z -> depth d (inverse of `normalize`)."""
        n, f = self.hither, self.yon
        if self.projection == "perspective":
            return 1.0 / (1.0 / n - np.asarray(z) * (1.0 / n - 1.0 / f))
        return n + np.asarray(z) * (f - n)


@parallel_kernel
def _rays(eye, view, right, up, s, k, perspective, origin, direction):
    """`Camera.rays` into origin, direction (H, W, 3), row by row."""
    height, width = origin.shape[0], origin.shape[1]
    for py in prange(height):
        w = ((height / 2) - (py + 0.5)) * s
        for px in range(width):
            u = ((px + 0.5) - width / 2) * s
            for c in range(3):
                if perspective:
                    origin[py, px, c] = eye[c]
                    direction[py, px, c] = (view[c] + (u * k) * right[c]) + (w * k) * up[c]
                else:
                    origin[py, px, c] = (eye[c] + u * right[c]) + w * up[c]
                    direction[py, px, c] = view[c]


def make_camera(nodes: np.ndarray, projection="orthographic", azimuth=30.0, elevation=20.0, fov=30.0,
                width=256, height=256, depth_margin=0.0, where="[camera]", zoom=1.0) -> Camera:
    """The SPEC §4 camera for a set of grid nodes (N, 3), hither/yon hugging them."""
    lo, hi = bounds(nodes)
    centre = (lo + hi) / 2
    across = float(np.max(hi - lo))
    if not across >= MIN_EXTENT:
        raise DzsimError(f"{where}: the grid's bounding box is {across:.3g} across (world units; 0: all nodes at "
                         f"one point); at least {MIN_EXTENT:g}")
    radius = norm3(hi - lo) / 2
    az, el = math.radians(azimuth), math.radians(elevation)
    e = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    v = -e
    up_hint = np.array([0.0, 1.0, 0.0]) if abs(elevation) > 89.9 else np.array([0.0, 0.0, 1.0])
    right = np.cross(v, up_hint)
    right /= norm3(right)
    up = np.cross(right, v)
    cam = Camera(projection, width, height, centre, radius, v, right, up, fov, 0.0, 1.0, zoom)
    d = cam.depth(nodes)
    n, f = float(d.min()), float(d.max())
    slack = depth_margin * (f - n)
    n, f = n - slack, f + slack
    if projection == "perspective" and n <= 0:
        raise DzsimError(f"{where}: depth_margin = {depth_margin} puts the hither plane at or behind the eye "
                         f"(hither depth {n:.4g}); use a smaller margin")
    if not f > n:
        f = n + max(radius, 1e-12) * 1e-9
    return Camera(projection, width, height, centre, radius, v, right, up, fov, n, f, zoom)
