"""Short human-readable summaries of a run's stats (what `dzsim simulate` prints)."""
from __future__ import annotations


def _si(x: float, unit: str) -> str:
    for scale, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:.3g} {prefix}{unit}"
    return f"{x:.3g} {unit}"


def _bytes(n: int) -> str:
    for scale, prefix in ((1 << 30, "GiB"), (1 << 20, "MiB"), (1 << 10, "KiB")):
        if n >= scale:
            return f"{n / scale:.1f} {prefix}"
    return f"{n} B"


def summary(stats: dict) -> str:
    """A few lines: passes, cycles, simulated time, polys/s, fragment rate, stalls, memory traffic."""
    lines = [f"{stats.get('program', '?')} on {stats['hardware']['name']} ({stats.get('unit', '?')}, "
             f"{stats.get('fidelity', '?')} fidelity): {stats['passes']} passes, {stats['faces']:,} faces, "
             f"{stats['fragments_total']:,} fragments"]
    if "cycles" in stats:
        lines.append(f"  {stats['cycles']:,} cycles at {_si(stats['clock_hz'], 'Hz')} "
                     f"(period {stats['clock_period_ns']:.2f} ns, set by {stats.get('critical_stage', '?')}) = "
                     f"{stats['simulated_seconds'] * 1e3:.3f} ms simulated; with readback "
                     f"{stats.get('frame_seconds', stats['simulated_seconds']) * 1e3:.3f} ms")
        lines.append(f"  {_si(stats['polys_per_second'], 'polys/s')}, "
                     f"{_si(stats['fragments_per_second'], 'fragments/s')}, "
                     f"{stats.get('cycles_per_fragment_measured', 0):.2f} cycles/fragment per raster unit")
        stalls = {k: v for k, v in stats.get("stall_cycles", {}).items() if v}
        if stalls:
            top = sorted(stalls.items(), key=lambda kv: -kv[1])[:4]
            lines.append("  stalls: " + ", ".join(f"{k} {v:,}" for k, v in top))
        else:
            lines.append("  stalls: none")
        mem = stats.get("memory_bytes", {})
        if mem:
            lines.append("  memory: " + ", ".join(f"{k} {_bytes(v)}" for k, v in mem.items()))
    if "auto" in stats:
        a = stats["auto"]
        lines.append(f"  auto: {a['level']} cycles ({a['reason']}; passes {a['sampled_passes']} "
                     f"checked at the cycle level)")
    if stats.get("analytic_out_of_range"):
        lines.append(f"  warning: analytic level out of range, its cycles are not within its bound: "
                     f"{stats['analytic_out_of_range'][0]}")
    lines.append(f"  wall time {stats['wall_seconds']:.2f} s")
    return "\n".join(lines)
