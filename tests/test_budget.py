"""The memory budget (host/budget.py, issue 19 item 1): sizes, the knob, the message, and the estimate
against a measured peak."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from host import budget
from host.errors import DzsimError

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("text, expected", [("8G", 8 << 30), ("512M", 512 << 20), ("1.5G", 3 << 29),
                                            ("1000000", 1_000_000), ("64k", 64 << 10), ("2GiB", 2 << 30),
                                            (" 3 MB ", 3 << 20), ("1T", 1 << 40)])
def test_sizes(text, expected):
    assert budget.parse_size(text) == expected


@pytest.mark.parametrize("text", ["", "x", "0", "-1G", "1e9", "8Q", "nan", "0.5", "99999999T"])
def test_bad_sizes_are_one_line_errors(text):
    with pytest.raises(DzsimError, match=r"^--memory-limit = .*expected a memory size") as e:
        budget.parse_size(text, "--memory-limit")
    assert "\n" not in str(e.value)


def test_the_flag_sets_the_budget_for_one_command_only(monkeypatch):
    monkeypatch.setenv(budget.ENV, "3G")
    with budget.memory_limit("1G"):
        assert budget.budget() == (1 << 30, budget.ENV)
    assert os.environ[budget.ENV] == "3G"
    monkeypatch.delenv(budget.ENV)
    with budget.memory_limit("1G"):
        pass
    assert budget.ENV not in os.environ
    limit, source = budget.budget()
    assert 0 < limit and source != budget.ENV


def test_the_message_names_the_estimate_the_budget_and_the_knob(monkeypatch):
    monkeypatch.setenv(budget.ENV, "8G")
    budget.check("s.toml", "1,000 nodes", 8 << 30)
    with pytest.raises(DzsimError) as e:
        budget.check("s.toml: grid.bin", "4,096,000 nodes", 9.8 * (1 << 30))
    assert str(e.value) == ("s.toml: grid.bin: 4,096,000 nodes need about 9.8 GiB, over the memory budget of "
                            "8.0 GiB (--memory-limit / DZSIM_MEMORY_LIMIT)")
    monkeypatch.delenv(budget.ENV)
    with pytest.raises(DzsimError, match=r"over the memory budget of .*; set --memory-limit / DZSIM_MEMORY_LIMIT\)"):
        budget.check("s.toml", "everything", 1 << 61)


def _peak_mib(scene: Path) -> float:
    """Peak RSS (MiB) of `dzsim render scene` in a fresh process: its VmHWM (ru_maxrss would keep the forking
    process's size across exec)."""
    code = ("import sys; from host.cli import main; rc = main(sys.argv[1:]); "
            "print([int(l.split()[1]) / 1024 for l in open('/proc/self/status') if l.startswith('VmHWM:')][0]); "
            "sys.exit(rc)")
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", code, "render", str(scene), "-o", str(scene.with_suffix(".exr")),
                        "--quiet"], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return float(r.stdout.split()[-1])


def test_the_grid_estimate_bounds_the_measured_peak(tmp_path):
    """A 48^3 warped grid's peak above a 3^3 grid's is within the per-face-id estimate (and not far below it),
    measured with the numba cache warm (a first run compiles what is missing; compiling peaks higher)."""
    scene = '[grid]\nsynthetic = "warped_box"\ndims = [{n}, {n}, {n}]\n[camera]\nwidth = 32\nheight = 32\n'
    (tmp_path / "small.toml").write_text(scene.format(n=3))
    (tmp_path / "big.toml").write_text(scene.format(n=48))
    _peak_mib(tmp_path / "small.toml")
    grown = (_peak_mib(tmp_path / "big.toml") - _peak_mib(tmp_path / "small.toml")) * (1 << 20)
    estimate = 3 * 48 ** 3 * budget.BYTES_PER_FACE_ID
    assert 0.6 * estimate < grown <= estimate, (grown / (3 * 48 ** 3), budget.BYTES_PER_FACE_ID)
