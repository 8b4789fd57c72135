"""Golden outputs: SHA-256 of every image, layer dump and the numeric stats of every scene in scenes/.

Each scene (and the built-in default scene) is rendered at 64x64 at the functional, analytic and
cycle levels.  For every run the file records the SHA-256 of the EXR image, of each layer dump
(functional level), and of the stats with wall-clock times removed (cycles, every counter, passes,
fragments, compositing counters).  A structure change must leave every entry unchanged:

    python tests/golden_outputs.py record tests/golden_outputs.json     # on the commit before
    python tests/golden_outputs.py check tests/golden_outputs.json      # on the change

`check` prints each differing entry and exits 1; it never rewrites the file.  An intended change
of outputs is recorded again by hand, with the reason in the commit message.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SIZE = 64
LEVELS = ("functional", "analytic", "cycle")
WALL_KEYS = {"wall_seconds", "prepare_seconds", "unit_seconds", "seconds"}


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _numeric(stats):
    """The stats' numbers (cycles, counters, passes, fragments, compositing counters, ...) without
    wall-clock times; strings (paths, names) are left out, so the hash does not depend on where the
    repository and the data sets are."""
    if isinstance(stats, dict):
        out = {k: _numeric(v) for k, v in sorted(stats.items())
               if k not in WALL_KEYS and not k.endswith("_wall_seconds")}
        return {k: v for k, v in out.items() if v is not None}
    if isinstance(stats, (list, tuple)):
        return [_numeric(v) for v in stats]
    if isinstance(stats, (bool, int, float)):
        return stats
    return None


def _scenes() -> list[tuple[str, str | None]]:
    return [("default", None)] + [(p.stem, str(p)) for p in sorted((ROOT / "scenes").glob("*.toml"))]


def _run(name: str, path: str | None, level: str, tmp: Path) -> dict:
    from host.render import output
    from host.render.run import run_scene
    from host.scene.scene import load_scene
    scene = load_scene(path)
    scene = dataclasses.replace(scene, camera={**scene.camera, "width": SIZE, "height": SIZE})
    layers = tmp / f"{name}_{level}_layers" if level == "functional" else None
    if layers is not None:
        layers.mkdir()
    image, stats = run_scene(scene, fidelity=level, layers_dir=layers, progress=False, timed=level != "functional")
    exr = tmp / f"{name}_{level}.exr"
    output.write_image(exr, image)
    entry = {"image": _sha(exr),
             "stats": hashlib.sha256(json.dumps(_numeric(stats), sort_keys=True).encode()).hexdigest()}
    if layers is not None:
        entry["layers"] = {p.name: _sha(p) for p in sorted(layers.glob("*.exr"))}
    return entry


def collect() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for name, path in _scenes():
            for level in LEVELS:
                key = f"{name}/{level}"
                try:
                    out[key] = _run(name, path, level, Path(d))
                except Exception as e:      # a level a scene does not support is recorded as its error
                    out[key] = {"error": f"{type(e).__name__}: {e}"}
                print(f"golden: {key}", file=sys.stderr)
    return out


def compare(golden: dict, now: dict) -> list[str]:
    diffs = []
    for key in sorted(set(golden) | set(now)):
        g, n = golden.get(key), now.get(key)
        if g != n:
            diffs.append(f"{key}: recorded {json.dumps(g)[:200]} now {json.dumps(n)[:200]}")
    return diffs


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mode", choices=("record", "check"))
    p.add_argument("file")
    a = p.parse_args(argv)
    now = collect()
    if a.mode == "record":
        Path(a.file).write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"golden: recorded {len(now)} runs in {a.file}", file=sys.stderr)
        return 0
    diffs = compare(json.loads(Path(a.file).read_text()), now)
    for d in diffs:
        print(f"golden: DIFFERS {d}")
    print(f"golden: {len(now) - len(diffs)} of {len(now)} runs unchanged", file=sys.stderr)
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
