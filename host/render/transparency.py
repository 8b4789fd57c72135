"""Order-independent transparency for polygon scenes, the paper's optimized way
(`transparency = "optimized"`, docs/additional-uses.md, "Transparency: the paper's two ways").

"first rendering all opaque polygons and removing them from the list of polygons.  Then a
back-to-front ordered rendering of transparent polygons can generate the correct shade."
One classic item-buffer pass over the opaque polygons, the host's write of their depth into the
unit's `previous_Z`, then the back-to-front double-Z peel of the transparent polygons, each layer
composited over the opaque colour: C = a rgb + (1 - a) C, A = a + (1 - a) A.  The full ordering
(`transparency = "full"`) is host.faces.ids'.  The unit and its programs are unchanged in both.
"""
from __future__ import annotations

import numpy as np

from host.faces.ids import KIND_COLOUR
from host.faces.table import decode_rgb
from host.render.driver import build_unit, run_peel
from host.render.records import peel_stats
from microcode.assembler import builtin_program

UNBOUNDED_LEVELS = ("layers",)      # unit levels whose passes do not start from the unit's previous_Z


def split_opaque(prepared) -> tuple[np.ndarray, np.ndarray]:
    """(opaque, transparent) masks over the prepared triangles."""
    mt = prepared.ids
    tris = prepared.triangles
    kind = mt.kind[tris["id"]]
    own = mt.owner[tris["id"]]
    opacity = np.where(kind == KIND_COLOUR, mt.colours[np.maximum(own, 0), 3] if len(mt.colours) else 0.0, 0.0)
    opaque = (kind == KIND_COLOUR) & (opacity >= 1.0)
    return opaque, ~opaque


class OverCompositor:
    """The optimized way's compositor (a `host.render.composite.Compositor`): the opaque layer (`add_opaque`), then
    each transparent layer over it, back to front: C = a rgb + (1 - a) C, A = a + (1 - a) A."""

    def __init__(self, prepared):
        self.ids = prepared.ids
        self.rgba = np.zeros((prepared.height, prepared.width, 4))
        self.bound = None
        self.opaque = self.blends = 0

    def add_opaque(self, ids: np.ndarray, bound: np.ndarray | None) -> None:
        """The opaque pass's ids; `bound`: its stored depths when the host drops the transparent layers at
        or behind them (a level that does not start from previous_Z), else None."""
        mt = self.ids
        hit = ids > 0
        col = mt.colours[np.maximum(mt.owner[ids], 0)] if len(mt.colours) else np.zeros(ids.shape + (4,))
        self.rgba[hit, :3] = col[hit, :3]
        self.rgba[hit, 3] = 1.0
        self.opaque = int(hit.sum())
        self.bound = bound

    def add_layer(self, ids: np.ndarray, stored: np.ndarray) -> None:
        mt, rgba = self.ids, self.rgba
        m = ids > 0
        if self.bound is not None:
            m &= stored < self.bound
        c = mt.colours[np.maximum(mt.owner[ids], 0)]
        a = np.where(m, c[..., 3], 0.0)
        rgba[..., :3] = a[..., None] * c[..., :3] + (1.0 - a[..., None]) * rgba[..., :3]
        rgba[..., 3] = a + (1.0 - a) * rgba[..., 3]
        self.blends += int(m.sum())

    def finish(self) -> np.ndarray:
        return self.rgba

    def stats(self) -> dict:
        return {"layers": self.blends + self.opaque, "surface_blends": self.blends}


def run_optimized(prepared, config, fidelity, writer=None, bar=None) -> tuple[np.ndarray, dict]:
    """Two peels: the opaque polygons' one classic pass, then the transparent ones back to front from
    the opaque depth as the starting previous_Z."""
    p = prepared
    tris = p.triangles
    opaque, transparent = split_opaque(p)
    comp = OverCompositor(p)
    # 1. the opaque polygons, one classic pass
    # (the layers level takes only double-Z programs: its opaque pass runs at the functional level)
    ua = build_unit(p, config, builtin_program("classic"), "functional" if fidelity in UNBOUNDED_LEVELS else fidelity)
    pa = run_peel(ua, tris[opaque], on_layer=writer, progress=bar)
    rgb, stored = ua.read_back()
    # 2. the transparent polygons, back to front, bounded by the opaque depth
    ub = build_unit(p, config, builtin_program("double_z_back_to_front"), fidelity)
    if ub.sorts and ub.fidelity == "sampled":      # the bound below needs a level that reads previous_Z
        ub = ub.unsorted()
    # The bound: a host depth write into previous_Z (yon where no opaque polygon).  A level that
    # derives its layers without reading previous_Z (the layers level) cannot take it; there the
    # host drops the layers at or behind the opaque depth instead, and the peel runs its passes.
    bound = "host_discard" if ub.fidelity in UNBOUNDED_LEVELS else "previous_z"
    comp.add_opaque(decode_rgb(rgb), stored if bound == "host_discard" else None)
    after_opaque = None if writer is None else (lambda k, ids, z: writer(len(pa) + k, ids, z))
    pb = run_peel(ub, tris[transparent], comp, after_opaque, bar, previous_z=stored if bound == "previous_z" else None)
    h, w = p.height, p.width
    record = {"mode": "optimized", "opaque_triangles": int(opaque.sum()),
              "transparent_triangles": int(transparent.sum()),
              "opaque_passes": len(pa), "transparent_passes": len(pb), "bound": bound,
              "host_depth_write_bytes": int(h * w * ub.depth.word_bytes) if bound == "previous_z" else 0}
    return comp.finish(), peel_stats(p, [(ua, pa), (ub, pb)], comp, record)
