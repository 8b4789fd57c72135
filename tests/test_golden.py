"""Every scene's image, layer dumps and numeric stats equal tests/golden_outputs.json (tests/golden_outputs.py).

An intended change of outputs is recorded again by hand (`python tests/golden_outputs.py record
tests/golden_outputs.json`), with the reason in the commit message; this test never rewrites it.
"""
import json
from pathlib import Path

from conftest import require_data

import golden_outputs


def test_every_scene_output_is_unchanged():
    require_data("bluntfin/bluntfinxyz.bin")
    golden = json.loads((Path(__file__).parent / "golden_outputs.json").read_text())
    diffs = golden_outputs.compare(golden, golden_outputs.collect())
    assert not diffs, "\n".join(diffs)
