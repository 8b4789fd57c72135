"""Hostile input (issue 9 §3): every case ends in a clean one-line error or in valid output.

Each case of tests/hostile_cases.py runs `dzsim` in a fresh folder and must:
- exit 2 with exactly one line on stderr, `dzsim: error: ...` naming the problem, no traceback,
  and leave the folder exactly as it was (nothing written, nothing overwritten, no temporaries);
- or, for valid input, exit 0 and write its outputs: strict JSON without NaN or Infinity, finite
  EXR pixels, no temporary names left;
- finish within TIMEOUT (180 s: a SIGALRM in-process, subprocess timeout otherwise);
- stay under 2 GB: subprocess cases run under RLIMIT_AS = 2 GiB (so their memory budget, host.budget, is
  what that limit leaves), in-process cases with DZSIM_MEMORY_LIMIT = 2 GiB check the process's peak RSS.

Most cases run in-process through `host.cli.main` (fast: numba compiles once).  Cases that may
block (FIFOs, /dev/zero), allocate (size limits) or need a signal run in a subprocess.
The default run is the fixed list minus the cases marked slow; the fuzz run adds those and
hypothesis-generated values:  pytest -m fuzz tests/test_hostile.py  (or DZSIM_FUZZ=1).
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import os
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hostile_cases import FIFO, FOLDER, TINY, all_cases, is_finite_json

REPO = Path(__file__).resolve().parents[1]
TIMEOUT = 180       # a hang guard, s: it also covers the first compile of the kernels a case needs on a fresh clone
                    # (up to 39 s measured on 2 idle cores with two test workers)
MEMORY = 2 << 30
FUZZ = os.environ.get("DZSIM_FUZZ") == "1"
CASES = all_cases()


def _make(case, d: Path) -> None:
    (d / "out").mkdir()
    for name, content in case.files.items():
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if content is FIFO:
            os.mkfifo(p)
        elif content is FOLDER:
            p.mkdir(exist_ok=True)
        elif isinstance(content, tuple):        # ("link" | "symlink", target relative to the case folder / p)
            kind, target = content
            os.link(d / target, p) if kind == "link" else os.symlink(target, p)
        else:
            p.write_bytes(content if isinstance(content, bytes) else content.encode())
    for name, (head, size) in case.sparse.items():
        with open(d / name, "wb") as f:
            f.write(head)
            f.truncate(size)
    for name in case.read_only:
        os.chmod(d / name, 0o555)


def snapshot(d: Path) -> dict:
    """Every entry under d: kind, size, mtime and a hash of the first MiB (sparse files are huge)."""
    out = {}
    for root, dirs, files in os.walk(d):
        for name in dirs + files:
            p = Path(root) / name
            st = p.lstat()
            rel = str(p.relative_to(d))
            if p.is_symlink() or not (p.is_file() or p.is_dir()):
                out[rel] = ("special",)
            elif p.is_dir():
                out[rel] = ("dir",)
            else:
                with open(p, "rb") as f:
                    out[rel] = (st.st_size, st.st_mtime_ns, hashlib.sha1(f.read(1 << 20)).hexdigest())
    return out


class _Alarm(Exception):
    pass


def _alarm(signum, frame):
    raise _Alarm(f"no result after {TIMEOUT} s")


def run_inprocess(args, cwd: Path) -> tuple[int, str, float]:
    from host.cli import main
    err, out = io.StringIO(), io.StringIO()
    old_dir, old_handler = os.getcwd(), signal.signal(signal.SIGALRM, _alarm)
    old_limit = os.environ.get("DZSIM_MEMORY_LIMIT")
    os.environ["DZSIM_MEMORY_LIMIT"] = old_limit or str(MEMORY)     # the memory budget is what the test allows
    os.chdir(cwd)
    signal.alarm(TIMEOUT)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = main(list(args))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old_handler)
        os.chdir(old_dir)
        if old_limit is None:
            os.environ.pop("DZSIM_MEMORY_LIMIT")
    return code, err.getvalue(), time.perf_counter() - t0


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


def _env(extra=None):
    env = dict(os.environ, **(extra or {}))
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def run_subprocess(args, cwd: Path, env=None) -> tuple[int, str, float]:
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "host.cli", *args], cwd=cwd, capture_output=True, text=True,
                           timeout=TIMEOUT, preexec_fn=_limit_memory, env=_env(env))
    except subprocess.TimeoutExpired:
        pytest.fail(f"dzsim {' '.join(args)[:200]}: no result after {TIMEOUT} s (a hang)")
    return r.returncode, r.stderr, time.perf_counter() - t0


def check_outputs(case, d: Path, before: dict, after: dict) -> None:
    from host.render.output import read_exr
    for rel in case.outputs:
        p = d / rel
        assert p.is_file(), f"{rel} not written"
        if p.suffix == ".json":
            data = json.loads(p.read_text(), parse_constant=lambda c: pytest.fail(f"{rel}: {c} in strict JSON"))
            assert is_finite_json(data)
        elif p.suffix == ".exr":
            for name, px in read_exr(p).items():
                assert np.all(np.isfinite(px)), f"{rel}: channel {name} not finite"
        elif p.suffix == ".csv":
            with open(p, newline="", encoding="utf-8") as f:
                assert list(csv.DictReader(f))
    new = set(after) - set(before)
    assert not [n for n in new if Path(n).name.startswith(".")], f"temporaries left: {sorted(new)}"
    changed = [k for k in before if k not in case.outputs and after.get(k) != before[k]
               and not k.endswith(".jsonl")]
    assert not changed, f"inputs changed: {changed}"


def run_case(case, tmp_path: Path) -> None:
    if case.read_only and os.geteuid() == 0:
        pytest.skip("root ignores folder permissions (the /proc case covers a folder nobody can write)")
    d = tmp_path / "case"
    d.mkdir()
    _make(case, d)
    before = snapshot(d)
    try:
        code, err, seconds = (run_subprocess(case.args, d, case.env) if case.sub else run_inprocess(case.args, d))
    finally:
        for name in case.read_only:
            os.chmod(d / name, 0o755)
    after = snapshot(d)
    assert "Traceback" not in err, err[-3000:]
    assert not re.search(r"\b[A-Z]\w*Warning: ", err), err[-3000:]          # numpy's RuntimeWarning, ...
    assert seconds < TIMEOUT
    if not case.sub:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        assert peak < MEMORY, f"peak RSS {peak / 2**30:.2f} GiB"
    if case.ok:
        assert code == 0, err
        check_outputs(case, d, before, after)
    else:
        lines = err.strip().splitlines()
        assert code == 2, (code, err[-2000:])
        assert len(lines) == 1, err[-2000:]
        assert lines[0].startswith("dzsim: error:"), lines[0]
        assert case.expect in lines[0], (case.expect, lines[0])
        assert after == before, (sorted(set(after) ^ set(before)), case.id)


@pytest.mark.parametrize("case", [c for c in CASES if not c.slow], ids=lambda c: c.id)
def test_hostile(case, tmp_path):
    run_case(case, tmp_path)


@pytest.mark.fuzz
@pytest.mark.parametrize("case", [c for c in CASES if c.slow], ids=lambda c: c.id)
def test_hostile_slow(case, tmp_path):
    run_case(case, tmp_path)


def test_suite_size():
    """Issue 9 item 7: at least 300 generated cases, across every family."""
    assert len([c for c in CASES if not c.slow]) >= 300
    assert {c.family for c in CASES} >= {"output paths", "non-UTF-8", "base only", "hardware values", "CPU values",
                                         "scene shapes", "memory", "commands"}


# ---------------------------------------------------------------- Ctrl-C, CSV, many grids

def _interrupt(args, cwd: Path, after_s: float) -> tuple[int, str]:
    p = subprocess.Popen([sys.executable, "-m", "host.cli", *args], cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=_env(), start_new_session=True,
                         preexec_fn=_limit_memory)
    time.sleep(after_s)
    os.killpg(p.pid, signal.SIGINT)          # as a terminal's Ctrl-C: the whole process group
    try:
        out, err = p.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        pytest.fail(f"still running {TIMEOUT} s after Ctrl-C")
    return p.returncode, err


SLOW_SCENE = ('[grid]\nsynthetic = "warped_box"\ndims = [40, 40, 40]\n'
              '[camera]\nwidth = 512\nheight = 512\n')   # 10 s or more of work: Ctrl-C at 4 s lands mid-run


@pytest.mark.parametrize("cmd", ["render", "simulate", "sweep"])
def test_ctrl_c_exits_130_quietly_and_leaves_nothing(cmd, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "s.toml").write_text(SLOW_SCENE)
    (tmp_path / "w.toml").write_text('scenes = ["s.toml"]\nfidelity = ["cycle"]\n[vary]\n'
                                     '"camera.azimuth" = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0]\n')
    args = {"render": ["render", "s.toml", "-o", "out/o.exr", "--stats", "out/s.json", "--layers", "out/L",
                       "--fidelity", "cycle"],
            "simulate": ["simulate", "s.toml", "--stats", "out/s.json", "-o", "out/o.exr"],
            "sweep": ["sweep", "w.toml", "--jobs", "2", "--out", "out/w.csv"]}[cmd]
    code, err = _interrupt(args, tmp_path, 4.0)
    assert code == 130, err[-2000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    assert err.strip().splitlines()[-1:] == ["dzsim: interrupted"], err[-2000:]
    left = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert left in ([], ["w.jsonl"]), left            # a sweep's journal keeps the points it finished


def test_cycle_level_sweep_csv_reads_with_the_standard_reader(tmp_path):
    from host.studies.sweep import CSV_CELL_LIMIT, per_pass_path
    (tmp_path / "s.toml").write_text(TINY)
    (tmp_path / "w.toml").write_text('scenes = ["s.toml"]\nfidelity = ["cycle"]\n')
    code, err, _ = run_inprocess(["sweep", "w.toml", "--jobs", "1", "--quiet"], tmp_path)
    assert code == 0, err
    with open(tmp_path / "w.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))          # the default field limit, 131,072 characters
    assert rows and "counters_per_pass" not in rows[0]
    assert all(len(v or "") <= CSV_CELL_LIMIT for r in rows for v in r.values())
    side = [json.loads(line) for line in per_pass_path(tmp_path / "w.csv").read_text().splitlines()]
    assert side[0]["key"] == rows[0]["key"] and len(side[0]["counters_per_pass"]) == int(rows[0]["passes"])
    assert json.loads(rows[0]["cycles_per_pass"]) == side[0]["cycles_per_pass"]


def test_a_per_pass_list_too_long_for_csv_goes_to_the_side_file(tmp_path):
    from host.studies.sweep import per_pass_path, write_csv
    long = json.dumps(list(range(40_000)))          # 228,890 characters
    rows = [{"key": "k1", "passes": 40_000, "cycles_per_pass": long, "counters_per_pass": "[]"}]
    out = tmp_path / "x.csv"
    write_csv(out, (), rows, per_pass_path(out))
    with open(out, newline="") as f:
        got = list(csv.DictReader(f))
    assert got[0]["cycles_per_pass"] == "" and got[0]["passes"] == "40000"
    side = json.loads(per_pass_path(out).read_text())
    assert side["cycles_per_pass"] == list(range(40_000))


def test_an_oversized_scene_is_refused_at_once(tmp_path):
    """Issue 18: a 40 MB scene of 1.5 M transfer rows is refused by its size, before it is parsed."""
    case = next(c for c in CASES if c.id == "scene_1_5M_transfer_rows")
    _make(case, tmp_path)
    code, err, seconds = run_inprocess(case.args, tmp_path)
    assert code == 2 and len(err.strip().splitlines()) == 1 and case.expect in err, err[-2000:]
    assert seconds < 0.5, seconds


def test_a_power_of_two_scale_renders_the_unscaled_picture(tmp_path):
    """The camera fits the box: scale = 2^200 (exact in float64, within MAX_COORDINATE) changes no pixel."""
    from host.render.output import read_exr
    from hostile_cases import BOX5
    (tmp_path / "a.toml").write_text(BOX5.format(extra=""))
    (tmp_path / "b.toml").write_text(BOX5.format(extra=f"scale = {2.0 ** 200!r}\n"))
    for name in ("a", "b"):
        code, err, _ = run_inprocess(["render", f"{name}.toml", "-o", f"{name}.exr", "--quiet"], tmp_path)
        assert code == 0, err
    a, b = read_exr(tmp_path / "a.exr"), read_exr(tmp_path / "b.exr")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert np.any(a["A"] > 0)


def test_two_thousand_small_grids_render_in_time(tmp_path):
    text = "".join(f'[[grids]]\nsynthetic = "warped_box"\ndims = [3, 3, 3]\ntranslate = [{2.0 * (i % 50)}, '
                   f'{2.0 * (i // 50)}, 0.0]\n' for i in range(2000)) + "[camera]\nwidth = 64\nheight = 64\n"
    (tmp_path / "g.toml").write_text(text)
    code, err, seconds = run_inprocess(["render", "g.toml", "-o", "g.exr", "--quiet"], tmp_path)
    assert code == 0, err
    assert seconds < 120, seconds


def test_stats_json_refuses_non_finite_numbers(tmp_path):
    from host.errors import DzsimError
    from host.render.output import OutputSet, write_json
    with pytest.raises(DzsimError, match=r"cycles_per_pass\[1\] = nan"):
        with OutputSet() as outs:
            write_json(outs.file(tmp_path / "s.json", ".json"), {"cycles_per_pass": [1.0, float("nan")]})
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- fuzz (hypothesis)

def _fuzz_settings():
    hypothesis = pytest.importorskip("hypothesis")
    return hypothesis.settings(max_examples=150, deadline=None, derandomize=True, database=None,
                               suppress_health_check=list(hypothesis.HealthCheck))


@pytest.mark.fuzz
def test_fuzz_hardware_values(tmp_path_factory):
    """Any value for any hardware key: a clean error, or a finite simulation within the time limit."""
    from hypothesis import given, strategies as st

    from hostile_cases import Case, _numeric_keys
    keys = sorted(_numeric_keys())
    values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70),
                       st.sampled_from(["true", '"x"', "[]", "{}"]))

    @_fuzz_settings()
    @given(key=st.sampled_from(keys), value=values)
    def run(key, value):
        raw = value if isinstance(value, str) else repr(value)
        case = Case(f"fuzz_{key}", "hardware values", ["simulate", "s.toml", "--stats", "out/s.json", "--quiet",
                                                        "--fidelity", "analytic", "--set", f"{key}={raw}"])
        _fuzz_one(case, tmp_path_factory.mktemp("fz"))
    run()


def _fuzz_one(case, d: Path) -> None:
    """Like run_case, but either outcome is allowed: a clean error or valid output."""
    root = d / "case"
    root.mkdir()
    _make(case, root)
    before = snapshot(root)
    code, err, seconds = run_inprocess(case.args, root)
    after = snapshot(root)
    assert "Traceback" not in err and seconds < TIMEOUT
    if code == 0:
        case.outputs = tuple(a for a in case.args if a.startswith("out/"))
        check_outputs(case, root, before, after)
    else:
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("dzsim: error:"), err[-2000:]
        assert after == before


@pytest.mark.fuzz
def test_fuzz_scene_values(tmp_path_factory):
    """Any TOML value for any scene key: a clean error or a valid image."""
    from hypothesis import given, strategies as st

    from hostile_cases import Case
    tables = {"camera": ["width", "height", "fov", "azimuth", "elevation", "projection"],
              "render": ["z_bits", "order", "thickness", "depth_margin", "subpixel_bits", "program"],
              "transfer": ["range", "points"], "grid": ["dims", "warp", "scalar"]}
    scalars = st.one_of(st.integers(-2**63, 2**63 - 1), st.floats(allow_nan=True, allow_infinity=True),
                        st.booleans(), st.text(max_size=8))
    values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=6), max_leaves=12)

    def toml(v):
        from host.studies.sweep import toml_value
        return toml_value(v)

    @_fuzz_settings()
    @given(table=st.sampled_from(sorted(tables)), data=st.data())
    def run(table, data):
        key = data.draw(st.sampled_from(tables[table]))
        value = data.draw(values)
        grid = '[grid]\nsynthetic = "warped_box"\ndims = [3, 3, 3]\n'
        body = {"grid": grid, "camera": "[camera]\nwidth = 16\nheight = 12\n"}
        lines = body.get(table, f"[{table}]\n").splitlines()
        lines = [ln for ln in lines if not ln.startswith(f"{key} =")] + [f"{key} = {toml(value)}"]
        body[table] = "\n".join(lines) + "\n"
        text = "".join(body.values())
        case = Case("fuzz_scene", "scene shapes", ["render", "x.toml", "-o", "out/o.exr", "--quiet"],
                    files={"x.toml": text})
        _fuzz_one(case, tmp_path_factory.mktemp("fz"))
    run()


# ---------------------------------------------------------------- OutputSet itself

def test_output_set_commits_all_or_nothing(tmp_path):
    from host.render.output import OutputSet
    (tmp_path / "a.json").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with OutputSet() as outs:
            outs.file(tmp_path / "a.json", ".json").write_text("new")
            outs.folder(tmp_path / "L", "--layers").joinpath("x").write_text("x")
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"] and (tmp_path / "a.json").read_text() == "old"
    with OutputSet() as outs:
        outs.file(tmp_path / "a.json", ".json").write_text("new")
        outs.folder(tmp_path / "L", "--layers").joinpath("x").write_text("x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["L", "a.json"] and (tmp_path / "a.json").read_text() == "new"


def test_output_set_replaces_a_folder_only_at_commit(tmp_path):
    from host.errors import DzsimError
    from host.render.output import OutputSet
    (tmp_path / "R").mkdir()
    (tmp_path / "R" / "old.md").write_text("old")
    with pytest.raises(DzsimError, match="not empty"):
        OutputSet().folder(tmp_path / "R")
    with pytest.raises(RuntimeError):
        with OutputSet() as outs:
            outs.folder(tmp_path / "R", replace=True).joinpath("new.md").write_text("new")
            raise RuntimeError
    assert [p.name for p in (tmp_path / "R").iterdir()] == ["old.md"]
    with OutputSet() as outs:
        outs.folder(tmp_path / "R", replace=True).joinpath("new.md").write_text("new")
    assert [p.name for p in (tmp_path / "R").iterdir()] == ["new.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R"]


def test_output_set_files_in_a_new_or_existing_folder(tmp_path):
    from host.render.output import OutputSet
    for folder in (tmp_path / "new", tmp_path):
        with OutputSet() as outs:
            for p in outs.files_in(folder, ("b.json", "b.md")):
                p.write_text(p.suffix)
        assert (folder / "b.json").read_text() == ".json" and (folder / "b.md").read_text() == ".md"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json", "b.md", "new"]
