"""`dzsim report` section 4 (speed against accuracy) carries the exact fast path and the cycle level, its
passes in parallel and one after another, at each z_bits, with their wall times: the same images as the
analytic level's point at that setting (margin 0, z-buffer thickness)."""
import csv

from conftest import require_data

from host.cli import main


def test_accuracy_section_has_the_exact_path_and_the_parallel_cycle_level(tmp_path):
    require_data("bluntfin/bluntfinxyz.bin")
    assert main(["report", "--quick", "--sections", "4", "--size", "24", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader((tmp_path / "report" / "accuracy.csv").open()))
    levels = ("exact", "cycle, passes in parallel", "cycle, one pass after another")
    for bits in ("16", "24", "32", "float"):
        at = {r["level"]: r for r in rows if r["z_bits"] == bits and r["depth_margin"] == "0.0"
              and r["thickness"] == "zbuffer"}
        assert set(levels) < set(at), bits
        assert len({at[k]["psnr_db"] for k in levels + ("analytic",)}) == 1, bits     # one image, four ways
        assert len({at[k]["passes"] for k in levels + ("analytic",)}) == 1
        assert all(float(at[k]["wall_seconds"]) > 0 for k in levels)
        sim = {at[k]["simulated_seconds"] for k in levels[1:]}
        assert len(sim) == 1 and float(sim.pop()) > 0                 # the two cycle runs: the same cycles
    text = (tmp_path / "report" / "report.md").read_text()
    assert "cycle, passes in parallel wall s" in text and (tmp_path / "report" / "accuracy.png").is_file()
