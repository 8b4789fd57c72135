"""Hardware configuration: TOML presets in hwsim/presets, user files, and `--set` overrides.

A config is nested tables of plain values.  The built-in `ws1991` preset is the schema: every
key a user file or `--set block.key=value` names must exist there, with the same type (an
int is accepted where a float is expected), and within `RANGES` where a range is declared.
A user file may start from another preset with `base = "NAME"`, and take keys from a results file
with `results = "PATH"` (relative to the file; its [hardware] table holds schema keys, e.g. the
stage delays `dzsim rtl synth` writes to hwsim/presets/synth/): base, then results, then the file's
own keys, then overrides.
"""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from microcode.errors import UserError
from microcode.textfile import load_toml

PRESET_DIR = Path(__file__).resolve().parent / "presets"
SCHEMA_PRESET = "ws1991"

# Every numeric key's range, (lowest, highest) inclusive.  A value must be a finite number in its
# range; the ranges keep every derived quantity (clock period, cycles per access, bus clocks per
# triangle) finite and a simulation's cycle counts well inside 64 bits.  A delay that may be 0
# (an idealised gate or wire) has lowest 0; other delays at least 1 ps.
_NS = (1e-3, 1e6)                   # a delay of 1 ps .. 1 ms
_NS0 = (0.0, 1e6)                   # the same, or 0
_COUNT = (1, 1 << 20)               # FIFO depths, clocks per triangle / row
RANGES: dict[str, tuple[float, float]] = {
    "host.bus_bytes_per_s": (1e3, 1e15),            # 1 kB/s .. 1 PB/s
    "host.triangle_bytes": (0, 4096),               # 0 = the TRIANGLE_DTYPE record (76 bytes), else >= 4
    "host.command_fifo_depth": _COUNT,
    "setup.cycles_per_triangle": _COUNT,
    "setup.fifo_depth": _COUNT,
    "span_gen.cycles_per_span": _COUNT,
    "span_gen.fifo_depth": _COUNT,
    "zunit.raster_units": (1, 256),
    "zunit.pixels_per_clock": (1e-3, 1.0),          # the fragment unit takes at most 1 per clock
    "zunit.fragment_fifo_depth": _COUNT,
    "zunit.register_overhead_ns": _NS0,
    "zunit.compare_ns": _NS,
    "zunit.and_delay_ns": _NS0,
    "zunit.write_enable_ns": _NS0,
    "zunit.memory_read_ns": _NS0,
    "zunit.z_iterate_ns": _NS0,
    "microcode.clock_hz": (1e3, 1e12),
    "microcode.comparators": (1, 64),
    "microcode.logic_units": (1, 64),
    "microcode.z_ports": (1, 64),
    "microcode.previous_z_ports": (0, 64),          # 0: previous_Z shares the Z_buffer port
    "microcode.id_ports": (1, 64),
    "microcode.flag_units": (1, 64),
    "microcode.iterators": (1, 64),
    "memory.id_bits": (8, 32),
    "memory.banks_x": (1, 4096),
    "memory.banks_y": (1, 4096),
    "memory.bank_width_bits": (8, 4096),
    "memory.read_ns": _NS,
    "memory.write_ns": _NS,
    "memory.rmw_turnaround_ns": _NS0,
    "memory.read_latency_ns": _NS,
    "memory.clear_pixels_per_clock": (1e-3, float(1 << 26)),
}
MAX_BASE_DEPTH = 8                  # base = "..." chains


class ConfigError(UserError):
    """A bad hardware config or override; the message names the file or key."""


@dataclass(frozen=True)
class HardwareConfig:
    """A resolved hardware config: `values` nested dict, `source` where it came from."""

    name: str
    values: dict
    source: str

    def get(self, dotted: str):
        node = self.values
        for part in dotted.split("."):
            node = node[part]
        return node

    def __getitem__(self, dotted: str):
        return self.get(dotted)

    def flat(self) -> dict:
        """{'block.key': value} for every leaf, for stats and sweep tables."""
        return flatten(self.values)


def presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def _read_toml(path: Path, what: str) -> dict:
    if not path.exists():
        raise ConfigError(f"{path}: {what} not found; built-in presets are {', '.join(presets())}")
    return load_toml(path, what, ConfigError)


def flatten(node: dict, prefix: str = "") -> dict:
    """Nested tables -> {'block.key': value} for every leaf."""
    out = {}
    for k, v in node.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def check_value(key: str, value, schema: dict, where: str):
    """A hardware key's value checked against the schema (type, range); returns it (ints widened to float)."""
    if key not in schema:
        near = [k for k in schema if k.split(".")[-1] == key.split(".")[-1]]
        hint = f" (did you mean {near[0]}?)" if near else ""
        raise ConfigError(f"{where}: unknown hardware key {key!r}{hint}")
    want = schema[key]
    if isinstance(want, bool) or isinstance(value, bool):
        ok = isinstance(value, bool) and isinstance(want, bool)
    elif isinstance(want, float):
        ok = isinstance(value, (int, float))
        value = float(value) if ok else value
    else:
        ok = type(value) is type(want)
    if not ok:
        kind = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(type(want), "a value")
        raise ConfigError(f"{where}: {key} = {value!r} should be {kind}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {key} = {value!r} should be a finite number")
        lo, hi = RANGES.get(key, (1e-300, 1e300))
        if not lo <= value <= hi:
            raise ConfigError(f"{where}: {key} = {value!r} is out of range [{_num(lo)}, {_num(hi)}]")
    return value


def _num(x) -> str:
    """A range limit for a message: whole numbers below 1e9 in full, others in %g."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e9 else f"{x:g}"


def _set(values: dict, dotted: str, value) -> None:
    node = values
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value


def parse_override(text: str):
    """'block.key=value' -> ('block.key', value); the value is a TOML literal or a bare word."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key or not raw:
        raise ConfigError(f"--set {text!r}: expected key=value, e.g. zunit.and_delay_ns=5")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        value = raw
    return key, value


def load_config(spec: str | None = None, overrides: list[str] | tuple = (), base_dir: Path | None = None,
                where: str = "hardware config") -> HardwareConfig:
    """Resolve a preset name or TOML path, then apply `--set` overrides (checked against the schema)."""
    schema_values = _read_toml(PRESET_DIR / f"{SCHEMA_PRESET}.toml", "preset")
    schema = flatten(schema_values)
    spec = spec or SCHEMA_PRESET
    if spec in presets():
        path = PRESET_DIR / f"{spec}.toml"
    else:
        path = Path(spec)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        if path.suffix != ".toml" and not path.exists():
            raise ConfigError(f"{where}: unknown hardware preset {spec!r}; built-in presets are "
                              f"{', '.join(presets())}, or give a path to a .toml file")
    values = _resolve(path, schema_values, schema, 0)
    for text in overrides:
        key, value = parse_override(text)
        _set(values, key, check_value(key, value, schema, f"--set {text}"))
    cfg = HardwareConfig(str(values.get("name", path.stem)), values, str(path))
    check_consistency(cfg)
    return cfg


def _resolve(path: Path, schema_values: dict, schema: dict, depth: int) -> dict:
    """A config file's values: its `base` preset's (resolved the same way; default ws1991), then its
    `results` file's [hardware] table, then its own keys."""
    user = _read_toml(path, "hardware config")
    base_name = user.pop("base", None)
    results = user.pop("results", None)
    if base_name is None:
        values = copy.deepcopy(schema_values)
    elif not isinstance(base_name, str) or base_name not in presets():
        raise ConfigError(f"{path}: base = {base_name!r} is not a built-in preset ({', '.join(presets())})")
    elif depth >= MAX_BASE_DEPTH:
        raise ConfigError(f"{path}: base = {base_name!r}: presets based on each other more than "
                          f"{MAX_BASE_DEPTH} deep (a cycle?)")
    else:
        values = _resolve(PRESET_DIR / f"{base_name}.toml", schema_values, schema, depth + 1)
    if results is not None:             # measured values (hwsim/presets/synth/), between the base and the file's keys
        if not isinstance(results, str):
            raise ConfigError(f"{path}: results = {results!r} should be the path of a results TOML file")
        rpath = path.parent / results
        table = _read_toml(rpath, "results file").get("hardware")
        if not isinstance(table, dict):
            raise ConfigError(f"{rpath}: results file has no [hardware] table")
        for key, value in flatten(table).items():
            _set(values, key, check_value(key, value, schema, str(rpath)))
    for key, value in flatten(user).items():
        _set(values, key, check_value(key, value, schema, str(path)))
    return values


def check_consistency(cfg: HardwareConfig) -> None:
    """Cross-key checks that a single key's range cannot express."""
    unit = cfg.values.get("unit", "hardwired")
    if unit not in ("microcoded", "hardwired"):
        raise ConfigError(f"{cfg.source}: unit = {unit!r}; expected \"microcoded\" or \"hardwired\"")
    v = cfg.values
    try:
        tri = v["host"]["triangle_bytes"]
        banks = v["memory"]["banks_x"] * v["memory"]["banks_y"]
    except (KeyError, TypeError):
        return                                  # a schema without the timing blocks
    if 0 < tri < 4:
        raise ConfigError(f"{cfg.source}: host.triangle_bytes = {tri} is smaller than a face id; "
                          f"use 0 for the triangle record or at least 4")
    if banks > 1 << 16:
        raise ConfigError(f"{cfg.source}: memory.banks_x * memory.banks_y = {banks} banks; at most 65536")
