"""Golden outputs: SHA-256 of every image, layer dump and the numeric stats of every scene in scenes/.

Each scene (and the built-in default scene) is rendered at 64x64 at the functional, analytic and
cycle levels.  For every run the file records the SHA-256 of the EXR image, of each layer dump
(functional level), and of the stats with wall-clock times removed (cycles, every counter, passes,
fragments, compositing counters).  Beside the hashes, `golden_numbers.json` keeps those numbers
themselves, so that a differing stats hash is shown as the keys and values that differ.  A
structure change must leave every entry unchanged:

    python tests/golden_outputs.py record tests/golden_outputs.json     # on the commit before
    python tests/golden_outputs.py check tests/golden_outputs.json      # on the change

`check` prints each differing entry, and each differing number, and exits 1; it never rewrites the
files.  An intended change of outputs is recorded again by hand, with the reason in the commit message.

Every hashed number is bit-exact on every machine: none depends on the platform.  The geometry and
camera take no BLAS call (`host.geometry.grid.dot3`, `norm3`), because OpenBLAS picks its kernel per
processor (and by OPENBLAS_CORETYPE, which some machines set) and the kernels round differently;
tests/test_golden.py prepares one scene under two OpenBLAS kernels and compares its camera and
projected triangles.  Wall-clock times are the only platform-dependent figures in the stats, and they
are left out of the hash (`WALL_KEYS`, and any key ending in `_wall_seconds`).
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
    numbers = _numeric(stats)
    entry = {"image": _sha(exr), "stats": stats_hash(numbers)}
    if layers is not None:
        entry["layers"] = {p.name: _sha(p) for p in sorted(layers.glob("*.exr"))}
    return entry, numbers


def stats_hash(numbers: dict) -> str:
    """The SHA-256 of a run's numeric stats (`_numeric`), as recorded in golden_outputs.json."""
    return hashlib.sha256(json.dumps(numbers, sort_keys=True).encode()).hexdigest()


def flatten(numbers, prefix: str = "") -> dict:
    """Nested numeric stats as {"counters_per_pass[3].zunit.fragments": value, ...}."""
    if isinstance(numbers, dict):
        items = ((f"{prefix}.{k}" if prefix else str(k), v) for k, v in numbers.items())
    elif isinstance(numbers, list):
        items = ((f"{prefix}[{i}]", v) for i, v in enumerate(numbers))
    else:
        return {prefix: numbers}
    out = {}
    for key, value in items:
        out.update(flatten(value, key))
    return out


def collect() -> tuple[dict, dict]:
    """(hashes, numbers) of every run, keyed "scene/level"."""
    hashes, numbers = {}, {}
    with tempfile.TemporaryDirectory() as d:
        for name, path in _scenes():
            for level in LEVELS:
                key = f"{name}/{level}"
                try:
                    hashes[key], numbers[key] = _run(name, path, level, Path(d))
                except Exception as e:      # noqa: BLE001 - a level a scene does not support is recorded as its error
                    hashes[key] = {"error": f"{type(e).__name__}: {e}"}
                print(f"golden: {key}", file=sys.stderr)
    return hashes, numbers


MAX_NUMBER_LINES = 12       # differing numbers shown per run


def number_diffs(recorded: dict | None, now: dict | None) -> list[str]:
    """The keys whose values differ between two runs' numeric stats, as "key: recorded A, now B" lines."""
    if recorded is None or now is None:
        return []
    a, b = flatten(recorded), flatten(now)
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k, "absent") != b.get(k, "absent")]
    lines = [f"  {k}: recorded {a.get(k, 'absent')}, now {b.get(k, 'absent')}" for k in keys[:MAX_NUMBER_LINES]]
    if len(keys) > MAX_NUMBER_LINES:
        lines.append(f"  ... {len(keys) - MAX_NUMBER_LINES} more numbers differ")
    return lines


def compare(golden: dict, now: dict, golden_numbers: dict | None = None, now_numbers: dict | None = None) -> list[str]:
    """One text per differing run: its recorded and current hashes, then (when both runs' numbers are at
    hand) the numbers that differ."""
    golden_numbers, now_numbers = golden_numbers or {}, now_numbers or {}
    diffs = []
    for key in sorted(set(golden) | set(now)):
        g, n = golden.get(key), now.get(key)
        if g != n:
            text = f"{key}: recorded {json.dumps(g)[:200]} now {json.dumps(n)[:200]}"
            if (g or {}).get("stats") != (n or {}).get("stats"):
                text = "\n".join([text, *number_diffs(golden_numbers.get(key), now_numbers.get(key))])
            diffs.append(text)
    return diffs


def numbers_path(hashes_file) -> Path:
    """golden_numbers.json beside the hashes file."""
    return Path(hashes_file).with_name("golden_numbers.json")


def write_numbers(path: Path, numbers: dict) -> None:
    """One run per line: compact, and a re-recording's diff shows which runs changed."""
    lines = [f"{json.dumps(k)}: {json.dumps(numbers[k], sort_keys=True, separators=(',', ':'))}"
             for k in sorted(numbers)]
    path.write_text("{\n" + ",\n".join(lines) + "\n}\n")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mode", choices=("record", "check"))
    p.add_argument("file")
    a = p.parse_args(argv)
    now, now_numbers = collect()
    if a.mode == "record":
        Path(a.file).write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        write_numbers(numbers_path(a.file), now_numbers)
        print(f"golden: recorded {len(now)} runs in {a.file} and {numbers_path(a.file)}", file=sys.stderr)
        return 0
    numbers_file = numbers_path(a.file)
    golden_numbers = json.loads(numbers_file.read_text()) if numbers_file.exists() else {}
    diffs = compare(json.loads(Path(a.file).read_text()), now, golden_numbers, now_numbers)
    for d in diffs:
        print(f"golden: DIFFERS {d}")
    print(f"golden: {len(now) - len(diffs)} of {len(now)} runs unchanged", file=sys.stderr)
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
