"""`dzsim bench` writes its table and data: the fastest of the repeats, the median beside it, one thread
against all cores, the cycle level's passes one after another and in parallel (threads, Dask) against
the functional level that rasterizes every pass, and the VTK peer when the extra is installed."""
import json
import sys

import pytest
from conftest import require_data

from host.cli import main


def test_bench_writes_best_and_median_of_its_repeats(tmp_path, capsys):
    require_data("bluntfin/bluntfinxyz.bin")
    out = tmp_path / "bench"
    assert main(["bench", "--sizes", "24", "--fidelity", "cycle", "--repeat", "2", "--out", str(out)]) == 0
    data = json.loads((out / "bench.json").read_text())
    cores = data["machine"]["cores_used"]
    rows = {(r["fidelity"], r["threads"]): r for r in data["rows"]}
    want = {("exact", cores), ("functional", cores), ("functional-raster", cores), ("cycle", cores),
            ("exact", 1), ("functional", 1), ("cycle", 1)}
    try:
        import distributed  # noqa: F401
        want.add(("cycle-dask", cores))
    except ImportError:
        pass
    assert set(rows) == want
    assert data["machine"]["threading_layer"] in ("tbb", "omp", "workqueue")
    cyc = rows["cycle", cores]
    assert len(cyc["unit_seconds_all"]) == 2 and cyc["unit_seconds"] == min(cyc["unit_seconds_all"])
    assert cyc["fragments_per_second"] >= cyc["fragments_per_second_median"] > 0
    assert cyc["fragments"] == rows["functional", cores]["fragments"] == rows["exact", 1]["fragments"] > 0
    assert cyc["wall_ratio_to_functional"] == cyc["unit_seconds"] / rows["functional", cores]["unit_seconds"]
    raster = rows["functional-raster", cores]["unit_seconds"]
    for key in [k for k in rows if k[0].startswith("cycle")]:       # sequential, threads, Dask: the same work
        r = rows[key]
        assert r["fragments"] == cyc["fragments"] and r["passes"] == cyc["passes"]
        assert r["timing"]["cycles"] == rows["cycle", 1]["timing"]["cycles"] > 0
        assert r["wall_ratio_to_functional_raster"] == r["unit_seconds"] / raster
    assert rows["cycle", 1]["pool"] == "sequential" and "pass_fragments_per_second" in rows["cycle", 1]
    if cores > 1:
        assert rows["cycle", cores]["pool"] == "threads" and rows["cycle", cores]["workers"] == cores
        assert rows["cycle", cores]["speedup_over_one_thread"] == rows["cycle", 1]["unit_seconds"] / cyc["unit_seconds"]
    func = rows["functional", 1]
    assert func["pass_fragments_per_second"] >= func["fragments_per_second"] > 0
    if cores > 1:
        assert rows["exact", cores]["speedup_over_one_thread"] == rows["exact", 1]["unit_seconds"] / rows[
            "exact", cores]["unit_seconds"]
    assert rows["exact", 1]["passes"] == func["passes"]
    commands = {c["command"]: c for c in data["commands"]}
    assert set(commands) == {"dzsim render", "dzsim render --fidelity functional", "dzsim simulate"}
    for c in commands.values():         # each run in a new process, beside the same work in this one
        assert len(c["seconds_all"]) == 2 and c["seconds"] == min(c["seconds_all"]) > c["kernel_seconds"] > 0
        assert set(c["stage_wall_seconds"]) == {"load", "prepare", "draw", "write"}
        assert c["stage_wall_seconds"]["load"] > 0
    sim = commands["dzsim simulate"]
    assert sim["kernel_seconds"] == cyc["unit_seconds"] and commands["dzsim render"]["kernel_seconds"] == rows[
        "exact", cores]["unit_seconds"]
    assert sim["ratio_to_functional_render_median"] == sim["seconds_median"] / commands[
        "dzsim render --fidelity functional"]["seconds_median"]
    text = (out / "bench.md").read_text()
    assert "| 24x24 | cycle |" in text and "| 24x24 | exact | 1 |" in text and "| 24x24 | `dzsim simulate` |" in text
    assert "median of 2" in capsys.readouterr().out


def test_bench_rejects_a_bad_repeat(tmp_path, capsys):
    assert main(["bench", "--repeat", "0", "--out", str(tmp_path / "b")]) != 0
    assert "--repeat 0" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_peer_vtk_without_vtk_is_a_one_line_error_naming_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "vtk", None)           # import vtk raises ImportError
    assert main(["bench", "--sizes", "16", "--repeat", "1", "--peer", "vtk", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "dzsim[peers]" in err
    assert not (tmp_path / "b").exists()


def test_peer_vtk_renders_the_same_picture(tmp_path, capsys):
    pytest.importorskip("vtk", reason="the optional extra .[peers] (vtk) is not installed")
    require_data("bluntfin/bluntfinxyz.bin")
    out = tmp_path / "bench"
    try:
        code = main(["bench", "--sizes", "32", "--repeat", "2", "--peer", "vtk", "--out", str(out)])
    except Exception as e:          # noqa: BLE001 - no EGL / OpenGL on this machine
        pytest.skip(f"VTK cannot render offscreen here: {e}")
    assert code == 0
    data = json.loads((out / "bench.json").read_text())
    (v,) = data["peers"]
    assert v["tetrahedra"] > 100_000 and v["warm_seconds"] > 0 and v["first_seconds"] > 0
    assert v["ratio_dzsim_to_vtk_warm"] == v["dzsim_exact_seconds"] / v["warm_seconds"]
    assert v["ratio_dzsim_to_vtk_warm_median"] == v["dzsim_exact_seconds_median"] / v["warm_seconds_median"]
    assert len(v["warm_seconds_all"]) == len(v["dzsim_exact_seconds_all"]) == 2     # alternated, one each a round
    assert v["ratio_per_round"] == [d / w for d, w in zip(v["dzsim_exact_seconds_all"], v["warm_seconds_all"])]
    assert v["ratio_per_round_median"] == pytest.approx(sum(v["ratio_per_round"]) / 2, rel=1e-12)
    assert v["ratio_warm_to_vtk_warm"] == v["dzsim_warm_seconds"] / v["warm_seconds"]
    assert v["ratio_warm_to_vtk_warm_median"] == v["dzsim_warm_seconds_median"] / v["warm_seconds_median"]
    assert len(v["dzsim_warm_seconds_all"]) == 2
    assert v["ratio_warm_per_round"] == [d / w for d, w in zip(v["dzsim_warm_seconds_all"], v["warm_seconds_all"])]
    assert v["psnr_db_against_dzsim"] >= 25.0          # the same picture (VTK integrates differently)
    assert "VTK peer" in (out / "bench.md").read_text() and "x VTK warm" in capsys.readouterr().out
