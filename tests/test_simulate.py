"""`dzsim simulate` end to end: the cycle path's images equal the functional path's on the shared data,
the stats carry the timing, programs and --set work on every scene, bad configs are one-line errors."""
import json

import pytest
from conftest import ALL_DATA, data_scene, synthetic_scene

from host.cli import main
from host.scene.scene import parse_scene

SMALL = dict(width=32, height=32, azimuth=35.0, elevation=25.0)
SYNTHETIC = [("warped_box", "dims = [6, 6, 6]"), ("spherical_shell", "dims = [5, 9, 5]"),
             ("warped_box_tets", "dims = [4, 4, 4]"), ("triangle_soup", "count = 300\npixels = 20.0")]


def _layers(scene, fidelity):
    out = []
    from host.render.driver import build_unit, prepare, resolve_config, resolve_program, run_peel
    cfg = resolve_config(scene)
    prep = prepare(scene, cfg)
    unit = build_unit(prep, cfg, resolve_program(scene), fidelity)
    passes = run_peel(unit, prep.triangles, on_layer=lambda k, ids, z: out.append((ids.copy(), z.copy())))
    return out, passes, unit


@pytest.mark.parametrize("order", ["front_to_back", "back_to_front"])
@pytest.mark.parametrize("name", ALL_DATA)
def test_cycle_images_are_bit_identical_to_functional(name, order):
    scene = parse_scene(data_scene(name, SMALL, dict(order=order, z_bits=24)), "t.toml")
    # identical layers (ids and stored depths) give identical images: compositing is deterministic
    ref, pref, _ = _layers(scene, "functional")
    for fidelity in ("cycle", "analytic"):
        got, pgot, unit = _layers(scene, fidelity)
        assert len(got) == len(ref)
        for (ia, za), (ib, zb) in zip(ref, got):
            assert (ia == ib).all() and (za == zb).all()
        assert [p.fragments for p in pgot] == [p.fragments for p in pref]
        assert [p.z_writes for p in pgot] == [p.z_writes for p in pref]
        assert all(p.cycles and p.cycles > 0 for p in pgot)


@pytest.mark.parametrize("name", ["bluntfin", "post_tets"])
def test_cycle_counters_equal_stepping_every_clock_on_shared_data(name, monkeypatch):
    """The cycle kernel's clock skipping (hwsim/README.md A9) on real grids: every counter of every
    pass equals evaluating each clock."""
    from hwsim.pipeline import CycleUnit
    scene = parse_scene(data_scene(name, dict(SMALL, width=48, height=48), dict(z_bits=24)), "t.toml")
    _, fast, _ = _layers(scene, "cycle")
    monkeypatch.setattr(CycleUnit, "skip_quiet_clocks", False)
    _, step, _ = _layers(scene, "cycle")
    assert len(fast) == len(step) >= 3
    assert [p.counters for p in fast] == [p.counters for p in step]


@pytest.mark.parametrize("program", ["classic", "double_z"])
@pytest.mark.parametrize("case", range(len(SYNTHETIC) + 2))
def test_programs_and_set_work_on_every_scene_kind(case, program, tmp_path):
    if case < len(SYNTHETIC):
        name, keys = SYNTHETIC[case]
        text = synthetic_scene(name, keys, SMALL, dict(program=program))
    else:
        text = data_scene(["bluntfin", "post_tets"][case - len(SYNTHETIC)], SMALL, dict(program=program))
    scene_path = tmp_path / "s.toml"
    scene_path.write_text(text)
    stats_path = tmp_path / "s.json"
    assert main(["simulate", str(scene_path), "--stats", str(stats_path), "--set", "zunit.and_delay_ns=3.0",
                 "--quiet"]) == 0
    stats = json.loads(stats_path.read_text())
    for key in ("polys_per_second", "cycles", "clock_hz", "fragments_total", "passes", "simulated_seconds",
                "memory_bytes", "stall_cycles"):
        assert key in stats, key
    assert stats["cycles"] > 0 and stats["polys_per_second"] > 0
    assert stats["hardware"]["values"]["zunit"]["and_delay_ns"] == 3.0
    if program == "classic":
        assert stats["passes"] == 1 and stats["memory_bytes"]["previous_z_read"] == 0
    else:
        assert stats["memory_bytes"]["previous_z_read"] > 0


@pytest.mark.parametrize("setting,expect", [
    ("zunit.nonsense=1", "unknown hardware key"),
    ("host.bus_bytes_per_s=0", "bus_bytes_per_s"),
    ("zunit.fragment_fifo_depth=0", "fragment_fifo_depth"),
    ("memory.id_bits=8", "8-bit id buffer"),
    ("unit=\"vliw\"", "unit"),
])
def test_impossible_configurations_are_one_line_errors(setting, expect, tmp_path, capsys):
    scene_path = tmp_path / "s.toml"
    scene_path.write_text(synthetic_scene("warped_box", "dims = [8, 8, 8]", SMALL))
    code = main(["simulate", str(scene_path), "--stats", str(tmp_path / "s.json"), "-o", str(tmp_path / "o.exr"),
                 "--set", setting, "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and expect in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]
