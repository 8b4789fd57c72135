"""`--fidelity auto` meets its tolerance on every shared data set (hwsim/fidelity.toml's stated bounds)."""
import pytest
from conftest import ALL_DATA, data_scene

from host.render import run_scene
from host.scene import parse_scene
from hwsim.unit import choose_fidelity, fidelity_levels

CAM = dict(width=48, height=48, azimuth=35.0, elevation=25.0, projection="perspective")


def test_levels_are_listed_cheapest_first_and_auto_picks_by_need():
    assert list(fidelity_levels()) == ["functional", "layers", "analytic", "cycle"]
    assert choose_fidelity(False, "hardwired", 0.05) == "functional"
    assert choose_fidelity(True, "hardwired", 0.05) == "analytic"
    assert choose_fidelity(True, "microcoded", 0.05) == "cycle"
    assert choose_fidelity(True, "hardwired", 0.0) == "cycle"


_CYCLE = {}


def _cycle_reference(name, hw, scene):
    if (name, hw) not in _CYCLE:
        _CYCLE[name, hw] = run_scene(scene, fidelity="cycle", hw=hw, progress=False)
    return _CYCLE[name, hw]


@pytest.mark.parametrize("hw,tolerance", [("ws1991", 0.05), ("ws1991_microcoded", 0.08), ("ws1991", 0.01)])
@pytest.mark.parametrize("name", ALL_DATA)
def test_auto_meets_its_tolerance(name, hw, tolerance):
    scene = parse_scene(data_scene(name, CAM), "t.toml")
    ref_img, ref = _cycle_reference(name, hw, scene)
    img, got = run_scene(scene, fidelity="auto", hw=hw, timed=True, tolerance=tolerance, progress=False)
    assert got["fidelity"] == ("analytic" if tolerance >= 0.05 else "cycle")
    assert abs(got["cycles"] - ref["cycles"]) <= tolerance * ref["cycles"]
    assert (img == ref_img).all()


def test_auto_works_on_mixed_scenes_too():
    from pathlib import Path
    from host.scene import load_scene
    scene = load_scene(Path(__file__).resolve().parents[1] / "scenes" / "uses_transparency.toml")
    _, got = run_scene(scene, fidelity="auto", timed=True, progress=False)
    assert got["fidelity"] == "analytic" and got["cycles"] > 0 and "uses" in got
