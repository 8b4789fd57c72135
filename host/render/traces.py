"""`dzsim simulate --trace`: a window of one pass as a VCD waveform or a Chrome / Perfetto trace
(docs/simulating.md, "Pipeline traces").

The unit records the window (hwsim.trace); this module checks the request and writes the files:
the VCD with pyvcd (IEEE 1364, block states as GTKWave string variables), the trace-event JSON
({"traceEvents": [...]}) with times in microseconds of simulated time.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from host.errors import DzsimError
from hwsim.trace import STATES, ST_IDLE, Trace, TraceRequest

SUFFIXES = (".vcd", ".json")


def trace_request(paths, pass_index: int, cycles: str) -> TraceRequest | None:
    """The request of --trace PATH... --trace-pass K --trace-cycles A:B (None without --trace)."""
    if not paths:
        return None
    for p in map(Path, paths):
        if p.suffix.lower() not in SUFFIXES:
            raise DzsimError(f"{p}: --trace should be a .vcd or .json file")
    try:
        a, b = (int(x) for x in cycles.split(":"))
    except ValueError:
        raise DzsimError(f"--trace-cycles {cycles!r}: expected A:B, two whole clock numbers") from None
    if pass_index < 0:
        raise DzsimError(f"--trace-pass {pass_index}: expected a pass number >= 0")
    if not 0 <= a < b:
        raise DzsimError(f"--trace-cycles {cycles}: expected 0 <= A < B")
    return TraceRequest(pass_index, a, b)


def check_machine(request: TraceRequest, config) -> None:
    """Refuse, before simulating, a window the trace limits (hwsim.trace) do not allow."""
    banks = int(config.get("memory.banks_x")) * int(config.get("memory.banks_y"))
    why = request.check(int(config.get("zunit.raster_units")), banks, bool(config.get("memory.shared_banks")))
    if why is not None:
        raise DzsimError(f"--trace-cycles {request.first}:{request.last}: {why}")


def recorded(request: TraceRequest, passes: int) -> Trace:
    """The trace of a finished run, or a one-line error when the window missed the pass."""
    t = request.trace
    if t is None:
        raise DzsimError(f"--trace-pass {request.pass_index}: the scene has {passes} pass(es), numbered from 0")
    if t.samples.shape[0] == 0:
        raise DzsimError(f"--trace-cycles {request.first}:{request.last}: pass {t.pass_index} ends at clock "
                         f"{t.pass_cycles:,}")
    return t


def write_trace(trace: Trace, path, kind: str) -> int:
    """Write a .vcd or .json trace to `path` (an `OutputSet` temporary); returns the value changes or events written.

    The format follows the final name's suffix, given as `kind` ("vcd" or "json")."""
    return (write_vcd if kind == "vcd" else write_trace_events)(trace, path)


def _changes(trace: Trace):
    """(signal, clocks, values) of every signal."""
    return [(s, *trace.changes(s)) for s in trace.signals()]


def write_vcd(trace: Trace, path) -> int:
    from vcd import VCDWriter
    period_ps = trace.period_ns * 1000.0
    changes = _changes(trace)
    with open(path, "w") as f:
        with VCDWriter(f, timescale="1 ps", version="dzsim",
                       comment=f"pass {trace.pass_index}, clocks {trace.first}..{trace.last - 1} of "
                               f"{trace.pass_cycles}, clock period {trace.period_ns:g} ns") as w:
            # unknown (x) before the window; every value from the window's first clock on
            clk = w.register_var("dzsim", "clk", "wire", size=1, init="x")
            handles = [w.register_var(f"dzsim.{s.scope}", s.name, "string" if s.kind == "state" else s.kind,
                                      size=None if s.kind == "state" else s.width, init="x")
                       for s, _, _ in changes]
            # the changes merged in clock order (each clock's rising edge first)
            sig = np.concatenate([np.full(len(c), k) for k, (_, c, _) in enumerate(changes)])
            at = np.concatenate([c for _, c, _ in changes])
            val = np.concatenate([v for _, _, v in changes])
            order = np.argsort(at, kind="stable")
            sig, at, val = sig[order].tolist(), at[order].tolist(), val[order].tolist()
            kinds = [s.kind for s, _, _ in changes]
            k = 0
            for clock in range(trace.first, trace.last):
                t = round(clock * period_ps)
                w.change(clk, t, 1)
                while k < len(at) and at[k] == clock:
                    s, v = sig[k], val[k]
                    w.change(handles[s], t, STATES[v] if kinds[s] == "state" else v if v >= 0 else "z")
                    k += 1
                w.change(clk, t + round(period_ps / 2), 0)
            w.close(round(trace.last * period_ps))
    return len(at) + 2 * (trace.last - trace.first)


def write_trace_events(trace: Trace, path) -> int:
    """Chrome trace-event JSON: complete ("X") slices, counter ("C") events, thread names ("M")."""
    def us(clocks) -> float:
        """Clocks as microseconds of simulated time."""
        return round(clocks * trace.period_ns * 1e-3, 6)

    end = trace.last
    events = [{"ph": "M", "name": "process_name", "pid": 1, "tid": 0,
               "args": {"name": f"dzsim pass {trace.pass_index}"}}]
    tids: dict[str, int] = {}

    def track(name: str) -> int:
        if name not in tids:
            tids[name] = len(tids) + 1
            events.append({"ph": "M", "name": "thread_name", "pid": 1, "tid": tids[name], "args": {"name": name}})
            events.append({"ph": "M", "name": "thread_sort_index", "pid": 1, "tid": tids[name],
                           "args": {"sort_index": tids[name]}})
        return tids[name]

    def slices(tid: int, clocks, values, name, skip) -> None:
        stops = np.append(clocks[1:], end)
        for c, e, v in zip(clocks.tolist(), stops.tolist(), values.tolist()):
            if v != skip:
                events.append({"ph": "X", "name": name(v), "pid": 1, "tid": tid, "ts": us(c), "dur": us(e - c),
                               "args": {"clock": c, "clocks": e - c}})

    banks: dict[str, np.ndarray] = {}
    for s, clocks, values in _changes(trace):
        if s.kind == "state":
            slices(track(s.scope), clocks, values, STATES.__getitem__, ST_IDLE)
        elif s.name == "triangle":
            slices(track(f"{s.scope} triangles"), clocks, values, lambda v: f"triangle {v}", -1)
        elif s.name == "occupancy":
            events += [{"ph": "C", "name": s.scope, "pid": 1, "tid": 0, "ts": us(c), "args": {"entries": v}}
                       for c, v in zip(clocks.tolist(), values.tolist())]
        elif s.scope.startswith("memory."):
            mem = s.scope.split(".", 1)[1]
            banks[mem] = banks.get(mem, 0) + trace.values(s)
    for mem, busy in banks.items():
        at = np.flatnonzero(np.concatenate(([True], busy[1:] != busy[:-1])))
        events += [{"ph": "C", "name": f"{mem} banks busy", "pid": 1, "tid": 0, "ts": us(trace.first + c),
                    "args": {"banks": int(busy[c])}} for c in at.tolist()]
    doc = {"traceEvents": events, "displayTimeUnit": "ns",
           "otherData": {"dzsim": {k: v for k, v in trace.summary().items() if k != "counters"}}}
    with open(path, "w") as f:
        json.dump(doc, f, separators=(",", ":"))
    return len(events)
