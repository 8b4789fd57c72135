"""`--fidelity sampled[:E]` (hwsim/sampled.py): the cycle level on a sample of passes, the rest estimated from
the exact per-pass counts, with a 95 % interval.  Against the cycle level: the true cycles lie inside the
interval in at least 95 % of cases and the error is at most 2 %, on the example scenes and on generated
workload x preset x knob cases of many passes; images are bit-identical."""
from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from analytic_cases import DEEP_SIZE, deep_cases, triangles
from conftest import require_data, synthetic_scene

from host.cli import main
from host.render.driver import run_peel
from host.render.run import run_scene
from host.scene.scene import load_scene
from hwsim.config import load_config
from hwsim.sampled import DEFAULT_TARGET, SampledUnit, t975
from hwsim.unit import make_unit
from microcode.assembler import builtin_program
from microcode.errors import UserError

SCENES = Path(__file__).resolve().parents[1] / "scenes"
DATA = {"bluntfin": "bluntfin/bluntfinxyz.bin", "bluntfin_ortho": "bluntfin/bluntfinxyz.bin",
        "combustor": "combustor/combxyz.bin", "oxygen_post": "oxygen_post/postxyz.bin",
        "post_tets": "oxygen_post/post.vtk"}
SIDE = 48               # the example scenes' longer image side here (pixels)


def _check(truth: int, stats: dict, per_pass: list[int] | None = None) -> bool:
    """Error within 2 %, the record consistent; returns whether the interval holds the truth."""
    rec = stats["sampled"]
    lo, hi = rec["ci95"]
    assert abs(stats["cycles"] - truth) <= 0.02 * truth
    assert lo <= stats["cycles"] <= hi and rec["passes"] == stats["passes"]
    assert rec["passes_sampled"] == len(rec["stepped"]) <= rec["passes"]
    if rec["exact"]:
        assert rec["passes_sampled"] == rec["passes"] and stats["cycles"] == truth == lo == hi
    if per_pass is not None:
        for k in rec["stepped"]:
            assert stats["cycles_per_pass"][k] == per_pass[k]
    return lo <= truth <= hi


def _small(scene):
    w, h = scene.camera["width"], scene.camera["height"]
    return replace(scene, camera={**scene.camera, "width": max(1, round(SIDE * w / max(w, h))),
                                  "height": max(1, round(SIDE * h / max(w, h)))})


@pytest.mark.parametrize("name", sorted(p.stem for p in SCENES.glob("*.toml")))
def test_example_scenes_within_the_interval_and_images_identical(name):
    if name in DATA:
        require_data(DATA[name])
    scene = _small(load_scene(SCENES / f"{name}.toml"))
    ref_img, ref = run_scene(scene, fidelity="cycle", timed=True, progress=False, jobs=1)
    img, got = run_scene(scene, fidelity="sampled", timed=True, progress=False, jobs=1)
    assert np.array_equal(img, ref_img)
    assert got["fidelity"] == "sampled" and got["sampled"]["target"] == DEFAULT_TARGET
    assert got["passes"] == ref["passes"] and got["fragments_total"] == ref["fragments_total"]
    assert _check(ref["cycles"], got, None if "transparency" in got else ref["cycles_per_pass"])
    # everything derived from cycles follows the estimate
    period = got["clock_period_ns"] * 1e-9
    assert got["simulated_seconds"] == pytest.approx(got["cycles"] * period)
    assert got["polys_per_second"] == pytest.approx(got["triangles_total"] / got["simulated_seconds"])
    host = ref["frame_cycles"] - ref["cycles"]
    assert got["frame_cycles"] - got["cycles"] == host          # readback and clear are exact per pass


def _cases(n, seed):
    out = []
    for case in deep_cases(n, seed):
        cfg = load_config(case.preset, list(case.sets))
        program = builtin_program(case.program)
        tris = triangles(case.workload, DEEP_SIZE)
        ref = make_unit("cycle", cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
        run_peel(ref, tris)
        unit = make_unit("sampled", cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
        unit.load_faces(tris)
        passes = unit.pass_results()
        s = unit.timing_summary()
        s["cycles_per_pass"] = [p.cycles for p in passes]
        assert len(passes) == len(ref.passes)
        for k in s["sampled"]["stepped"]:
            assert passes[k].counters == ref.passes[k].counters, (str(case), k)
        out.append((str(case), _check(ref.timing_summary()["cycles"], s, [p.cycles for p in ref.passes]),
                    s["sampled"]["passes_sampled"], len(passes)))
    return out


def _coverage(results):
    inside = sum(ok for _, ok, _, _ in results)
    assert inside >= 0.95 * len(results), [name for name, ok, _, _ in results if not ok]
    # the sample is a fraction of the passes on frames of many passes
    assert sum(s for _, _, s, _ in results) < 0.6 * sum(n for _, _, _, n in results)


def test_generated_cases_within_the_interval():
    """120 workload x preset x knob cases of 20 to 90 passes at 40 x 40 (about 25 s on one core)."""
    _coverage(_cases(120, seed=19))


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("DZSIM_SLOW") != "1", reason="long sweep: set DZSIM_SLOW=1")
def test_generated_cases_within_the_interval_on_a_long_sweep():
    _coverage(_cases(600, seed=1991))


def test_a_tight_target_steps_more_passes_and_a_short_frame_is_exact():
    cfg = load_config("modern", [])
    program = builtin_program("double_z_front_to_back")
    tris = triangles(("soup", 1200, 12.0, 7), DEEP_SIZE)
    ref = make_unit("cycle", cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
    run_peel(ref, tris)
    truth = ref.timing_summary()["cycles"]
    sampled = {}
    for target in (0.05, 0.0005):
        unit = make_unit(f"sampled:{target}", cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
        unit.load_faces(tris)
        unit.pass_results()
        sampled[target] = s = unit.timing_summary()
        lo, hi = s["sampled"]["ci95"]
        assert (hi - lo) / 2 <= target * s["cycles"] + 1 or s["sampled"]["exact"]
    assert sampled[0.0005]["sampled"]["passes_sampled"] > sampled[0.05]["sampled"]["passes_sampled"]
    assert sampled[0.0005]["sampled"]["rounds"] > 1
    assert abs(sampled[0.0005]["cycles"] - truth) <= 0.0005 * truth * 3
    # at most INITIAL_PASSES + 1 passes: every pass is stepped, the cycles are the cycle level's
    small = make_unit("sampled", cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
    tris = triangles(("box", (3, 3, 3), 30.0, 20.0), DEEP_SIZE)
    small.load_faces(tris)
    small.pass_results()
    ref = make_unit("cycle", cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
    run_peel(ref, tris)
    s = small.timing_summary()
    assert s["sampled"]["exact"] and s["cycles"] == ref.timing_summary()["cycles"]
    assert s["counters"] == ref.timing_summary()["counters"] and "every pass" in s["sampled"]["model"]


def test_functional_base_and_the_pool_give_the_same_estimate():
    """A program the layers level does not take runs on the functional peel (its start memories replayed); the
    sampled passes on a thread pool give the same figures as one after another."""
    from host.render.passes import ThreadPool
    cfg = load_config("ws1991", [])
    program = builtin_program("double_z_back_to_front")
    tris = triangles(("box", (12, 10, 14), 75.0, 30.0), DEEP_SIZE)
    ref = make_unit("cycle", cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
    run_peel(ref, tris)
    functional = SampledUnit(cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
    passes = run_peel(functional, tris)
    s = functional.timing_summary()
    s["cycles_per_pass"] = [p.cycles for p in passes]
    assert s["sampled"]["base"] == "functional" and not s["sampled"]["exact"]
    assert [p.z_writes for p in passes] == [p.z_writes for p in ref.passes]
    assert np.array_equal(functional.item_buffer, ref.item_buffer)
    assert _check(ref.timing_summary()["cycles"], s, [p.cycles for p in ref.passes])
    pool = ThreadPool(2)
    try:
        pooled = SampledUnit(cfg, program, DEEP_SIZE, DEEP_SIZE, 24)
        pooled.pool = pool
        passes = run_peel(pooled, tris)
        got = pooled.timing_summary()
        assert dict(got, cycles_per_pass=[p.cycles for p in passes]) == s
    finally:
        pool.close()


def test_t_quantiles():
    assert t975(1) == pytest.approx(12.7062, abs=1e-4) and t975(10) == pytest.approx(2.2281, abs=1e-4)
    assert t975(30) == pytest.approx(2.0423, abs=1e-4) and t975(1000) == pytest.approx(1.9623, abs=1e-4)


@pytest.mark.parametrize("bad", ["sampled:0", "sampled:1", "sampled:-0.1", "sampled:abc", "sampled:nan", "sampled:"])
def test_bad_targets(bad, tmp_path, capsys):
    cfg = load_config("ws1991", [])
    with pytest.raises((UserError, ValueError)):
        make_unit(bad, cfg, builtin_program("double_z_front_to_back"), 8, 8, 24)
    scene = tmp_path / "t.toml"
    scene.write_text(synthetic_scene("warped_box", "dims = [3, 3, 3]", dict(width=16, height=16)))
    stats = tmp_path / "s.json"
    assert main(["simulate", str(scene), "--stats", str(stats), "--fidelity", bad, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dzsim: error: ") and err.count("\n") == 1 and "sampled" in err
    assert not stats.exists()


def test_simulate_cli_writes_the_sampled_record(tmp_path, capsys):
    scene = tmp_path / "t.toml"
    scene.write_text(synthetic_scene("warped_box", "dims = [14, 14, 14]", dict(width=40, height=40)))
    out = {}
    for fid in ("cycle", "sampled:0.02"):
        stats = tmp_path / f"{fid}.json"
        assert main(["simulate", str(scene), "--stats", str(stats), "--fidelity", fid, "--quiet", "--jobs", "2"]) == 0
        out[fid] = json.loads(stats.read_text())
    s, c = out["sampled:0.02"], out["cycle"]
    assert s["fidelity"] == "sampled" and s["sampled"]["target"] == 0.02
    assert _check(c["cycles"], s, c["cycles_per_pass"])
    assert [k for k, v in enumerate(s["cycles_per_pass"]) if v is not None] == s["sampled"]["stepped"]
    assert "sampled" in capsys.readouterr().out


def test_help_names_the_sampled_level(capsys):
    assert main(["simulate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "sampled[:E]" in text and "95 % interval" in text


def test_sampled_on_a_mixed_scene_with_optimized_transparency():
    scene = _small(load_scene(SCENES / "uses_transparency.toml")).with_render(transparency="optimized")
    ref_img, ref = run_scene(scene, fidelity="cycle", timed=True, progress=False)
    img, got = run_scene(scene, fidelity="sampled", timed=True, progress=False)
    assert np.array_equal(img, ref_img)
    assert got["transparency"]["bound"] == ref["transparency"]["bound"] == "previous_z"
    assert got["sampled"]["passes"] == got["passes"] == ref["passes"]
    assert _check(ref["cycles"], got)


def test_dask_local_cluster_takes_the_sampled_passes(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask distributed (the test extra) is not installed")
    from host.scene.scene import parse_scene
    scene = parse_scene(synthetic_scene("warped_box", "dims = [14, 12, 14]", dict(width=32, height=32)),
                        str(tmp_path / "t.toml"))
    _, local = run_scene(scene, fidelity="sampled", timed=True, progress=False, jobs=1)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0") as c:
        _, remote = run_scene(scene, fidelity="sampled", timed=True, progress=False, scheduler=c.scheduler_address)
    assert not local["sampled"]["exact"]
    for key in ("cycles", "sampled", "cycles_per_pass", "counters_per_pass", "counters", "polys_per_second"):
        assert remote[key] == local[key], key


def test_report_fidelity_section_has_the_sampled_level(tmp_path):
    import csv
    require_data("bluntfin/bluntfinxyz.bin")
    assert main(["report", "--quick", "--sections", "6", "--size", "24", "--out", str(tmp_path)]) == 0
    rows = {r["fidelity"]: r for r in csv.DictReader((tmp_path / "report" / "fidelity.csv").open())}
    assert set(rows) == {"functional", "layers", "analytic", "sampled", "cycle"}
    s = rows["sampled"]
    assert s["image_identical"] == "True" and float(s["cycles_rel_error"]) <= 0.02 and float(s["wall_seconds"]) > 0
    lo, hi = json.loads(s["ci95"])
    assert lo <= int(rows["cycle"]["cycles"]) <= hi and int(s["passes_stepped"]) <= int(s["passes"])


def test_api_takes_the_sampled_level_and_its_target():
    from host import api
    scene = {"grid": {"synthetic": "warped_box", "dims": [6, 6, 6]}, "camera": {"width": 24, "height": 24}}
    _, stats = api.simulate(scene, fidelity="sampled:0.05", jobs=1)
    assert stats["fidelity"] == "sampled" and stats["sampled"]["target"] == 0.05
    for bad in ("sampled:2", "sampled:x"):
        with pytest.raises(api.UserError, match="sampled"):
            api.simulate(scene, fidelity=bad)
