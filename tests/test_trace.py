"""Pipeline traces (hwsim.trace, host.render.traces, `dzsim simulate --trace`): a trace's clocks add up to the
pass's counters, the VCD parses back with pyvcd to the recorded values, the JSON is trace-event format,
and tracing leaves every counter and image as they are."""
from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import data_scene, synthetic_scene
from test_pipeline import PROGRAMS, SKIP_CASES, peel, random_triangles

from host.cli import main
from host.render.traces import write_trace_events, write_vcd
from hwsim import stats, trace as tr
from hwsim.config import load_config
from hwsim.unit import make_unit

# tests/test_pipeline.py's configs that stress the kernel, the bus-bound one at a rate whose pass fits a window
CASES = [(preset, [x.replace("bus_bytes_per_s=3e6", "bus_bytes_per_s=8e6") for x in sets])
         for preset, sets in SKIP_CASES]
W, H = 64, 48


def traced_run(preset, sets, prog, pass_index, first=0, last=None):
    """(unit, trace, untraced unit): the same peel with and without a trace of one pass."""
    tris = random_triangles(300, W, H, seed=13, layers=30)
    cfg = load_config(preset, sets)
    units = int(cfg.get("zunit.raster_units"))
    cols = tr.columns(units, int(cfg.get("memory.banks_x")) * int(cfg.get("memory.banks_y")),
                      bool(cfg.get("memory.shared_banks")))
    req = tr.TraceRequest(pass_index, first, last or min(tr.MAX_CLOCKS, tr.MAX_SAMPLES // cols))
    plain = make_unit("cycle", cfg, PROGRAMS[prog], W, H, 24)
    plain_images = peel(plain, tris, max_passes=3)
    u = make_unit("cycle", cfg, PROGRAMS[prog], W, H, 24)
    u.trace_request = req
    images = peel(u, tris, max_passes=3)
    assert [p.counters for p in u.passes] == [p.counters for p in plain.passes]
    for (a_rgb, a_z), (b_rgb, b_z) in zip(images, plain_images):
        assert np.array_equal(a_rgb, b_rgb) and np.array_equal(a_z, b_z)
    return u, req.trace


def clocks_in(trace, scope_end, name, value=1):
    """Clocks on which the signals `*scope_end`.`name` have `value`, summed over the raster units."""
    return sum(int((trace.values(s) == value).sum()) for s in trace.signals()
               if s.scope.endswith(scope_end) and s.name == name)


def state_clocks(trace, block, *states):
    return sum(clocks_in(trace, block, "state", tr.STATES.index(st)) for st in states)


@pytest.mark.parametrize("prog", ["front_to_back", "classic"])
@pytest.mark.parametrize("preset, sets", CASES)
def test_a_whole_pass_trace_adds_up_to_the_pass_counters(preset, sets, prog):
    u, trace = traced_run(preset, sets, prog, pass_index=min(1, 0 if prog == "classic" else 1))
    c = u.passes[trace.pass_index].counters
    assert trace.first == 0 and trace.last == c["pass.cycles"] == trace.pass_cycles
    # write enables, decisions and the program's condition registers
    assert clocks_in(trace, "fragment", "decide") == c["zunit.fragments"]
    assert clocks_in(trace, "fragment", "we_z") == c["zunit.z_writes"]
    assert clocks_in(trace, "fragment", "we_id") == c["zunit.id_writes"]
    names = dict(trace.conditions)
    if prog == "front_to_back":                   # c2 = c0 AND c1 drives the writes
        assert names == {0: "c0_clt_z_zb", 1: "c1_cgt_z_pz", 2: "c2_and_c0_c1"}
        assert clocks_in(trace, "fragment", "c2_and_c0_c1") == c["zunit.z_writes"]
        for unit in range(trace.units):
            v = {s.name: trace.values(s) for s in trace.signals() if s.scope == f"unit{unit}.fragment"}
            assert np.array_equal(v["c2_and_c0_c1"], v["c0_clt_z_zb"] & v["c1_cgt_z_pz"])
            assert np.array_equal(v["we_z"], v["c2_and_c0_c1"])
    else:
        assert clocks_in(trace, "fragment", "c0_clt_z_zb") == c["zunit.z_writes"]
    # block states: each counter's clocks (busy_fifo_full is counted as both busy and fifo_full)
    assert state_clocks(trace, "bus", "busy", "busy_fifo_full") == c["bus.busy_cycles"]
    assert state_clocks(trace, "bus", "fifo_full", "busy_fifo_full") == c["bus.stall_cycles.fifo_full"]
    assert state_clocks(trace, "bus", "list") == c["display_list.triangles"]
    for block, name in (("setup", "setup"), ("span_gen", "span_gen"), ("iterator", "zunit.iterator"),
                        ("fragment", "zunit")):
        for st in ("fifo_full", "fifo_empty", "memory_bandwidth", "rmw_turnaround"):
            key = f"{name}.stall_cycles.{st}"
            if key in c:
                assert state_clocks(trace, block, st, *(("busy_fifo_full",) if st == "fifo_full" else ())) == c[key]
    for block, key in (("setup", "setup.busy_cycles"), ("span_gen", "span_gen.busy_cycles"),
                       ("fragment", "zunit.busy_cycles")):
        assert state_clocks(trace, block, "busy", "busy_fifo_full") == c[key]
    # FIFO-full intervals of every block = the summary's fifo_full stall cycles
    full = sum(state_clocks(trace, b, "fifo_full", "busy_fifo_full") for b in ("bus", "setup", "span_gen", "iterator"))
    assert full == stats.stall_summary(c)["fifo_full"] > 0 or preset == "modern"
    # a run of each triangle in setup and in the span generator
    for scope, key in (("setup", "setup.triangles"), ("span_gen", "span_gen.triangles")):
        s = next(s for s in trace.signals() if s.scope == scope and s.name == "triangle")
        _, values = trace.changes(s)
        assert int((values >= 0).sum()) == c[key]
    # bank busy lines
    for mem in ("z_buffer", "previous_z", "item_buffer"):
        lines = [trace.values(s).sum() for s in trace.signals() if s.scope == f"memory.{mem}"]
        if trace.shared:
            lines = [trace.values(s).sum() for s in trace.signals() if s.scope == "memory.shared"]
            assert sum(lines) == c["memory.z_buffer.busy_cycles"]
            break
        assert sum(lines) == c[f"memory.{mem}.busy_cycles"]
    # the window's counters are the pass's
    assert all(trace.counters[k] == c[k] for k in tr.WINDOW_COUNTERS + tr.FRAGMENT_COUNTERS)


@pytest.mark.parametrize("preset, sets", [CASES[1], CASES[5]])
def test_a_window_inside_the_pass_matches_its_window_counters(preset, sets):
    u, trace = traced_run(preset, sets, "front_to_back", 1, first=1500, last=4100)
    n = trace.counters
    assert (trace.first, trace.last) == (1500, 4100)
    assert clocks_in(trace, "fragment", "we_z") == n["zunit.z_writes"] > 0
    assert clocks_in(trace, "fragment", "we_id") == n["zunit.id_writes"]
    assert clocks_in(trace, "fragment", "decide") == n["zunit.fragments"]
    assert state_clocks(trace, "fragment", "fifo_empty") == n["zunit.stall_cycles.fifo_empty"]
    assert state_clocks(trace, "iterator", "fifo_full") == n["zunit.iterator.stall_cycles.fifo_full"]
    assert state_clocks(trace, "span_gen", "busy") == n["span_gen.busy_cycles"]
    assert state_clocks(trace, "setup", "fifo_full", "busy_fifo_full") == n["setup.stall_cycles.fifo_full"]
    assert n["zunit.z_writes"] < u.passes[1].counters["zunit.z_writes"]


def read_vcd(path):
    """({id code: (scope, name)}, {id code: [(time ps, value), ...]}) of a VCD, by pyvcd's reader."""
    from vcd.reader import TokenKind, tokenize
    names, changes, scope, now = {}, {}, [], 0
    with open(path, "rb") as f:
        for tok in tokenize(f):
            if tok.kind is TokenKind.SCOPE:
                scope.append(tok.scope.ident)
            elif tok.kind is TokenKind.UPSCOPE:
                scope.pop()
            elif tok.kind is TokenKind.VAR:
                names[tok.var.id_code] = (".".join(scope), tok.var.reference)
            elif tok.kind is TokenKind.CHANGE_TIME:
                now = tok.time_change
            elif tok.kind in (TokenKind.CHANGE_SCALAR, TokenKind.CHANGE_VECTOR, TokenKind.CHANGE_STRING):
                changes.setdefault(tok.data.id_code, []).append((now, tok.data.value))
    return names, changes


def high_clocks(path, name, period_ps, end):
    """Clocks on which the VCD's variables called `name` are 1, up to clock `end`, from their value changes."""
    names, changes = read_vcd(path)
    high = 0
    for code in (k for k, (_, n) in names.items() if n == name):
        ch = changes[code] + [(end * period_ps, "0")]
        high += sum(round((t1 - t0) / period_ps) for (t0, v), (t1, _) in zip(ch, ch[1:]) if str(v) == "1")
    return high


def test_vcd_parses_back_with_pyvcd_to_the_recorded_values(tmp_path):
    _, trace = traced_run("ws1991", ["zunit.raster_units=3", "zunit.pixels_per_clock=0.4"], "front_to_back", 1,
                          first=100, last=3000)
    path = tmp_path / "t.vcd"
    write_vcd(trace, path)
    names, changes = read_vcd(path)
    period_ps = trace.period_ns * 1000
    by_name = {v: k for k, v in names.items()}
    clocks = trace.last - trace.first
    rising = [t for t, v in changes[by_name[("dzsim", "clk")]] if str(v) == "1"]
    assert len(rising) == clocks
    for s in trace.signals():
        got = np.empty(clocks, object)
        for t, v in changes[by_name[("dzsim." + s.scope, s.name)]]:
            got[round(t / period_ps) - trace.first:] = v
        want = trace.values(s)
        if s.kind == "state":
            want = [tr.STATES[x] for x in want]
        elif s.kind == "integer":
            got = [-1 if str(x).lower() == "z" else int(x) for x in got]
        else:
            got = [int(x) for x in got]
        assert list(got) == list(want), s


def test_trace_event_json_loads_as_the_trace_event_format(tmp_path):
    u, trace = traced_run("ws1991", [], "front_to_back", 1)
    c = u.passes[1].counters
    path = tmp_path / "t.json"
    n = write_trace_events(trace, path)
    doc = json.loads(path.read_text())
    events = doc["traceEvents"]
    assert isinstance(events, list) and len(events) == n
    for e in events:
        assert {"ph", "pid", "tid", "name"} <= e.keys() and e["ph"] in "XCM"
        if e["ph"] != "M":
            assert e["ts"] >= 0
        if e["ph"] == "X":
            assert e["dur"] > 0
    threads = {e["args"]["name"]: e["tid"] for e in events if e["ph"] == "M" and e["name"] == "thread_name"}
    slices = [e for e in events if e["ph"] == "X"]
    assert sum(e["tid"] == threads["setup triangles"] for e in slices) == c["setup.triangles"]
    assert sum(e["tid"] == threads["span_gen triangles"] for e in slices) == c["span_gen.triangles"]
    full = sum(e["args"]["clocks"] for e in slices if e["tid"] == threads["span_gen"] and e["name"] == "fifo_full")
    assert full == c["span_gen.stall_cycles.fifo_full"]
    assert {e["name"] for e in events if e["ph"] == "C"} >= {"cmd_fifo", "setup_fifo", "unit0.span_fifo",
                                                               "unit0.fragment_fifo", "z_buffer banks busy"}


def _scene(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(synthetic_scene("warped_box", "dims = [6, 6, 6]", dict(width=32, height=32, azimuth=35.0,
                                                                           elevation=25.0)))
    return path


def test_simulate_writes_both_traces_and_their_window_counters(tmp_path, capsys):
    scene = _scene(tmp_path)
    out = [str(tmp_path / "t.vcd"), str(tmp_path / "t.json")]
    assert main(["simulate", str(scene), "--stats", str(tmp_path / "s.json"), "--trace", out[0], "--trace", out[1],
                 "--trace-pass", "2", "--trace-cycles", "10:5000", "--quiet"]) == 0
    st = json.loads((tmp_path / "s.json").read_text())
    assert st["trace"]["pass"] == 2 and st["trace"]["clocks"] == [10, 5000] and st["trace"]["files"] == out
    high = high_clocks(out[0], "we_z", st["clock_period_ns"] * 1000, 5000)
    assert high == st["trace"]["counters"]["zunit.z_writes"] > 0
    assert json.loads((tmp_path / "t.json").read_text())["traceEvents"]


@pytest.mark.parametrize("args, expect", [
    (["--trace", "t.txt"], "should be a .vcd or .json file"),
    (["--trace", "t.vcd", "--trace-cycles", "5"], "expected A:B"),
    (["--trace", "t.vcd", "--trace-cycles", "9:3"], "expected 0 <= A < B"),
    (["--trace", "t.vcd", "--trace-cycles", "0:300000"], "at most 200,000"),
    (["--trace", "t.vcd", "--trace-pass", "99"], "the scene has"),
    (["--trace", "t.vcd", "--trace-cycles", "9000000:9000100"], "ends at clock"),
    (["--trace", "t.vcd", "--fidelity", "analytic"], "needs the cycle level"),
    (["--trace", "t.vcd", "--hw", "modern", "--trace-cycles", "0:100000"], "exceed the trace limit"),
])
def test_bad_trace_requests_are_one_line_errors_and_write_nothing(args, expect, tmp_path, capsys, monkeypatch):
    scene = _scene(tmp_path)
    monkeypatch.chdir(tmp_path)
    code = main(["simulate", str(scene), "--stats", "s.json", "--quiet"] + args)
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and expect in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_bluntfin_pass3_vcd_opens_and_its_write_enables_match_the_stats(tmp_path):
    """The issue's check: Blunt Fin, pass 3, clocks 0-20,000 (its write time is measured, not asserted)."""
    scene = tmp_path / "b.toml"
    scene.write_text(data_scene("bluntfin", dict(width=256, height=256, azimuth=40.0, elevation=25.0, fov=35.0,
                                                 projection="perspective"), dict(z_bits=24)))
    vcd = tmp_path / "b.vcd"
    assert main(["simulate", str(scene), "--stats", str(tmp_path / "b.json"), "--trace", str(vcd),
                 "--trace-pass", "3", "--trace-cycles", "0:20000", "--quiet"]) == 0
    st = json.loads((tmp_path / "b.json").read_text())
    high = high_clocks(vcd, "we_z", st["clock_period_ns"] * 1000, 20000)
    assert high == st["trace"]["counters"]["zunit.z_writes"] > 0
    assert high == st["trace"]["counters"]["zunit.id_writes"]
