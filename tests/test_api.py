"""The Python API (`from host import api`, docs/api.md): the same images, stats and sweep rows as the
`dzsim` command for the same inputs, and mistakes raised as the project's own errors, not SystemExit."""
import csv
import json

import numpy as np
import pytest

from host import api
from host.cli import main
from host.errors import DzsimError
from host.render.output import read_rgba, write_json
from host.studies.sweep import TIMING_COLUMNS, toml_document
from hwsim.config import ConfigError
from microcode.errors import UserError

SCENE = {
    "grid": {"synthetic": "warped_box", "dims": [5, 5, 5], "scalar": "analytic"},
    "camera": {"width": 16, "height": 16, "azimuth": 30.0},
    "transfer": {"range": [0.0, 1.0], "points": [[0.0, 0.0, 0.0, 0.3, 0.0], [1.0, 1.0, 0.8, 0.3, 12.0]]},
}
TIMES = TIMING_COLUMNS + ("stage_wall_seconds",)      # the flat rows' columns and the stats' record


@pytest.fixture()
def scene_file(tmp_path):
    path = tmp_path / "box.toml"
    path.write_text(toml_document(SCENE))
    return path


def _json(stats: dict, path) -> dict:
    """Stats as the CLI's --stats file holds them, without the wall times."""
    write_json(path, stats)
    return _untimed(json.loads(path.read_text()))


def _untimed(stats: dict) -> dict:
    return {k: v for k, v in stats.items() if k not in TIMES}


def test_render_equals_the_cli(scene_file, tmp_path):
    assert main(["render", str(scene_file), "-o", str(tmp_path / "cli.exr"), "--stats", str(tmp_path / "cli.json"),
                 "--quiet"]) == 0
    image, stats = api.render(str(scene_file))
    assert image.shape == (16, 16, 4) and stats["passes"] > 1
    np.testing.assert_array_equal(image.astype(np.float32), read_rgba(tmp_path / "cli.exr"))
    assert _json(stats, tmp_path / "api.json") == _untimed(json.loads((tmp_path / "cli.json").read_text()))


def test_simulate_with_overrides_equals_the_cli(scene_file, tmp_path):
    assert main(["simulate", str(scene_file), "--stats", str(tmp_path / "cli.json"), "--hw", "ws1991_microcoded",
                 "--set", "zunit.and_delay_ns=0", "--set", "zunit.pipelined_and=true", "--quiet"]) == 0
    _, stats = api.simulate(str(scene_file), hardware="ws1991_microcoded",
                            overrides={"zunit.and_delay_ns": 0, "zunit.pipelined_and": True})
    assert stats["cycles"] > 0 and stats["hardware"]["values"]["zunit"]["pipelined_and"] is True
    assert _json(stats, tmp_path / "api.json") == _untimed(json.loads((tmp_path / "cli.json").read_text()))


def test_a_scene_dict_is_the_scene_file(scene_file):
    from_dict, _ = api.render(api.load_scene(SCENE), fidelity="functional")
    from_file, _ = api.render(api.load_scene(scene_file), fidelity="functional")
    np.testing.assert_array_equal(from_dict, from_file)


def test_hardware_and_presets():
    assert "ws1991" in api.presets()
    cfg = api.hardware("modern", {"zunit.and_delay_ns": 1})
    assert cfg.get("zunit.and_delay_ns") == 1.0 and cfg.flat()["zunit.and_delay_ns"] == 1.0
    assert api.hardware().name == api.hardware("ws1991").name


def _sweep_doc() -> dict:
    return {"name": "api", "scenes": ["box.toml"], "fidelity": ["functional", "analytic"],
            "vary": {"render.z_bits": [16, 24], "hardware.zunit.and_delay_ns": [0.0, 2.0]}}


def _csv_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return "" if v is None else str(v)


def test_sweep_rows_equal_the_cli_csv(scene_file, tmp_path):
    sweep_file = tmp_path / "api.toml"
    sweep_file.write_text(toml_document(_sweep_doc()))
    assert main(["sweep", str(sweep_file), "--jobs", "1", "--quiet", "--out", str(tmp_path / "cli.csv")]) == 0
    with open(tmp_path / "cli.csv", newline="", encoding="utf-8") as f:
        cli_rows = list(csv.DictReader(f))
    rows = api.sweep(sweep_file, out=tmp_path / "api.csv")
    assert len(rows) == len(cli_rows) == 8
    for row, cli_row in zip(rows, cli_rows):
        for col, text in cli_row.items():
            if col not in TIMING_COLUMNS:
                assert text == _csv_text(row.get(col)), col
    from_dict = api.sweep(_sweep_doc(), base_dir=tmp_path)        # the same points, keys and stats
    assert [_untimed(r) for r in from_dict] == [_untimed(r) for r in rows]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["api.csv", "api.jsonl", "api.per_pass.jsonl", "api.toml",
                                                          "box.toml", "cli.csv", "cli.jsonl", "cli.per_pass.jsonl"]


@pytest.mark.parametrize("call, error", [
    (lambda: api.load_scene("no_such_scene.toml"), DzsimError),
    (lambda: api.load_scene({"grid": {"synthetic": "warped_box"}, "camera": {"width": 0}}), DzsimError),
    (lambda: api.render({"grid": {"synthetic": "warped_box", "dims": "big"}}), DzsimError),
    (lambda: api.load_scene({"grid": {"synthetic": "warped_box"}, "camera": {"width": np.int64(8)}}), DzsimError),
    (lambda: api.render(SCENE, fidelity="fast"), DzsimError),
    (lambda: api.render(SCENE, method="trace"), DzsimError),
    (lambda: api.render(SCENE, hardware="ws1992"), ConfigError),
    (lambda: api.simulate(SCENE, fidelity="functional"), DzsimError),
    (lambda: api.simulate(SCENE, overrides={"zunit.and_delay_ns": -1.0}), ConfigError),
    (lambda: api.simulate(SCENE, overrides={"zunit.no_such_key": 1}), ConfigError),
    (lambda: api.simulate(SCENE, overrides=["zunit.and_delay_ns=1"]), ConfigError),
    (lambda: api.simulate(SCENE, jobs=0), DzsimError),
    (lambda: api.simulate(SCENE, tolerance=float("nan")), DzsimError),
    (lambda: api.hardware("modern", {"memory.banks_x": 0}), ConfigError),
])
def test_mistakes_raise_the_projects_errors(call, error):
    with pytest.raises(error) as e:
        call()
    assert isinstance(e.value, UserError) and str(e.value)


def test_a_bad_sweep_dict_is_an_error_and_leaves_nothing(tmp_path):
    (tmp_path / "box.toml").write_text(toml_document(SCENE))
    with pytest.raises(DzsimError, match="unknown knob"):
        api.sweep({"scenes": ["box.toml"], "vary": {"render.zbits": [16]}}, base_dir=tmp_path)
    with pytest.raises(DzsimError, match="base_dir"):
        api.sweep({"scenes": ["box.toml"]}, base_dir=tmp_path / "absent")
    assert [p.name for p in tmp_path.iterdir()] == ["box.toml"]


def test_preview_is_the_png_pixels():
    image, _ = api.render(SCENE)
    rgb, rgba = api.preview(image), api.preview(image, "none")
    assert rgb.shape == (16, 16, 3) and rgba.shape == (16, 16, 4) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(api.preview(image, "0.32,0.34,0.43"), rgb)
