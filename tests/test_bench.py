"""`dzsim bench` writes its table and data: the fastest of the repeats, the median beside it."""
import json

from conftest import require_data

from host.cli import main


def test_bench_writes_best_and_median_of_its_repeats(tmp_path, capsys):
    require_data("bluntfin/bluntfinxyz.bin")
    out = tmp_path / "bench"
    assert main(["bench", "--sizes", "24", "--fidelity", "cycle", "--repeat", "2", "--out", str(out)]) == 0
    data = json.loads((out / "bench.json").read_text())
    rows = {r["fidelity"]: r for r in data["rows"]}
    assert set(rows) == {"functional", "functional-raster", "cycle"}
    cyc = rows["cycle"]
    assert len(cyc["unit_seconds_all"]) == 2 and cyc["unit_seconds"] == min(cyc["unit_seconds_all"])
    assert cyc["fragments_per_second"] >= cyc["fragments_per_second_median"] > 0
    assert cyc["fragments"] == rows["functional"]["fragments"] > 0
    assert cyc["wall_ratio_to_functional"] == cyc["unit_seconds"] / rows["functional"]["unit_seconds"]
    assert "| 24x24 | cycle |" in (out / "bench.md").read_text()
    assert "median of 2" in capsys.readouterr().out


def test_bench_rejects_a_bad_repeat(tmp_path, capsys):
    assert main(["bench", "--repeat", "0", "--out", str(tmp_path / "b")]) != 0
    assert "--repeat 0" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()
