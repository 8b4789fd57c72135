"""`dzsim sweep`: run a grid of render/simulate points in parallel into one tidy CSV (docs/sweeps.md:
the sweep file, the knobs, the CSV's columns, resuming and where the points run).

`load_sweep` checks every point before anything runs: the scene with the point's knobs applied
is written by the small TOML writer below and re-parsed by `host.scene.scene.parse_scene`.
`run_sweep` writes the CSV and its side file through one `OutputSet`, journals each point once it
and its reference are done (references are submitted first), and holds an advisory lock (flock)
on the journal.  Local workers ignore SIGINT; on Ctrl-C the sweep process stops them.
"""
from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from host.errors import DzsimError, is_interrupt
from host.errors import one_line as _one_line
from host.render.output import OutputSet
from host.render.passes import MAX_JOBS, connect_cluster
from host.scene.scene import CAMERA_DEFAULTS, DEFAULT_SCENE, RENDER_DEFAULTS, parse_scene
from hwsim.config import flatten
from microcode.textfile import parse_toml, read_text

try:                                   # the unit's own list, so new levels (layers, ...) are knobs too
    from hwsim.unit import FIDELITIES
except ImportError:                    # pragma: no cover
    FIDELITIES = ("functional", "analytic", "cycle")
TOP_KEYS = ("name", "scenes", "fidelity", "hardware", "vary", "points")
REFERENCE_RENDER = {"z_bits": "float", "thickness": "exact", "depth_margin": 0.0}
# Stats that change from run to run; tests compare rows without them.
TIMING_COLUMNS = ("wall_seconds", "prepare_seconds", "stage_wall_seconds.load", "stage_wall_seconds.prepare",
                  "stage_wall_seconds.draw", "stage_wall_seconds.write")
FIRST_STATS = ("passes", "faces", "triangles", "fragments_total", "writes_total", "wall_seconds",
               "cycles", "clock_hz", "polys_per_second", "simulated_seconds")
METRIC_COLUMNS = ("error", "reference_error", "rmse", "psnr")
# CSV cells stay under Python's csv field limit (131,072 characters): per-pass lists longer than
# this, and the per-pass counters (a table per pass), live in the side file NAME.per_pass.jsonl.
CSV_CELL_LIMIT = 100_000
SIDE_ONLY_COLUMNS = ("counters_per_pass",)


# ---------------------------------------------------------------- a tiny TOML writer

def toml_value(v) -> str:
    """A TOML literal for a plain value (str, bool, int, float, list, dict as an inline table)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)          # JSON's escapes are all valid in TOML basic strings
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def toml_document(doc: dict) -> str:
    """A TOML document of top-level scalars, tables of plain values and arrays of tables."""
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in doc.items() if not _is_table(v) and not _is_tables(v)]
    for k, v in doc.items():
        if _is_table(v):
            lines.append(f"\n[{json.dumps(k)}]")
            lines += [f"{json.dumps(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
        elif _is_tables(v):
            for t in v:
                lines.append(f"\n[[{json.dumps(k)}]]")
                lines += [f"{json.dumps(kk)} = {toml_value(vv)}" for kk, vv in t.items()]
    return "\n".join(lines) + "\n"


def _is_table(v) -> bool:
    return isinstance(v, dict)


def _is_tables(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(t, dict) for t in v)


# ---------------------------------------------------------------- the sweep file

@dataclass(frozen=True)
class Point:
    """One point: its knobs as given (`knobs`, which its key hashes) and what runs."""

    key: str
    knobs: dict                 # {"scene": label, "fidelity": ..., ["hardware": ...], knob: value, ...}
    scene_path: str             # for messages and relative paths ("<built-in default scene>" for default)
    base_dir: str
    scene_text: str             # the scene TOML with the point's knobs applied
    reference_text: str         # the same with REFERENCE_RENDER
    fidelity: str
    hw: str | None              # base hardware preset/path (None: the scene's [hardware] or ws1991)
    overrides: tuple[str, ...]  # "block.key=value"
    effective: dict = field(default_factory=dict)    # render./camera./grid. knob values it runs with

    @property
    def reference_key(self) -> str:
        ids = [o for o in self.overrides if o.split("=", 1)[0].strip() == "memory.id_bits"]
        return _hash([self.scene_path, self.reference_text, self.hw, ids])

    def reference_overrides(self) -> tuple[str, ...]:
        return tuple(o for o in self.overrides if o.split("=", 1)[0].strip() == "memory.id_bits")


@dataclass(frozen=True)
class Sweep:
    name: str
    path: Path
    points: tuple[Point, ...]
    knob_columns: tuple[str, ...]

    def default_out(self) -> Path:
        return self.path.parent / f"{self.name}.csv"


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def _schema() -> dict:
    from hwsim.config import load_config
    return load_config().flat()


def _canonical(knob: str, value, schema: dict):
    """ints where the target is a float become floats, so 0 and 0.0 are one point."""
    default = None
    if knob.startswith("render."):
        default = RENDER_DEFAULTS.get(knob[7:])
    elif knob.startswith("camera."):
        default = CAMERA_DEFAULTS.get(knob[7:])
    elif knob.startswith("hardware."):
        default = schema.get(knob[9:])
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _check_knob(where: str, knob: str, value, schema: dict) -> None:
    """Names and hardware types; scene values are checked by re-parsing the scene."""
    if not isinstance(knob, str):
        raise DzsimError(f"{where}: knob {knob!r} should be a string")
    if knob in ("scene", "hardware"):
        if not isinstance(value, str):
            raise DzsimError(f"{where}: {knob} = {value!r} should be a string")
        return
    if knob == "fidelity":
        if value not in FIDELITIES:
            raise DzsimError(f"{where}: fidelity = {value!r}; expected one of {', '.join(FIDELITIES)}")
        return
    prefix, _, rest = knob.partition(".")
    if prefix == "render":
        if rest not in RENDER_DEFAULTS:
            raise DzsimError(f"{where}: unknown knob {knob!r}; render keys are {', '.join(RENDER_DEFAULTS)}")
    elif prefix == "camera":
        if rest not in CAMERA_DEFAULTS:
            raise DzsimError(f"{where}: unknown knob {knob!r}; camera keys are {', '.join(CAMERA_DEFAULTS)}")
    elif prefix == "grid":
        if not rest or "." in rest or rest in ("file", "q", "synthetic"):
            raise DzsimError(f"{where}: knob {knob!r}: expected grid.KEY for a generator key or grid.scalar "
                             f"(file, q and synthetic are not knobs: sweep over scenes instead)")
    elif prefix == "hardware":
        from hwsim.config import ConfigError, check_value
        if isinstance(value, (int, float)) and not isinstance(value, bool) and rest in schema:
            return                 # numeric ranges are checked per point: an impossible value is an error row
        try:
            check_value(rest, value, schema, where)
        except ConfigError as e:
            raise DzsimError(str(e).replace(f"key {rest!r}", f"key {knob!r}")) from None
    else:
        raise DzsimError(f"{where}: unknown knob {knob!r}; expected render.KEY, camera.KEY, grid.KEY, "
                         f"hardware.BLOCK.KEY, scene, fidelity or hardware")
    if isinstance(value, dict):
        raise DzsimError(f"{where}: {knob} = {value!r} should be a plain value, not a table")


def _as_list(doc: dict, key: str, where: str):
    v = doc[key]
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v:
        raise DzsimError(f"{where}: {key} should be a non-empty list")
    return v


class _SceneSource:
    """A scene of the sweep: its TOML document, file and folder, loaded once."""

    def __init__(self, label: str, sweep_dir: Path, where: str):
        self.label = label
        if label == "default":
            self.path, self.base_dir, text = "<built-in default scene>", Path.cwd(), DEFAULT_SCENE
        else:
            p = (sweep_dir / label)
            try:
                text = read_text(p, "scene file", DzsimError)
            except DzsimError as e:
                raise DzsimError(f"{where}: scene {label!r}: {e}") from None
            self.path, self.base_dir = str(p.resolve()), p.resolve().parent
        try:
            self.doc = parse_toml(text, self.path, DzsimError)
            parse_scene(text, self.path, self.base_dir)
        except DzsimError as e:
            raise DzsimError(f"{where}: scene {label!r}: {e}") from None

    def apply(self, knobs: dict, render_extra: dict | None = None) -> str:
        doc = json.loads(json.dumps(self.doc))          # a deep copy of plain TOML values
        for knob, value in knobs.items():
            prefix, _, rest = knob.partition(".")
            if prefix in ("render", "camera"):
                doc.setdefault(prefix, {})[rest] = value
            elif prefix == "grid":
                for t in ([doc["grid"]] if "grid" in doc else doc.get("grids", [])):
                    t[rest] = value
        if render_extra:
            doc.setdefault("render", {}).update(render_extra)
        return toml_document(doc)


def load_sweep(path: str | Path) -> Sweep:
    """Parse and check a sweep file; every point's scene is re-parsed and its grids loaded."""
    path = Path(path)
    where = str(path)
    doc = parse_toml(read_text(path, "sweep file", DzsimError), where, DzsimError)
    for k in doc:
        if k not in TOP_KEYS:
            raise DzsimError(f"{where}: unknown key {k!r}; expected one of {', '.join(TOP_KEYS)}")
    name = doc.get("name", path.stem)
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise DzsimError(f"{where}: name = {name!r} should be a file name (no '/')")
    schema = _schema()
    vary, explicit = _knob_tables(doc, where, schema)
    scenes, fids, base_hw = _axes(doc, vary, explicit, where, schema)
    rest = {k: v for k, v in vary.items() if k not in ("scene", "fidelity")}
    combos = [{"scene": s, "fidelity": f, **dict(zip(rest, values))}
              for s, f, values in itertools.product(scenes, fids, itertools.product(*rest.values()))]
    for t in explicit:
        for s in ([t["scene"]] if "scene" in t else scenes):
            for f in ([t["fidelity"]] if "fidelity" in t else fids):
                combos.append({**t, "scene": s, "fidelity": f})
    columns = ["scene", "fidelity"]
    if base_hw is not None or "hardware" in vary or any("hardware" in t for t in explicit):
        columns.append("hardware")
    for knobs in [rest] + explicit:
        columns += [k for k in knobs if k not in columns]
    points = _points(path, where, combos, columns, base_hw, schema)
    if not points:
        raise DzsimError(f"{where}: the sweep has no points")
    return Sweep(name, path, tuple(points), tuple(columns))


def _knob_tables(doc: dict, where: str, schema: dict) -> tuple[dict, list]:
    """[vary] and [[points]], every knob and value checked (`_check_knob`)."""
    vary = doc.get("vary", {})
    if not isinstance(vary, dict):
        raise DzsimError(f"{where}: vary should be a table of knob = [values]")
    explicit = doc.get("points", [])
    if not isinstance(explicit, list) or not all(isinstance(t, dict) for t in explicit):
        raise DzsimError(f"{where}: points should be [[points]] tables of knob = value")
    for knob, values in vary.items():
        w = f"{where} [vary]"
        if not isinstance(values, list):
            raise DzsimError(f"{w}: {knob} = {values!r} should be a list of values")
        if not values:
            raise DzsimError(f"{w}: {knob} = [] is empty; give at least one value")
        for v in values:
            _check_knob(w, knob, v, schema)
    for n, t in enumerate(explicit):
        for knob, v in t.items():
            _check_knob(f"{where} [[points]] #{n + 1}", knob, v, schema)
    return vary, explicit


def _axes(doc: dict, vary: dict, explicit: list, where: str, schema: dict) -> tuple[list, list, str | None]:
    """The scenes and fidelity levels every point runs on, and the base hardware (None: the scene's)."""
    for top, knob in (("scenes", "scene"), ("fidelity", "fidelity")):
        if top in doc and knob in vary:
            raise DzsimError(f"{where}: give {top} = [...] or vary.{knob}, not both")
    scenes = _as_list(doc, "scenes", where) if "scenes" in doc else vary.get("scene")
    if scenes is None:
        if not explicit or any("scene" not in t for t in explicit):
            raise DzsimError(f"{where}: no scenes; give scenes = [\"scene.toml\", \"default\", ...]")
        scenes = []
    fids = _as_list(doc, "fidelity", where) if "fidelity" in doc else vary.get("fidelity", ["functional"])
    for s in scenes:
        _check_knob(where, "scene", s, schema)
    for f in fids:
        _check_knob(where, "fidelity", f, schema)
    base_hw = doc.get("hardware")
    if base_hw is not None and not isinstance(base_hw, str):
        raise DzsimError(f"{where}: hardware = {base_hw!r} should be a preset name or a .toml path")
    return scenes, fids, base_hw


def _points(path: Path, where: str, combos: list, columns: list, base_hw, schema: dict) -> list[Point]:
    """One checked `Point` per distinct combination of knob values, in sweep order."""
    sources: dict[str, _SceneSource] = {}
    hw_checked: dict[str, str | None] = {}
    grids_checked: set[str] = set()
    points: dict[str, Point] = {}
    for combo in combos:
        knobs = {"scene": combo["scene"], "fidelity": combo["fidelity"]}
        hw_label = combo.get("hardware", base_hw)
        if hw_label is not None:
            knobs["hardware"] = hw_label
        for k, v in combo.items():
            if k not in ("scene", "fidelity", "hardware"):
                knobs[k] = _canonical(k, v, schema)
        key = _hash(knobs)
        if key in points:
            continue
        label = knobs["scene"]
        if label not in sources:
            sources[label] = _SceneSource(label, path.parent, where)
        src = sources[label]
        scene_knobs = {k: v for k, v in knobs.items() if k.split(".")[0] in ("render", "camera", "grid")}
        text = src.apply(scene_knobs)
        desc = ", ".join(f"{k} = {toml_value(v)}" for k, v in knobs.items() if k != "scene")
        try:
            scene = parse_scene(text, src.path, src.base_dir)
        except DzsimError as e:
            raise DzsimError(f"{where}: scene {label!r} with {desc}: {e}") from None
        _check_grids(scene, grids_checked, where, label, desc)
        if hw_label is not None and hw_label not in hw_checked:
            hw_checked[hw_label] = _resolve_hardware(hw_label, path.parent, where)
        hw = hw_checked.get(hw_label) if hw_label is not None else None
        overrides = tuple(f"{k[9:]}={toml_value(v)}" for k, v in knobs.items() if k.startswith("hardware."))
        points[key] = Point(key, knobs, src.path, str(src.base_dir), text, src.apply(scene_knobs, REFERENCE_RENDER),
                            knobs["fidelity"], hw, overrides, _effective(scene, columns))
    return list(points.values())


def _effective(scene, columns) -> dict:
    """The render., camera. and grid. knob values a point's scene runs with."""
    effective = {}
    for c in columns:
        prefix, _, rest_key = c.partition(".")
        if prefix == "render":
            effective[c] = scene.render.get(rest_key)
        elif prefix == "camera":
            effective[c] = scene.camera.get(rest_key)
        elif prefix == "grid" and scene.grids:
            g = scene.grids[0]
            effective[c] = g.scalar if rest_key == "scalar" else g.keys.get(rest_key)
    return effective


def _resolve_hardware(label: str, sweep_dir: Path, where: str) -> str:
    from hwsim.config import load_config, presets
    from microcode.errors import UserError
    is_path = label not in presets() and ("/" in label or label.endswith(".toml"))
    spec = str((sweep_dir / label).resolve()) if is_path else label
    try:
        load_config(spec, where=f"{where} hardware")
    except DzsimError:
        raise
    except UserError as e:          # ConfigError is a UserError too; say which knob
        raise DzsimError(f"{where}: hardware = {label!r}: {e}") from None
    return spec


def _check_grids(scene, checked: set, where: str, label: str, desc: str) -> None:
    """Load each distinct grid (list) once, so a grid that cannot load stops the sweep before it runs."""
    if scene.is_soup or not scene.grids:          # the soup is generated per point; a polygon scene has no grid
        return
    sig = json.dumps([[str(g.file), str(g.q), g.scalar, g.synthetic, g.keys] for g in scene.grids], sort_keys=True)
    if sig in checked:
        return
    from host.geometry.loaders import load_grid, scene_scalars
    try:
        grids = [load_grid(spec) for spec in scene.grids]
        scene_scalars(grids, scene.grids)
    except DzsimError as e:
        raise DzsimError(f"{where}: scene {label!r} with {desc}: {e}") from None
    checked.add(sig)


# ---------------------------------------------------------------- one task (runs in a worker)

def flatten_stats(stats: dict) -> dict:
    """run_scene's stats as {dotted: scalar}; lists JSON-encoded; scene/hardware inputs dropped."""
    out = {}

    def walk(prefix, node, depth):
        for k, v in node.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict):
                if depth == 0 and k in ("scene", "hardware"):
                    for kk, vv in v.items():      # only their scalars: the tables are the knobs
                        if not isinstance(vv, (dict, list, tuple)):
                            out[f"{k}.{kk}"] = _scalar(vv)
                    continue
                walk(key, v, depth + 1)
            elif isinstance(v, (list, tuple)):
                out[key] = json.dumps(_jsonable(v), separators=(",", ":"))
            else:
                out[key] = _scalar(v)
    walk("", stats, 0)
    return out


def _scalar(v):
    if isinstance(v, np.generic):
        return v.item()
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    return str(v)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    return _scalar(x)


def execute_task(task: dict) -> dict:
    """Render one point or reference; never raises for a bad point (the error comes back instead)."""
    from host.render.run import run_scene
    out = {"kind": task["kind"], "key": task["key"], "image": None, "error": None, "stats": {}, "hardware": {}}
    try:
        scene = parse_scene(task["scene_text"], task["scene_path"], Path(task["base_dir"]))
        image, stats = run_scene(scene, fidelity=task["fidelity"], hw=task["hw"], overrides=list(task["overrides"]),
                                 progress=False)
        out["image"] = np.asarray(image, np.float64)
        if task["kind"] == "point":
            out["stats"] = flatten_stats(stats)
            hw = stats.get("hardware", {}).get("values", {})
            out["hardware"] = {k: _scalar(v) for k, v in flatten(hw).items()}
    except Exception as e:        # noqa: BLE001 - one bad point must not stop a sweep
        out["error"] = _one_line(e)
    return out


def _point_task(p: Point) -> dict:
    return {"kind": "point", "key": p.key, "scene_text": p.scene_text, "scene_path": p.scene_path,
            "base_dir": p.base_dir, "fidelity": p.fidelity, "hw": p.hw, "overrides": p.overrides}


def _reference_task(p: Point) -> dict:
    return {"kind": "reference", "key": p.reference_key, "scene_text": p.reference_text, "scene_path": p.scene_path,
            "base_dir": p.base_dir, "fidelity": "functional", "hw": p.hw, "overrides": p.reference_overrides()}


def image_metrics(image, reference) -> tuple[float, float]:
    """(RMSE, PSNR in dB with peak 1; inf when equal) over all RGBA channels."""
    mse = float(np.mean((np.asarray(image, np.float64) - np.asarray(reference, np.float64)) ** 2))
    return math.sqrt(mse), (math.inf if mse == 0 else 10.0 * math.log10(1.0 / mse))


# ---------------------------------------------------------------- backends

class _Handle:
    """An inline task (hashable by identity, like the futures of the other backends)."""

    __slots__ = ("task",)

    def __init__(self, task):
        self.task = task


class _Inline:
    """jobs = 1: run each task in this process, lazily, in submission order."""

    def submit(self, task):
        return _Handle(task)

    def as_completed(self, futures):
        return iter(futures)

    def result(self, fut):
        return execute_task(fut.task)

    def close(self, now: bool = False):
        pass


def _watch_parent(parent: int) -> None:
    """Pool initializer: a worker ends itself when the sweep process is gone (killed with SIGKILL), and
    leaves Ctrl-C (SIGINT to the whole process group) to the sweep process, which stops the workers."""
    import signal
    import threading
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="dzsim-sweep-parent-watch").start()


class _Local:
    def __init__(self, jobs: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        self.pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                                        initializer=_watch_parent, initargs=(os.getpid(),))

    def submit(self, task):
        import signal
        # workers start during submit; with SIGINT blocked they inherit it blocked, so a Ctrl-C while
        # one is still importing cannot interrupt it (its initializer then ignores SIGINT for good)
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return self.pool.submit(execute_task, task)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)

    def as_completed(self, futures):
        from concurrent.futures import as_completed
        return as_completed(futures)      # drops each future once yielded

    def result(self, fut):
        return fut.result()

    def close(self, now: bool = False):
        if now:                              # Ctrl-C: stop the points in flight too
            for proc in list((self.pool._processes or {}).values()):
                proc.terminate()
        self.pool.shutdown(wait=not now, cancel_futures=True)


class _Dask:
    def __init__(self, address: str):
        self.client = connect_cluster(address)

    def submit(self, task):
        return self.client.submit(execute_task, task, pure=False)

    def as_completed(self, futures):
        from distributed import as_completed
        return as_completed(futures, loop=self.client.loop)

    def result(self, fut):
        return fut.result()

    def close(self, now: bool = False):
        self.client.close()


# ---------------------------------------------------------------- the journal and the CSV

def read_journal(path: Path) -> dict[str, dict]:
    """{key: row} of a journal; a torn last line (a kill mid-write) is ignored."""
    rows = {}
    if not path.exists():
        return rows
    if not path.is_file():
        raise DzsimError(f"{path}: the sweep journal is not a regular file")
    with open(path, "rb") as f:
        for n, raw in enumerate(f, 1):
            if not raw.endswith(b"\n"):
                break
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError:
                raise DzsimError(f"{path}: line {n} of the sweep journal is not UTF-8 text; repair or delete the "
                                 f"journal (it is dzsim's own record of finished points)") from None
            try:
                rec = json.loads(line)
                rows[rec["key"]] = rec["row"]
            except (json.JSONDecodeError, KeyError, TypeError, RecursionError):
                continue
    return rows


def _repair_journal(path: Path) -> None:
    """Cut a torn last line so the next append starts on a line of its own."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, separators=(",", ":"))
    if isinstance(v, bool):
        return "true" if v else "false"
    return v


def csv_columns(knob_columns, rows) -> list[str]:
    cols = ["key", *knob_columns, *METRIC_COLUMNS]
    stats = []
    seen = set(cols)
    for row in rows:
        for k in row:
            if k not in seen:
                seen.add(k)
                stats.append(k)
    first = [k for k in FIRST_STATS if k in seen and k not in cols]
    return cols + first + sorted(k for k in stats if k not in first)


def per_pass_path(out: Path) -> Path:
    """The side file of a sweep's per-pass lists: NAME.per_pass.jsonl beside NAME.csv."""
    return out.with_suffix(".per_pass.jsonl")


def _side_column(col: str, text) -> bool:
    """Per-pass lists that stay out of the CSV: counters_per_pass always, any cell over CSV_CELL_LIMIT."""
    return col in SIDE_ONLY_COLUMNS or (isinstance(text, str) and len(text) > CSV_CELL_LIMIT)


def write_csv(out: Path, knob_columns, rows: list[dict], side: Path | None = None) -> None:
    """The CSV (to the path `out`) and, when `side` is given, every point's per-pass lists there as
    one JSON line {"key", column: list, ...}; a list kept out of the CSV leaves its cell empty."""
    cols = csv_columns(knob_columns, rows)
    with open(out, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, [c for c in cols if c not in SIDE_ONLY_COLUMNS], extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({c: "" if _side_column(c, row.get(c)) else _cell(row.get(c)) for c in cols
                        if c not in SIDE_ONLY_COLUMNS})
    if side is None:
        return
    with open(side, "w", encoding="utf-8") as f:
        for row in rows:
            lists = {c: json.loads(v) for c, v in row.items() if c.endswith("_per_pass") and isinstance(v, str)}
            f.write(json.dumps({"key": row["key"], **lists}, separators=(",", ":")) + "\n")


# ---------------------------------------------------------------- running a sweep

@dataclass
class SweepResult:
    csv: Path
    journal: Path
    points: int
    ran: int            # points executed this run
    skipped: int        # points found in the journal
    errors: int         # rows with an error, journal included
    missing: int        # points not run (limit reached, or the workers were lost)
    seconds: float


def _row(point: Point, knob_columns, res: dict, ref: dict | None) -> dict:
    row = {"key": point.key}
    for c in knob_columns:
        if c in point.knobs:
            row[c] = point.knobs[c]
        elif c.startswith("hardware."):
            row[c] = res["hardware"].get(c[9:])
        elif c == "hardware":
            row[c] = res["stats"].get("hardware.name")
        else:
            row[c] = point.effective.get(c)
    row["error"] = res["error"]
    row["reference_error"] = ref["error"] if ref is not None else None
    row["rmse"] = row["psnr"] = None
    if res["image"] is not None and ref is not None and ref["image"] is not None:
        row["rmse"], row["psnr"] = image_metrics(res["image"], ref["image"])
    for k, v in res["stats"].items():      # a stat never replaces a knob (stats["fidelity"] is the knob's)
        row.setdefault(k, v)
    return row


def run_sweep(sweep_path, *, jobs: int | None = None, scheduler: str | None = None, out=None,
              quiet: bool = False, retry_errors: bool = False, limit: int | None = None) -> SweepResult:
    """Run the points not yet in the journal; rewrite the CSV.  `limit` stops after that many points."""
    t0 = time.perf_counter()
    if jobs is not None and not 1 <= jobs <= MAX_JOBS:
        raise DzsimError(f"--jobs {jobs}: should be between 1 and {MAX_JOBS} (more than the cores run one per core)")
    with OutputSet(inputs=[sweep_path]) as outs:
        sweep = load_sweep(sweep_path)
        out = Path(out) if out is not None else sweep.default_out()
        csv_tmp = outs.file(out, ".csv", "--out")
        side_tmp = outs.file(per_pass_path(out), ".jsonl", "the per-pass side file")
        journal = out.with_suffix(".jsonl")
        outs.protect(journal, *(p.scene_path for p in sweep.points))
        return _run(sweep, out, journal, csv_tmp, side_tmp, jobs, scheduler, quiet, retry_errors, limit, t0)


def _run(sweep, out, journal, csv_tmp, side_tmp, jobs, scheduler, quiet, retry_errors, limit, t0) -> SweepResult:
    done, pending = _pending(sweep, journal, retry_errors)
    skipped, ran = len(sweep.points) - len(pending), 0
    if pending:
        if scheduler:                                  # connect first: a bad address writes nothing
            backend = _Dask(scheduler)
        else:
            cores = os.cpu_count() or 1
            n = min(jobs, cores) if jobs else cores
            n = min(n, len(pending) + len({p.reference_key for p in pending}))
            backend = _Inline() if n == 1 else _Local(n)
        interrupted = False
        try:
            with _JournalLock(journal):
                _repair_journal(journal)
                done, pending = _pending(sweep, journal, retry_errors)     # as it is now that we hold it
                skipped = len(sweep.points) - len(pending)
                pending = pending[:limit] if limit is not None else pending
                if pending:
                    ran = _execute(sweep, pending, backend, journal, done, quiet)
        except (KeyboardInterrupt, Exception) as e:     # the journal keeps the finished points; a rerun resumes
            interrupted = is_interrupt(e)
            raise
        finally:
            backend.close(now=interrupted)
    rows = [done[p.key] for p in sweep.points if p.key in done]
    write_csv(csv_tmp, sweep.knob_columns, rows, side_tmp)
    errors = sum(1 for r in rows if r.get("error"))
    return SweepResult(out, journal, len(sweep.points), ran, skipped, errors, len(sweep.points) - len(rows),
                       time.perf_counter() - t0)


def _pending(sweep: Sweep, journal: Path, retry_errors: bool):
    done = read_journal(journal)
    if retry_errors:
        done = {k: r for k, r in done.items() if not r.get("error") and not r.get("reference_error")}
    return done, [p for p in sweep.points if p.key not in done]


class _JournalLock:
    """An advisory lock on the journal, so two sweeps never write one journal at once."""

    def __init__(self, journal: Path):
        self.path = journal
        self.f = None

    def __enter__(self):
        self.f = open(self.path, "a", encoding="utf-8")
        try:
            import fcntl
            fcntl.flock(self.f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:          # not POSIX: no lock
            pass
        except OSError:
            self.f.close()
            raise DzsimError(f"{self.path}: another dzsim sweep is writing this journal") from None
        return self

    def __exit__(self, *exc):
        self.f.close()


def _execute(sweep: Sweep, pending: list[Point], backend, journal: Path, done: dict, quiet: bool) -> int:
    """Submit references then points; journal each point as soon as it and its reference are done."""
    from tqdm import tqdm
    refs: dict[str, dict] = {}                            # reference key -> its result
    waiting: dict[str, list[tuple[Point, dict]]] = {}     # reference key -> finished points
    tags = {}                                             # future -> ("reference", key) | ("point", Point)
    submitted = set()
    for p in pending:                                     # references first: the queue runs them early
        if p.reference_key not in submitted:
            submitted.add(p.reference_key)
            tags[backend.submit(_reference_task(p))] = ("reference", p.reference_key)
    for p in pending:
        tags[backend.submit(_point_task(p))] = ("point", p)
    ran = 0
    bar = tqdm(total=len(pending), desc=f"dzsim sweep {sweep.name}", unit="pt", file=sys.stderr,
               disable=quiet or not sys.stderr.isatty())
    try:
        with open(journal, "a", encoding="utf-8") as jf:
            def finish(p: Point, res: dict):
                nonlocal ran
                row = _row(p, sweep.knob_columns, res, refs[p.reference_key])
                jf.write(json.dumps({"key": p.key, "row": row}, separators=(",", ":")) + "\n")
                jf.flush()
                done[p.key] = row
                ran += 1
                bar.update(1)

            for f in backend.as_completed(list(tags)):
                kind, what = tags.pop(f)
                try:
                    res, lost = backend.result(f), None
                except Exception as e:   # noqa: BLE001 - a lost worker: leave the point for a rerun
                    res, lost = None, _one_line(e)
                del f                    # let the backend free the result
                if kind == "reference":
                    refs[what] = res if res is not None else {"image": None, "error": f"reference lost: {lost}"}
                    for p, r in waiting.pop(what, []):
                        finish(p, r)
                elif res is None:
                    print(f"dzsim: sweep: point {what.key} not run ({lost}); rerun to retry", file=sys.stderr)
                elif what.reference_key in refs:
                    finish(what, res)
                else:
                    waiting.setdefault(what.reference_key, []).append((what, res))
    finally:
        bar.close()
    return ran
