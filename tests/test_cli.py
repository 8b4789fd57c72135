"""The dzsim command line: outputs, and bad input as a one-line error with nothing written."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import box_nodes, require_data, write_plot3d

import host.cli
from host.cli import main
from host.render.output import read_exr


def _run(args, capsys):
    code = main([str(a) for a in args])
    err = capsys.readouterr().err.strip()
    return code, err


def _scene(tmp_path, grid_toml, extra=""):
    p = tmp_path / "scene.toml"
    p.write_text(grid_toml + "\n[camera]\nwidth = 24\nheight = 20\n" + extra)
    return p


def test_render_writes_exr_png_stats_and_layers(tmp_path, capsys):
    scene = _scene(tmp_path, '[grid]\nsynthetic = "warped_box"\ndims = [4, 4, 4]\n')
    out = tmp_path / "img.exr"
    code, err = _run(["render", scene, "-o", out, "--stats", tmp_path / "s.json", "--layers", tmp_path / "L",
                      "--png"], capsys)
    assert code == 0, err
    ch = read_exr(out)
    assert set("RGBA") <= set(ch) and ch["R"].dtype == np.float32 and ch["A"].shape == (20, 24)
    assert ch["A"].max() > 0
    stats = json.loads((tmp_path / "s.json").read_text())
    for key in ("passes", "faces", "fragments_per_pass", "writes_per_pass", "wall_seconds"):
        assert key in stats
    files = sorted(p.name for p in (tmp_path / "L").iterdir())
    assert files == [f"pass_{k:03d}.exr" for k in range(stats["passes"])]
    last = read_exr(tmp_path / "L" / files[-1])
    assert last["id"].dtype == np.uint32 and (last["id"] == 0).all() and (last["z"] == 1).all()
    first = read_exr(tmp_path / "L" / files[0])
    assert first["id"].max() > 0 and 0 <= first["z"].min() < 1
    assert (tmp_path / "img.png").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["L", "img.exr", "img.png", "s.json", "scene.toml"]


def test_default_scene_console_script(tmp_path):
    from pathlib import Path
    exe = shutil.which("dzsim", path=str(Path(sys.executable).parent)) or shutil.which("dzsim")
    if exe is None:
        pytest.skip("dzsim console script not installed beside this Python")
    r = subprocess.run([exe, "render", "-o", tmp_path / "d.exr", "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "d.exr").exists()


BAD_GRIDS = {
    "unknown_key": ('[grid]\nsynthetic = "warped_box"\n[camera]\nwidht = 3\n', "unknown key 'widht'"),
    "unknown_table": ('[grid]\nsynthetic = "warped_box"\n[rendr]\n', "unknown key 'rendr'"),
    "wrong_type": ('[grid]\nsynthetic = "warped_box"\n[render]\nz_bits = "24"\n', "z_bits"),
    "out_of_range": ('[grid]\nsynthetic = "warped_box"\n[render]\nsubpixel_bits = 40\n', "subpixel_bits"),
    "missing_file": ('[grid]\nfile = "nope.bin"\n', "nope.bin"),
    "missing_q": ('[grid]\nfile = "GRID"\nq = "nope_q.bin"\n', "nope_q.bin"),
    "bad_scalar": ('[grid]\nsynthetic = "warped_box"\nscalar = "entropy"\n', "entropy"),
    "bad_generator": ('[grid]\nsynthetic = "teapot"\n', "teapot"),
    "not_toml": ('[grid\n', "not valid TOML"),
    "bad_program": ('[grid]\nsynthetic = "warped_box"\n[render]\nprogram = "mine.mc"\n', "mine.mc"),
    "bad_hw": ('[grid]\nsynthetic = "warped_box"\n[hardware]\nconfig = "cray"\n', "cray"),
}


def _assert_clean_failure(code, err, tmp_path, expect):
    assert code == 2
    assert "\n" not in err and err.startswith("dzsim: error:"), err
    assert expect in err, err
    assert "Traceback" not in err
    leftovers = [p.name for p in tmp_path.iterdir() if p.suffix in (".exr", ".json", ".png") or p.name.startswith(".")]
    assert leftovers == [], leftovers


@pytest.mark.parametrize("case", sorted(BAD_GRIDS))
def test_bad_scene_is_one_line_and_writes_nothing(case, tmp_path, capsys):
    text, expect = BAD_GRIDS[case]
    grid = tmp_path / "g.bin"
    write_plot3d(grid, box_nodes((3, 3, 3)), (3, 3, 3))
    p = tmp_path / "scene.toml"
    p.write_text(text.replace("GRID", str(grid)))
    code, err = _run(["render", p, "-o", tmp_path / "o.exr", "--stats", tmp_path / "s.json", "--png"], capsys)
    _assert_clean_failure(code, err, tmp_path, expect)


def _badwrite_plot3d(kind, path):
    dims = (4, 3, 3)
    xyz = box_nodes(dims)
    if kind == "nan":
        xyz[5, 1] = np.nan
    if kind == "inf":
        xyz[7, 2] = np.inf
    if kind == "inverted":
        xyz[1, 0], xyz[2, 0] = 2.0, 1.0          # swap two i-planes' x at one node row: a folded cell
        xyz[1 + 4, 0], xyz[2 + 4, 0] = 2.0, 1.0
        xyz[1 + 12, 0], xyz[2 + 12, 0] = 2.0, 1.0
        xyz[1 + 16, 0], xyz[2 + 16, 0] = 2.0, 1.0
    if kind == "zero":
        dims = (4, 0, 3)
        xyz = xyz[:0]
    if kind == "flat":
        dims = (4, 1, 3)
        xyz = box_nodes(dims)
    write_plot3d(path, xyz, dims)
    if kind == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[:-10])
    if kind == "extra_byte":
        path.write_bytes(path.read_bytes() + b"\x01")


@pytest.mark.parametrize("kind,expect", [("nan", "non-finite coordinate"), ("inf", "non-finite coordinate"),
                                         ("inverted", "inverted"), ("zero", "g.bin"), ("flat", "g.bin"),
                                         ("truncated", "bytes"), ("extra_byte", "bytes")])
def test_bad_plot3d_is_one_line_and_writes_nothing(kind, expect, tmp_path, capsys):
    grid = tmp_path / "g.bin"
    _badwrite_plot3d(kind, grid)
    p = tmp_path / "scene.toml"
    p.write_text(f'[grid]\nfile = "{grid.name}"\nscalar = "x"\n[camera]\nwidth = 16\nheight = 16\n')
    code, err = _run(["render", p, "-o", tmp_path / "o.exr", "--stats", tmp_path / "s.json"], capsys)
    _assert_clean_failure(code, err, tmp_path, expect)


def test_truncated_real_data_set(tmp_path, capsys):
    src = require_data("bluntfin/bluntfinxyz.bin")
    cut = tmp_path / "cut.bin"
    cut.write_bytes(src.read_bytes()[:400000])
    p = tmp_path / "scene.toml"
    p.write_text(f'[grid]\nfile = "{cut}"\nscalar = "x"\n')
    code, err = _run(["render", p, "-o", tmp_path / "o.exr"], capsys)
    _assert_clean_failure(code, err, tmp_path, "cut.bin")


def test_missing_scene_and_bad_output_paths(tmp_path, capsys):
    code, err = _run(["render", tmp_path / "none.toml", "-o", tmp_path / "o.exr"], capsys)
    _assert_clean_failure(code, err, tmp_path, "none.toml")
    code, err = _run(["render", "-o", tmp_path / "no_dir" / "o.exr"], capsys)
    _assert_clean_failure(code, err, tmp_path, "does not exist")
    code, err = _run(["render", "-o", tmp_path / "o.png"], capsys)
    _assert_clean_failure(code, err, tmp_path, ".exr")


def test_id_overflow_is_an_error(tmp_path, capsys):
    scene = _scene(tmp_path, '[grid]\nsynthetic = "warped_box"\ndims = [8, 8, 8]\n')
    code, err = _run(["render", scene, "-o", tmp_path / "o.exr", "--set", "memory.id_bits=8"], capsys)
    _assert_clean_failure(code, err, tmp_path, "8-bit id buffer")


def test_module_entry_point_runs(tmp_path):
    r = subprocess.run([sys.executable, "-m", "host.cli", "render", "/nonexistent.toml", "-o", tmp_path / "x.exr"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "nonexistent.toml" in r.stderr


def test_outputs_get_the_usual_permissions(tmp_path, capsys):
    scene = _scene(tmp_path, '[grid]\nsynthetic = "warped_box"\ndims = [3, 3, 3]\n')
    assert main(["render", str(scene), "-o", str(tmp_path / "a.exr"), "--quiet"]) == 0
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "a.exr").stat().st_mode & 0o777 == 0o666 & ~umask


def _raise_inside_a_kernel_call(args):
    """What CPython raises when Ctrl-C arrives while a compiled kernel's dispatcher runs."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as e:
        raise SystemError("CPUDispatcher(<function f>) returned a result with an exception set") from e


def _compile_interrupted(args):
    """Ctrl-C while numba compiles: its code generator, interrupted, raises an error of its own."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    except KeyboardInterrupt:
        raise RuntimeError("no compiled object yet for <Library 'sorted_corners__serial'>") from None


@pytest.mark.parametrize("command", [_raise_inside_a_kernel_call, _compile_interrupted])
def test_ctrl_c_inside_a_kernel_call_or_compile_is_an_interrupt(command, monkeypatch, capsys):
    monkeypatch.setattr(host.cli, "_render", command)
    assert main(["render", "-o", "x.exr"]) == 130
    assert capsys.readouterr().err.strip().splitlines() == ["dzsim: interrupted"]
    monkeypatch.setattr(host.cli, "_render", lambda args: 0)        # the next command starts afresh
    assert main(["render", "-o", "x.exr"]) == 0


@pytest.mark.parametrize("error", [SystemError("something else"), RuntimeError("a bug")])
def test_an_error_without_ctrl_c_is_not_an_interrupt(error, monkeypatch):
    def fail(args):
        raise error
    monkeypatch.setattr(host.cli, "_render", fail)
    with pytest.raises(type(error)):
        main(["render", "-o", "x.exr"])
