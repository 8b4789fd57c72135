"""dzsim sweep: a 50-point sweep over two scenes, resuming after a stop and after SIGKILL, Dask,
the TOML writer behind knob validation, and bad sweep files as one-line errors with nothing written."""
import csv
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from host.cli import main
from host.errors import DzsimError
from host.studies.sweep import TIMING_COLUMNS, load_sweep, run_sweep, toml_document
from hwsim.config import load_config

REPO = Path(__file__).resolve().parents[1]

BOX = """\
[grid]
synthetic = "warped_box"
dims = [5, 5, 5]
scalar = "analytic"

[camera]
width = 16
height = 16

[transfer]
range = [0.0, 1.0]
points = [[0.0, 0.0, 0.0, 0.3, 0.0], [1.0, 1.0, 0.8, 0.3, 12.0]]
"""

SHELL = """\
[grid]
synthetic = "spherical_shell"
dims = [5, 9, 5]
scalar = "analytic"

[camera]
width = 16
height = 16
"""


def _float_hw_key() -> str:
    """Some float hardware key of the schema (the presets are still being filled in)."""
    flat = load_config().flat()
    return next(k for k, v in flat.items() if isinstance(v, float) and not isinstance(v, bool))


def _sweep_text() -> str:
    hw = _float_hw_key()
    value = load_config().flat()[hw]
    # 2 scenes x (3 x 2 x 2 x 2 = 24 combinations + 3 explicit points) = 54 points
    return f"""\
name = "small"
scenes = ["scenes/box.toml", "scenes/shell.toml"]
fidelity = ["functional"]

[vary]
"render.z_bits" = [16, 24, "float"]
"render.depth_margin" = [0.0, 0.1]
"render.thickness" = ["zbuffer", "exact"]
"camera.azimuth" = [30.0, 60.0]

[[points]]
"render.z_bits" = 32
"camera.projection" = "perspective"
"grid.dims" = [6, 9, 6]

[[points]]
"hardware.{hw}" = {value * 2.0!r}
"hardware.memory.id_bits" = 32

[[points]]
"hardware.memory.id_bits" = 4          # out of [8, 32]: an error row, not a failed sweep
"""


N_POINTS = 54


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    (d / "scenes").mkdir()
    (d / "scenes" / "box.toml").write_text(BOX)
    (d / "scenes" / "shell.toml").write_text(SHELL)
    (d / "small.toml").write_text(_sweep_text())
    return d


@pytest.fixture(scope="module")
def clean(sweep_dir):
    """A clean full run on 2 local processes: (result, rows, seconds)."""
    t0 = time.perf_counter()
    result = run_sweep(sweep_dir / "small.toml", jobs=2, quiet=True)
    return result, _rows(result.csv), time.perf_counter() - t0


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _untimed(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def _journal_keys(path):
    return [json.loads(line)["key"] for line in Path(path).read_text().splitlines()]


def test_sweep_runs_every_point_with_every_column(clean, sweep_dir):
    result, rows, seconds = clean
    print(f"\n{N_POINTS}-point sweep, 2 local processes: {seconds:.2f} s")
    assert result.csv == sweep_dir / "small.csv" and result.journal == sweep_dir / "small.jsonl"
    assert result.points == result.ran == len(rows) == N_POINTS and result.skipped == 0 and result.missing == 0
    assert len({r["key"] for r in rows}) == N_POINTS
    hw = _float_hw_key()
    knobs = ["scene", "fidelity", "render.z_bits", "render.depth_margin", "render.thickness", "camera.azimuth",
             "camera.projection", "grid.dims", f"hardware.{hw}", "hardware.memory.id_bits"]
    assert list(rows[0])[:1 + len(knobs)] == ["key"] + knobs
    for col in ("error", "reference_error", "rmse", "psnr", "passes", "faces", "fragments_total", "writes_total",
                "wall_seconds", "fragments_per_pass", "writes_per_pass", "composite.layers", "hardware.name"):
        assert col in rows[0], col
    assert {r["scene"] for r in rows} == {"scenes/box.toml", "scenes/shell.toml"}

    bad = [r for r in rows if r["hardware.memory.id_bits"] == "4"]
    assert len(bad) == 2 and all("memory.id_bits" in r["error"] and r["passes"] == "" for r in bad)
    assert result.errors == 2
    good = [r for r in rows if not r["error"]]
    assert len(good) == N_POINTS - 2
    for r in good:
        assert int(r["passes"]) >= 2 and float(r["wall_seconds"]) > 0
        assert json.loads(r["fragments_per_pass"]) and sum(json.loads(r["fragments_per_pass"])) == \
            int(r["fragments_total"])
        assert float(r["rmse"]) >= 0 and float(r["psnr"]) > 40, r
        # a knob a point does not set shows the value it ran with
        assert r["render.thickness"] in ("zbuffer", "exact") and r["camera.projection"] in ("orthographic",
                                                                                            "perspective")
    ref_like = [r for r in good if r["render.z_bits"] == "float" and r["render.thickness"] == "exact"
                and float(r["render.depth_margin"]) == 0.0]
    assert ref_like and all(r["psnr"] == "inf" and float(r["rmse"]) == 0.0 for r in ref_like)
    quantized = [r for r in good if r["render.z_bits"] == "16" and r["render.thickness"] == "zbuffer"]
    assert all(0 < float(r["rmse"]) and math.isfinite(float(r["psnr"])) for r in quantized)
    hw_point = [r for r in good if float(r[f"hardware.{hw}"]) != load_config().flat()[hw]]
    assert len(hw_point) == 2 and all(r["hardware.memory.id_bits"] == "32" for r in hw_point)
    assert sum(1 for r in good if r["grid.dims"] == "[6,9,6]") == 2
    assert len(_journal_keys(result.journal)) == N_POINTS


def test_keys_are_stable(sweep_dir, tmp_path):
    """A point's key hashes its knob values: the same whatever the order of [vary] or 0 vs 0.0."""
    keys = [p.key for p in load_sweep(sweep_dir / "small.toml").points]
    text = _sweep_text()
    lines = text.splitlines()
    i = lines.index("[vary]")
    block = lines[i + 1:i + 5]
    lines[i + 1:i + 5] = [block[3], block[1].replace("0.0,", "0,"), block[2], block[0]]
    (tmp_path / "scenes").symlink_to(sweep_dir / "scenes")
    (tmp_path / "small.toml").write_text("\n".join(lines) + "\n")
    assert sorted(p.key for p in load_sweep(tmp_path / "small.toml").points) == sorted(keys)
    assert len(set(keys)) == len(keys) == N_POINTS


def test_resume_after_a_stop_runs_only_the_missing_points(clean, sweep_dir, tmp_path):
    out = tmp_path / "resumed.csv"
    first = run_sweep(sweep_dir / "small.toml", jobs=2, out=out, quiet=True, limit=20)
    assert first.ran == 20 and first.missing == N_POINTS - 20
    assert len(_journal_keys(tmp_path / "resumed.jsonl")) == 20
    assert len(_rows(out)) == 20                     # the CSV holds what is finished so far
    second = run_sweep(sweep_dir / "small.toml", jobs=2, out=out, quiet=True)
    assert second.skipped == 20 and second.ran == N_POINTS - 20 and second.missing == 0
    keys = _journal_keys(tmp_path / "resumed.jsonl")
    assert len(keys) == len(set(keys)) == N_POINTS     # nothing ran twice
    assert _untimed(_rows(out)) == _untimed(clean[1])
    third = run_sweep(sweep_dir / "small.toml", jobs=2, out=out, quiet=True)
    assert third.ran == 0 and third.skipped == N_POINTS
    assert _untimed(_rows(out)) == _untimed(clean[1])


def test_resume_after_sigkill(clean, sweep_dir, tmp_path):
    """Kill `dzsim sweep` with SIGKILL once the journal has lines; the rerun runs only the rest."""
    out = tmp_path / "killed.csv"
    journal = tmp_path / "killed.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "host.cli", "sweep", str(sweep_dir / "small.toml"),
                             "--out", str(out), "--jobs", "1", "--quiet"], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_text().count("\n") >= 3:
                break
            time.sleep(0.002)
        assert proc.poll() is None, f"the sweep ended before it could be killed: {proc.stderr.read()!r}"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()
    with open(journal, "a") as f:                    # as if killed in the middle of a line
        f.write('{"key": "torn')
    done = len(_journal_keys_lenient(journal))
    assert 3 <= done < N_POINTS
    result = run_sweep(sweep_dir / "small.toml", jobs=1, out=out, quiet=True)
    assert result.skipped == done and result.ran == N_POINTS - done
    keys = _journal_keys(journal)
    assert len(keys) == len(set(keys)) == N_POINTS
    assert _untimed(_rows(out)) == _untimed(clean[1])


def _journal_keys_lenient(path):
    return [json.loads(line)["key"] for line in Path(path).read_text().split("\n")[:-1]]


def test_dask_gives_the_same_rows(clean, sweep_dir, tmp_path, capsys):
    """`dzsim sweep --scheduler` on a 2-worker LocalCluster: the same rows as the local run."""
    distributed = pytest.importorskip("distributed")
    t0 = time.perf_counter()
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0") as c:
        t1 = time.perf_counter()
        code = main(["sweep", str(sweep_dir / "small.toml"), "--scheduler", c.scheduler_address,
                     "--out", str(tmp_path / "dask.csv"), "--quiet"])
        t2 = time.perf_counter()
    err = capsys.readouterr().err
    print(f"\n{N_POINTS}-point sweep on a 2-worker LocalCluster: {t2 - t1:.2f} s (+ {t1 - t0:.2f} s cluster start)")
    assert code == 0, err
    assert f"{N_POINTS} points ({N_POINTS} run, 0 from the journal, 2 with errors)" in err
    assert len(_journal_keys(tmp_path / "dask.jsonl")) == N_POINTS
    assert _untimed(_rows(tmp_path / "dask.csv")) == _untimed(clean[1])


def test_timed_fidelities_when_built(sweep_dir, tmp_path):
    """analytic and cycle points, where those levels exist yet: timing columns appear in the CSV."""
    fids = ["functional"] + [f for f, mod in (("analytic", "hwsim.analytic"), ("cycle", "hwsim.pipeline"))
                             if importlib.util.find_spec(mod) is not None]
    if len(fids) == 1:
        pytest.skip("neither hwsim.analytic nor hwsim.pipeline exists yet")
    untimed = ["layers"] if importlib.util.find_spec("hwsim.layers") is not None else []
    sweep = tmp_path / "timed.toml"
    sweep.write_text(f'scenes = ["{sweep_dir / "scenes" / "box.toml"}"]\nfidelity = {json.dumps(fids + untimed)}\n')
    result = run_sweep(sweep, jobs=1, quiet=True)
    rows = _rows(result.csv)
    assert [r["fidelity"] for r in rows] == fids + untimed
    assert all(not r["error"] for r in rows), [r["error"] for r in rows]
    for r in rows[1:len(fids)]:
        assert float(r["cycles"]) > 0 and float(r["clock_hz"]) > 0
    for r in rows[1:]:
        assert r["rmse"] == rows[0]["rmse"]          # every level draws the functional images


def test_toml_writer_round_trips():
    doc = {"grid": {"synthetic": "warped_box", "dims": [5, 6, 7], "warp": 0.1, "odd": 'a "q" \\ \n é'},
           "camera": {"width": 16, "fov": float("inf"), "flag": True, "tiny": 1e-300},
           "transfer": {"points": [[0.0, 1.0], [1.0, -2.5e10]]},
           "grids": [{"synthetic": "a"}, {"synthetic": "b", "dims": [2, 2, 2]}]}
    assert tomllib.loads(toml_document(doc)) == doc


def test_default_scene_and_the_example_sweep(tmp_path):
    sweep = tmp_path / "d.toml"
    sweep.write_text('scenes = ["default"]\n[vary]\n"camera.width" = [12]\n"camera.height" = [12]\n'
                     '"grid.dims" = [[5, 5, 5]]\n')
    result = run_sweep(sweep, jobs=1, quiet=True)
    (row,) = _rows(result.csv)
    assert row["scene"] == "default" and not row["error"] and row["psnr"] != ""
    example = REPO / "scenes" / "sweeps" / "zbits_margin.toml"
    from conftest import require_data
    require_data("bluntfin/bluntfinxyz.bin")
    require_data("combustor/combxyz.bin")
    points = load_sweep(example).points               # checks every point; loads the grids
    assert len(points) == 64 and {p.knobs["scene"] for p in points} == {"../bluntfin.toml", "../combustor.toml"}


BAD = {
    "unknown knob": '[vary]\n"render.zbits" = [16]\n',
    "unknown prefix": '[vary]\n"lens.focus" = [1.0]\n',
    "unknown top key": 'sceens = ["x"]\n',
    "empty vary list": '[vary]\n"render.z_bits" = []\n',
    "not a list": '[vary]\n"render.z_bits" = 16\n',
    "bad scene value": '[vary]\n"render.z_bits" = [17]\n',
    "wrong scene type": '[vary]\n"camera.width" = ["wide"]\n',
    "bad grid key": '[vary]\n"grid.dims" = [[1, 2]]\n',
    "unknown generator key": '[[points]]\n"grid.wobble" = 2\n',
    "unknown hardware key": '[vary]\n"hardware.zunit.no_such_key" = [1.0]\n',
    "wrong hardware type": '[vary]\n"hardware.memory.id_bits" = ["wide"]\n',
    "bad fidelity": 'fidelity = ["exactish"]\n',
    "unknown preset": 'hardware = "no_such_preset"\n',
    "both scenes and vary.scene": '[vary]\nscene = ["default"]\n',
    "not toml": '[vary\n',
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_sweep_files_are_one_line_errors(case, tmp_path, capsys):
    (tmp_path / "box.toml").write_text(BOX)
    sweep = tmp_path / "bad.toml"
    sweep.write_text(('' if case == "not toml" else 'scenes = ["box.toml"]\n') + BAD[case])
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["sweep", str(sweep), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dzsim: error: ") and err.count("\n") == 1, err
    assert "bad.toml" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("case", ["missing sweep", "missing scene", "scene fails to load", "bad --out",
                                  "missing --out folder", "bad --jobs"])
def test_bad_input_is_one_line_exit_2(case, tmp_path, capsys):
    (tmp_path / "box.toml").write_text(BOX)
    (tmp_path / "broken.toml").write_text(BOX.replace("[camera]", "[camera]\ndolly = 2"))
    sweep = tmp_path / "s.toml"
    sweep.write_text('scenes = ["box.toml"]\n')
    args = ["sweep", str(sweep), "--quiet"]
    if case == "missing sweep":
        args[1] = str(tmp_path / "nope.toml")
    elif case == "missing scene":
        sweep.write_text('scenes = ["box.toml", "nope.toml"]\n')
    elif case == "scene fails to load":
        sweep.write_text('scenes = ["box.toml", "broken.toml"]\n')
    elif case == "bad --out":
        args += ["--out", str(tmp_path / "out.txt")]
    elif case == "missing --out folder":
        args += ["--out", str(tmp_path / "no" / "out.csv")]
    else:
        args += ["--jobs", "0"]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("dzsim: error: ") and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_journal_in_use_is_an_error(sweep_dir, tmp_path):
    fcntl = pytest.importorskip("fcntl")
    journal = tmp_path / "busy.jsonl"
    with open(journal, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        with pytest.raises(DzsimError, match="another dzsim sweep"):
            run_sweep(sweep_dir / "small.toml", jobs=1, out=tmp_path / "busy.csv", quiet=True)
    assert not (tmp_path / "busy.csv").exists()
