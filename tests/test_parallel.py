"""The cycle level's passes in parallel (hwsim.parallel, host.render.passes): every pass's cycles and counters,
the frame's timing and the image are bit-identical to simulating the passes one after another, on
threads and on a Dask LocalCluster, with the display-list bus (pass 0 pays) and without it."""
import json
import os

import numpy as np
import pytest
from conftest import data_scene, synthetic_scene

from host.cli import main
from host.render.run import run_scene
from host.scene.scene import parse_scene

SMALL = dict(width=24, height=24, azimuth=35.0, elevation=25.0)
SCENE = synthetic_scene("spherical_shell", "dims = [5, 9, 5]", SMALL)     # a few passes, a second or less


def _run(tmp_path, display_list: bool, text: str = SCENE, **kw):
    scene = parse_scene(text, str(tmp_path / "t.toml"))
    return run_scene(scene, fidelity="cycle", timed=True, progress=False,
                     overrides=[f"host.display_list={str(display_list).lower()}"], **kw)


def _same(a, b):
    (ia, sa), (ib, sb) = a, b
    assert np.array_equal(ia, ib)
    for key in ("passes", "fragments_per_pass", "writes_per_pass", "cycles_per_pass", "counters_per_pass", "cycles",
                "polys_per_second", "simulated_seconds"):
        assert sa[key] == sb[key], key


@pytest.mark.parametrize("display_list", [True, False])
def test_threads_equal_sequential(tmp_path, display_list):
    seq = _run(tmp_path, display_list, jobs=1)
    par = _run(tmp_path, display_list, jobs=2)
    _same(seq, par)
    counters = seq[1]["counters_per_pass"]
    assert len(counters) >= 3
    # the state carried from the frame: with the display list only pass 0 pays the bus
    bus = [c["bus.triangles"] for c in counters]
    listed = [c["display_list.triangles"] for c in counters]
    n = seq[1]["triangles"]
    if display_list:
        assert bus == [n] + [0] * (len(bus) - 1) and listed == [0] + [n] * (len(bus) - 1)
    else:
        assert bus == [n] * len(bus) and listed == [0] * len(bus)


def test_threads_equal_sequential_on_blunt_fin(tmp_path):
    """A real grid: about 230,000 triangles, 50 or more passes, setup-bound."""
    text = data_scene("bluntfin", dict(SMALL, width=40, height=40), dict(z_bits=24))
    seq = _run(tmp_path, True, text, jobs=1)
    assert seq[1]["passes"] >= 50
    _same(seq, _run(tmp_path, True, text, jobs=2))


def test_more_threads_than_passes_and_a_bounded_queue(tmp_path):
    """jobs 1 pass in flight at a time (the queue bound is 2 * workers) and jobs well above the pass count."""
    seq = _run(tmp_path, True, jobs=1)
    from host.render.passes import ThreadPool
    from hwsim.parallel import ParallelCycleUnit
    from host.render.driver import prepare, resolve_config, resolve_program, run_peel
    scene = parse_scene(SCENE, str(tmp_path / "t.toml"))
    cfg = resolve_config(scene, None, ["host.display_list=true"])
    prep = prepare(scene, cfg)
    for jobs in (1, 16):
        pool = ThreadPool(jobs)
        try:
            unit = ParallelCycleUnit(cfg, resolve_program(scene), prep.width, prep.height, 24, 16, pool=pool)
            passes = run_peel(unit, prep.triangles)
            unit.timing_summary()
        finally:
            pool.close()
        assert [p.cycles for p in passes] == seq[1]["cycles_per_pass"]
        assert [p.counters for p in passes] == seq[1]["counters_per_pass"]


def test_dask_local_cluster_equals_sequential(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask distributed (the test extra) is not installed")
    seq = _run(tmp_path, True, jobs=1)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0") as c:
        par = _run(tmp_path, True, scheduler=c.scheduler_address)
    _same(seq, par)


def test_simulate_jobs_cli(tmp_path, capsys):
    scene = tmp_path / "t.toml"
    scene.write_text(SCENE)
    out = {}
    for jobs in ("1", "2"):
        stats = tmp_path / f"s{jobs}.json"
        assert main(["simulate", str(scene), "--stats", str(stats), "--jobs", jobs, "--quiet"]) == 0
        out[jobs] = json.loads(stats.read_text())
    assert out["1"]["counters_per_pass"] == out["2"]["counters_per_pass"]
    assert out["1"]["cycles"] == out["2"]["cycles"]


@pytest.mark.parametrize("args,expect", [
    (["--jobs", "0"], "--jobs 0: should be between 1 and"),
    (["--jobs", "-3"], "--jobs -3: should be between 1 and"),
    (["--scheduler", "nonsense://x"], "--scheduler nonsense://x: cannot connect"),
    (["--scheduler", "tcp://127.0.0.1:9", "--fidelity", "analytic"], "--scheduler needs the cycle level"),
])
def test_bad_jobs_and_scheduler_are_one_line_errors(args, expect, tmp_path, capsys):
    scene = tmp_path / "t.toml"
    scene.write_text(SCENE)
    stats = tmp_path / "s.json"
    assert main(["simulate", str(scene), "--stats", str(stats), "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert expect in err and err.count("\n") == 1, err
    assert not stats.exists()


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("DZSIM_SLOW") != "1", reason="waits for the 20 s connect timeout: set DZSIM_SLOW=1")
def test_unreachable_scheduler_times_out_with_one_line(tmp_path, capsys):
    pytest.importorskip("distributed", reason="dask distributed (the test extra) is not installed")
    scene = tmp_path / "t.toml"
    scene.write_text(SCENE)
    stats = tmp_path / "s.json"
    assert main(["simulate", str(scene), "--stats", str(stats), "--quiet", "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "--scheduler tcp://127.0.0.1:9: cannot connect" in err and err.count("\n") == 1, err
    assert not stats.exists()
