"""`--fidelity auto` meets its tolerance on every shared data set: the analytic level checked on sampled
passes against the cycle level, the cycle level where the check fails (hwsim/auto.py)."""
import pytest
from conftest import ALL_DATA, data_scene

from host.render.run import run_scene
from host.scene.scene import parse_scene
from hwsim.unit import choose_fidelity, fidelity_levels

CAM = dict(width=48, height=48, azimuth=35.0, elevation=25.0, projection="perspective")


def test_levels_are_listed_cheapest_first_and_auto_picks_by_need():
    assert list(fidelity_levels()) == ["functional", "layers", "analytic", "sampled", "cycle"]
    assert choose_fidelity(False, "hardwired", 0.05) == "functional"
    assert choose_fidelity(True, "hardwired", 0.05) == "auto:0.05"
    assert choose_fidelity(True, "microcoded", 0.02) == "auto:0.02"
    # the stated bound only rules the analytic level out: a tolerance below it runs the cycle level
    assert choose_fidelity(True, "hardwired", 0.01) == "cycle"
    assert choose_fidelity(True, "microcoded", 0.0) == "cycle"


_CYCLE = {}


def _cycle_reference(name, hw, scene):
    if (name, hw) not in _CYCLE:
        _CYCLE[name, hw] = run_scene(scene, fidelity="cycle", hw=hw, progress=False)
    return _CYCLE[name, hw]


@pytest.mark.parametrize("hw,tolerance", [("ws1991", 0.05), ("ws1991_microcoded", 0.02), ("modern", 0.02),
                                          ("ws1991", 0.01)])
@pytest.mark.parametrize("name", ALL_DATA)
def test_auto_meets_its_tolerance(name, hw, tolerance):
    scene = parse_scene(data_scene(name, CAM), "t.toml")
    ref_img, ref = _cycle_reference(name, hw, scene)
    img, got = run_scene(scene, fidelity="auto", hw=hw, timed=True, tolerance=tolerance, progress=False)
    assert abs(got["cycles"] - ref["cycles"]) <= tolerance * ref["cycles"]
    assert (img == ref_img).all()
    if tolerance < fidelity_levels()["analytic"]["cycles_error"]["hardwired"]:
        assert got["fidelity"] == "cycle" and "auto" not in got
        return
    auto = got["auto"]
    assert got["fidelity"] == auto["level"] in ("analytic", "cycle")
    assert auto["sampled_passes"] == sorted({0, got["passes"] // 2, got["passes"] - 1})
    assert len(auto["sampled_error"]) == len(auto["sampled_passes"])
    assert auto["max_sampled_error"] == max(abs(e) for e in auto["sampled_error"])
    if auto["level"] == "analytic":
        assert auto["max_sampled_error"] <= tolerance and auto["analytic_in_range"]
    assert got["cycles_per_pass"] == ref["cycles_per_pass"] or auto["level"] == "analytic"


def test_auto_falls_back_to_the_cycle_level_when_a_sampled_pass_is_off():
    """A tolerance the analytic level cannot meet on a sample: the whole frame is timed at the cycle level."""
    from analytic_cases import Case, run_case
    case = Case(("box", (5, 5, 5), 30.0, 20.0), "ws1991_microcoded", "double_z_front_to_back", ("memory.banks_x=1",))
    ref = run_case(case, "cycle")
    unit = run_case(case, "auto:0.05")
    s = unit.timing_summary()
    assert s["fidelity"] == "cycle" and s["auto"]["level"] == "cycle"
    assert s["cycles"] == ref.timing_summary()["cycles"]
    assert [p.cycles for p in unit.passes] == [p.cycles for p in ref.passes]
    assert unit.passes[0].counters == ref.passes[0].counters
    assert "out of range" in s["auto"]["reason"] or s["auto"]["max_sampled_error"] > 0.05
    # within range and tolerance the analytic cycles stand
    case = Case(("box", (5, 5, 5), 30.0, 20.0), "modern", "double_z_front_to_back", ())
    s = run_case(case, "auto:0.02").timing_summary()
    assert s["auto"]["level"] == "analytic" and s["auto"]["max_sampled_error"] <= 0.02
    assert s["cycles"] == run_case(case, "cycle").timing_summary()["cycles"]


def test_auto_works_on_mixed_scenes_too():
    from pathlib import Path
    from host.scene.scene import load_scene
    scene = load_scene(Path(__file__).resolve().parents[1] / "scenes" / "uses_transparency.toml")
    _, got = run_scene(scene, fidelity="auto", timed=True, progress=False)
    assert got["fidelity"] in ("analytic", "cycle") and got["cycles"] > 0 and "uses" in got
    assert got["auto"]["max_sampled_error"] <= 0.05 or got["fidelity"] == "cycle"
