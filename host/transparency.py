"""Order-independent transparency for polygon scenes, the paper's optimized way
(`transparency = "optimized"`, docs/additional-uses.md, "Transparency: the paper's two ways").

"first rendering all opaque polygons and removing them from the list of polygons.  Then a
back-to-front ordered rendering of transparent polygons can generate the correct shade."
One classic item-buffer pass over the opaque polygons, the host's write of their depth into the
unit's `previous_Z`, then the back-to-front double-Z peel of the transparent polygons, each layer
composited over the opaque colour: C = a rgb + (1 - a) C, A = a + (1 - a) A.  The full ordering
(`transparency = "full"`) is host.multigrid's.  The unit and its programs are unchanged in both.
"""
from __future__ import annotations

import numpy as np

from host.faces import decode_rgb
from host.multigrid import KIND_COLOUR
from microcode.assembler import builtin_program

UNBOUNDED_LEVELS = ("layers",)      # unit levels whose passes do not start from the unit's previous_Z
TIMED_SUMS = ("cycles", "simulated_seconds", "frame_cycles", "frame_seconds", "triangles_total",
              "fragments_total", "bus_bytes")


def _merge_timing(a: dict, b: dict) -> dict:
    """Whole-frame timing of two units run one after the other (opaque pass, then the peel)."""
    if not a:
        return b
    if not b:
        return a
    out = dict(b)
    for k in TIMED_SUMS:
        if k in a and k in b:
            out[k] = a[k] + b[k]
    out["passes"] = a.get("passes", 0) + b.get("passes", 0)
    for k in ("memory_bytes", "stall_cycles"):
        if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
            out[k] = {n: a[k].get(n, 0) + b[k].get(n, 0) for n in set(a[k]) | set(b[k])}
    s = out.get("simulated_seconds", 0.0)
    out["polys_per_second"] = out.get("triangles_total", 0) / s if s else 0.0
    out["fragments_per_second"] = out.get("fragments_total", 0) / s if s else 0.0
    fs = out.get("frame_seconds", 0.0)
    out["polys_per_second_with_readback"] = out.get("triangles_total", 0) / fs if fs else 0.0
    return out


def split_opaque(mp) -> tuple[np.ndarray, np.ndarray]:
    """(opaque, transparent) masks over the prepared triangles."""
    mt = mp.mixed
    tris = mp.prepared.triangles
    kind = mt.kind[tris["id"]]
    own = mt.owner[tris["id"]]
    opacity = np.where(kind == KIND_COLOUR, mt.colours[np.maximum(own, 0), 3] if len(mt.colours) else 0.0, 0.0)
    opaque = (kind == KIND_COLOUR) & (opacity >= 1.0)
    return opaque, ~opaque


def run_optimized(mp, config, fidelity, writer=None, bar=None) -> tuple[np.ndarray, dict]:
    from host.driver import build_unit
    p, mt = mp.prepared, mp.mixed
    tris = p.triangles
    opaque, transparent = split_opaque(mp)
    h, w = p.height, p.width
    rgba = np.zeros((h, w, 4))
    # 1. the opaque polygons, one classic pass
    # (the layers level takes only double-Z programs: its opaque pass runs at the functional level)
    ua = build_unit(p, config, builtin_program("classic"), "functional" if fidelity in UNBOUNDED_LEVELS else fidelity)
    ua.load_faces(tris[opaque])
    ra = ua.start_pass()
    rgb, stored = ua.read_back()
    ids = decode_rgb(rgb)
    if writer is not None:
        writer(0, ids, np.where(ids > 0, ua.depth.decode(stored), 1.0))
    hit = ids > 0
    col = mt.colours[np.maximum(mt.owner[ids], 0)] if len(mt.colours) else np.zeros((h, w, 4))
    rgba[hit, :3] = col[hit, :3]
    rgba[hit, 3] = 1.0
    # 2. the transparent polygons, back to front, bounded by the opaque depth
    ub = build_unit(p, config, builtin_program("double_z_back_to_front"), fidelity)
    ub.load_faces(tris[transparent])
    # The bound: a host depth write into previous_Z (yon where no opaque polygon).  A level that
    # derives its layers without reading previous_Z (the layers level) cannot take it; there the
    # host drops the layers at or behind the opaque depth instead, and the peel runs its passes.
    bound = "host_discard" if ub.fidelity in UNBOUNDED_LEVELS else "previous_z"
    if bound == "previous_z":
        ub.previous_z[...] = stored
    passes = []
    layers = blends = 0
    while True:
        r = ub.start_pass()
        passes.append(r)
        rgb, z = ub.read_back()
        ids = decode_rgb(rgb)
        if writer is not None:
            writer(1 + r.index, ids, np.where(ids > 0, ub.depth.decode(z), 1.0))
        if bar is not None:
            bar.update(f"transparent pass {r.index + 1}, {r.fragments:,} fragments")
        if not r.modified:
            break
        m = ids > 0
        if bound == "host_discard":
            m &= z < stored
        layers += int(m.sum())
        c = mt.colours[np.maximum(mt.owner[ids], 0)]
        a = np.where(m, c[..., 3], 0.0)
        # 3. over the opaque colour (premultiplied): C = a rgb + (1 - a) C
        rgba[..., :3] = a[..., None] * c[..., :3] + (1.0 - a[..., None]) * rgba[..., :3]
        rgba[..., 3] = a + (1.0 - a) * rgba[..., 3]
        blends += int(m.sum())
        if len(passes) > len(tris) + 2:
            raise RuntimeError("back-to-front peel did not end")
    all_passes = [ra] + passes
    stats = {
        "method": "peel",
        "fidelity": ub.fidelity,
        "program": f"{ua.program.name} + {ub.program.name}",
        "passes": len(all_passes),
        "faces": int(mt.streamed.sum()),
        "triangles": int(len(tris)),
        "fragments_per_pass": [q.fragments for q in all_passes],
        "writes_per_pass": [q.z_writes for q in all_passes],
        "fragments_total": int(sum(q.fragments for q in all_passes)),
        "writes_total": int(sum(q.z_writes for q in all_passes)),
        "composite": {"layers": layers + int(hit.sum()), "surface_blends": blends},
        "transparency": {
            "mode": "optimized",
            "opaque_triangles": int(opaque.sum()),
            "transparent_triangles": int(transparent.sum()),
            "opaque_passes": 1,
            "transparent_passes": len(passes),
            "bound": bound,
            "host_depth_write_bytes": int(h * w * ub.depth.word_bytes) if bound == "previous_z" else 0,
        },
    }
    ta, tb = ua.timing_summary(), ub.timing_summary()
    if ta or tb:
        timing = _merge_timing(ta, tb)
        timing.pop("passes", None)
        stats.update(timing)
        stats["cycles_per_pass"] = [q.cycles for q in all_passes]
        stats["counters_per_pass"] = [q.counters for q in all_passes]
        stats["transparency"]["opaque_cycles"] = ta.get("cycles")
        stats["transparency"]["transparent_cycles"] = tb.get("cycles")
    return rgba, stats
