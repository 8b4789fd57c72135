"""The stats of a render, built in one place: the peel's counters and timing, the scene record and the
mixed scenes' `uses` record (README "Stats")."""
from __future__ import annotations

TIMED_SUMS = ("cycles", "simulated_seconds", "frame_cycles", "frame_seconds", "triangles_total",
              "fragments_total", "bus_bytes")


def peel_stats(prepared, runs: list, comp=None, transparency: dict | None = None) -> dict:
    """The stats of a peeled frame.  `runs`: (unit, passes) of each unit the frame ran, in order (one;
    two for the optimized transparency, whose `transparency` record then replaces the seam and tie
    counts, and whose timing is the two units' summed)."""
    units = [u for u, _ in runs]
    passes = [p for _, ps in runs for p in ps]
    unit = units[-1]
    stats = {
        "method": "peel",
        "fidelity": unit.fidelity,
        "program": " + ".join(u.program.name for u in units),
        "passes": len(passes),
        "faces": int(prepared.faces.n_faces) if prepared.faces is not None else int(len(prepared.triangles)),
        "triangles": int(len(prepared.triangles)),
        "fragments_per_pass": [p.fragments for p in passes],
        "writes_per_pass": [p.z_writes for p in passes],
        "fragments_total": int(sum(p.fragments for p in passes)),
        "writes_total": int(sum(p.z_writes for p in passes)),
    }
    if transparency is None:
        if prepared.faces is not None:
            stats["seam_faces"] = prepared.faces.seam_faces
        if hasattr(unit, "dropped_ties"):
            stats["dropped_ties"] = int(unit.dropped_ties)     # fragments the strict compare drops (layers level)
    if comp is not None:
        stats["composite"] = comp.stats()
    if transparency is not None:
        stats["transparency"] = transparency
    summaries = [u.timing_summary() for u in units]
    timing = summaries[0]
    if len(units) > 1:
        timing = _merge_timing(*summaries)
        timing.pop("passes", None)
    if timing:
        stats.update(timing)
        stats["cycles_per_pass"] = [p.cycles for p in passes]
        stats["counters_per_pass"] = [p.counters for p in passes]
        if transparency is not None:
            transparency["opaque_cycles"], transparency["transparent_cycles"] = (s.get("cycles") for s in summaries)
    return stats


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
    if "sampled" in a and "sampled" in b:
        out["sampled"] = _merge_sampled(a["sampled"], b["sampled"])
    s = out.get("simulated_seconds", 0.0)
    out["polys_per_second"] = out.get("triangles_total", 0) / s if s else 0.0
    out["fragments_per_second"] = out.get("fragments_total", 0) / s if s else 0.0
    fs = out.get("frame_seconds", 0.0)
    out["polys_per_second_with_readback"] = out.get("triangles_total", 0) / fs if fs else 0.0
    return out


def _merge_sampled(a: dict, b: dict) -> dict:
    """The sampled levels' records of two units run one after the other: the intervals add (the second unit's
    passes numbered after the first's)."""
    out = dict(b)
    out["ci95"] = [a["ci95"][0] + b["ci95"][0], a["ci95"][1] + b["ci95"][1]]
    out["half_width"] = a["half_width"] + b["half_width"]
    out["stepped"] = a["stepped"] + [a["passes"] + k for k in b["stepped"]]
    for k in ("passes", "passes_sampled"):
        out[k] = a[k] + b[k]
    out["exact"] = a["exact"] and b["exact"]
    return out


def scene_record(prepared) -> dict:
    """The stats' `scene`: the scene as parsed, the transfer range used, hither and yon."""
    scene = prepared.scene
    rec = {"path": scene.path, "camera": scene.camera, "render": scene.render, "transfer": transfer_record(prepared),
           "grids": [_grid_record(g, scene.is_mixed) for g in scene.grids]}
    if scene.is_mixed:
        rec["surfaces"] = [s.where for s in scene.surfaces]
        rec["primitives"] = [q.where for q in scene.primitives]
    if prepared.camera is not None:
        rec["hither"], rec["yon"] = prepared.camera.hither, prepared.camera.yon
    return rec


def _grid_record(g, uses: bool) -> dict:
    rec = {"file": str(g.file) if g.file else None, "q": str(g.q) if g.q else None, "scalar": g.scalar,
           "synthetic": g.synthetic, "keys": g.keys}
    if uses:
        rec.update(priority=g.priority, iblank=str(g.iblank) if g.iblank else None, translate=g.translate,
                   scale=g.scale)
    return rec


def transfer_record(prepared) -> dict:
    """The stats' scene.transfer: the range used and how it was chosen, the colormap if any, the points."""
    rec = {"range": [prepared.transfer_lo, prepared.transfer_hi], "range_from": prepared.transfer_range_from}
    if prepared.scene.transfer_colormap is not None:
        rec["colormap"] = prepared.scene.transfer_colormap
    rec["points"] = prepared.transfer_points.tolist()
    return rec


def uses_record(prepared) -> dict:
    """The stats' `uses` of a mixed scene: the id ranges, precedence, blanked, overridden and discarded faces."""
    mt, scene = prepared.ids, prepared.scene
    return {
        "grids": [{"ids": list(r), "priority": g.priority if g.priority is not None else 0}
                  for r, g in zip(mt.grid_ids, scene.grids)],
        "items": [{"where": w, "ids": [lo, hi]} for w, lo, hi in mt.item_ids],
        "precedence": [int(g) for g in mt.win_order],
        "blanked_cells": mt.blanked_cells,
        "overridden_cells": mt.overridden_cells,
        "faces_total": prepared.total_faces,
        "faces_streamed": int(mt.streamed.sum()),
        "faces_discarded": prepared.discarded,
        "transparency": scene.transparency,
    }
