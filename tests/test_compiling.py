"""Compiled code (issue 19, "the first command is fast"): the compile notice speaks only while numba compiles,
the stats split the wall time by stage, and the parallel kernels' serial and parallel variants agree."""
import io
import json
import re

import numba
import numpy as np

from host.cli import main
from host.compiling import compile_notice
from hwsim import kernels


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_compile_notice_speaks_only_while_numba_compiles():
    f = numba.njit(lambda x: x + 1)         # not cached: compiled in this process
    shown = _Terminal()
    with compile_notice(None, shown):
        f(1)
    text = shown.getvalue()
    assert text.startswith("\rdzsim: compiling kernels (once, then cached): ")
    assert re.search(r"\r\x1b\[Kdzsim: compiled 1 kernel in \d+ s "
                     r"\(once; later commands load them from the cache\)\n$", text)
    assert "<lambda>" in text
    again = _Terminal()
    with compile_notice(None, again):       # compiled already: nothing to say
        f(2)
    assert again.getvalue() == ""
    piped, quiet = io.StringIO(), _Terminal()
    with compile_notice(None, piped):       # not a terminal
        numba.njit(lambda x: x + 2)(1)
    with compile_notice(False, quiet):      # --quiet
        numba.njit(lambda x: x + 3)(1)
    assert piped.getvalue() == quiet.getvalue() == ""


def test_stats_split_the_wall_time_by_stage(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text('[grid]\nsynthetic = "warped_box"\ndims = [4, 4, 4]\n[camera]\nwidth = 24\nheight = 20\n')
    out = ["-o", str(tmp_path / "i.exr"), "--png", "--stats", str(tmp_path / "s.json")]
    assert main(["render", str(scene), *out]) == 0
    stats = json.loads((tmp_path / "s.json").read_text())
    stage = stats["stage_wall_seconds"]
    assert set(stage) == {"load", "prepare", "draw", "write"} and min(stage.values()) >= 0
    assert stage["write"] > 0 and stage["prepare"] <= stats["prepare_seconds"]
    assert stage["prepare"] + stage["draw"] <= stats["wall_seconds"] <= sum(stage.values())
    from host.render.run import run_scene
    from host.scene.scene import load_scene
    _, s = run_scene(load_scene(str(scene)))
    st = s["stage_wall_seconds"]
    assert st["write"] == 0.0 and abs(st["load"] + st["prepare"] + st["draw"] - s["wall_seconds"]) < 1e-9


def test_parallel_kernels_run_on_threads_only_for_enough_work(monkeypatch):
    small, big = np.zeros(10), np.zeros(kernels.PARALLEL_MIN)
    most = numba.config.NUMBA_NUM_THREADS
    try:
        numba.set_num_threads(1)
        assert not kernels.parallel_wanted((big, 3))
        numba.set_num_threads(most)
        assert kernels.parallel_wanted((small, big)) == (most > 1)
        assert not kernels.parallel_wanted((small, 3))
    finally:
        numba.set_num_threads(most)


def test_the_two_variants_agree_bit_for_bit():
    from host.render.camera import _rays
    rng = np.random.default_rng(5)
    eye, view, right, up = (rng.normal(size=3) for _ in range(4))
    out = []
    for variant in (_rays.serial, _rays.parallel):
        origin, direction = np.empty((17, 23, 3)), np.empty((17, 23, 3))
        variant(eye, view, right, up, 0.37, 1.3, True, origin, direction)
        out.append((origin.tobytes(), direction.tobytes()))
    assert out[0] == out[1]
    assert _rays.serial.py_func.__qualname__ == "_rays__serial"       # its own entries in numba's disk cache
