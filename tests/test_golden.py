"""Every scene's image, layer dumps and numeric stats equal tests/golden_outputs.json (tests/golden_outputs.py).

An intended change of outputs is recorded again by hand (`python tests/golden_outputs.py record
tests/golden_outputs.json`), with the reason in the commit message; this test never rewrites it.
"""
import copy
import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import require_data

import golden_outputs

HERE = Path(__file__).parent


def _recorded() -> tuple[dict, dict]:
    return (json.loads((HERE / "golden_outputs.json").read_text()),
            json.loads((HERE / "golden_numbers.json").read_text()))


def test_every_scene_output_is_unchanged():
    require_data("bluntfin/bluntfinxyz.bin")
    golden, numbers = _recorded()
    now, now_numbers = golden_outputs.collect()
    diffs = golden_outputs.compare(golden, now, numbers, now_numbers)
    assert not diffs, "\n".join(diffs)


def test_recorded_numbers_are_the_hashed_ones():
    golden, numbers = _recorded()
    assert set(numbers) == {k for k, v in golden.items() if "error" not in v}
    for key, value in numbers.items():
        assert golden_outputs.stats_hash(value) == golden[key]["stats"], key


def test_one_changed_counter_fails_the_check_and_is_named():
    golden, numbers = _recorded()
    now_numbers = copy.deepcopy(numbers)
    now_numbers["bluntfin/cycle"]["counters"]["zunit.fragments"] += 1
    now = copy.deepcopy(golden)
    now["bluntfin/cycle"]["stats"] = golden_outputs.stats_hash(now_numbers["bluntfin/cycle"])
    diffs = golden_outputs.compare(golden, now, numbers, now_numbers)
    assert len(diffs) == 1 and diffs[0].startswith("bluntfin/cycle:")
    was = numbers["bluntfin/cycle"]["counters"]["zunit.fragments"]
    assert f"counters.zunit.fragments: recorded {was}, now {was + 1}" in diffs[0]
    assert golden_outputs.compare(golden, copy.deepcopy(golden), numbers, numbers) == []


_CAMERA_FIGURES = """
import hashlib, json, sys
from host.render.driver import prepare, resolve_config
from host.scene.scene import load_scene
scene = load_scene(sys.argv[1])
p = prepare(scene, resolve_config(scene))
c = p.camera
print(json.dumps([c.radius, c.hither, c.yon, p.diagonal, hashlib.sha256(p.triangles.tobytes()).hexdigest()]))
"""


def test_camera_and_triangles_do_not_depend_on_the_blas_kernel():
    """OpenBLAS picks a kernel per processor (or by OPENBLAS_CORETYPE); the stats' hither and yon and the
    projected triangles must not move with it (golden_outputs.py's docstring)."""
    scene = str(HERE.parent / "scenes" / "uses_transparency.toml")
    figures = []
    for coretype in ("Prescott", None):
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
        if coretype:
            env["OPENBLAS_CORETYPE"] = coretype
        out = subprocess.run([sys.executable, "-c", _CAMERA_FIGURES, scene], env=env, cwd=HERE.parent,
                             capture_output=True, text=True, check=True)
        figures.append(json.loads(out.stdout))
    assert figures[0] == figures[1]
