"""The value checks of every scene table: each mistake is a `DzsimError` naming the table, the key and
what was expected."""
from __future__ import annotations

import math
from pathlib import Path

from host.errors import DzsimError

MAX_FACE_ID = (1 << 32) - 1   # the widest id buffer's (memory.id_bits = 32); the configured one is checked
                              # when drawn
# |x|, |y|, |z| of any node, world units: products of three coordinate differences (cell volumes, the
# camera's and the mesh checks' arithmetic) stay finite in float64.
MAX_COORDINATE = 1e100
MIN_EXTENT = 1e-100           # the scene's bounding box, across its widest axis: squared lengths stay normal numbers


def type_name(t):
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list"}[t]


def get(table: dict, key: str, kind, default, where: str):
    if key not in table:
        return default
    v = table[key]
    if kind is float and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if not isinstance(v, kind) or (kind is not bool and isinstance(v, bool)):
        raise DzsimError(f"{where}: {key} = {v!r} should be {type_name(kind)}")
    if kind is float and not math.isfinite(v):
        raise DzsimError(f"{where}: {key} = {v!r} should be a finite number")
    return v


def choice(value, options, key, where):
    if value not in options:
        raise DzsimError(f"{where}: {key} = {value!r}; expected one of {', '.join(map(repr, options))}")
    return value


def unknown(table: dict, allowed, where: str):
    for k in table:
        if k not in allowed:
            raise DzsimError(f"{where}: unknown key {k!r}; expected one of {', '.join(sorted(allowed))}")


def short(v) -> str:
    """A value for a message: its repr, cut to 60 characters."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def number(table, key, default, where, positive=False, unit_range=False, limit=None):
    """A finite number; `limit`: at most that in magnitude."""
    if key not in table:
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise DzsimError(f"{where}: {key} = {v!r} should be a finite number")
    v = float(v)
    if positive and not v > 0:
        raise DzsimError(f"{where}: {key} = {v!r} should be > 0")
    if unit_range and not 0.0 <= v <= 1.0:
        raise DzsimError(f"{where}: {key} = {v!r} should be between 0 and 1")
    if limit is not None and not abs(v) <= limit:
        raise DzsimError(f"{where}: {key} = {v!r} should be at most {limit:g} in magnitude")
    return v


def vector(table, key, default, where, n=3, unit_range=False, limit=None):
    """A list of n finite numbers; `limit`: each at most that in magnitude."""
    if key not in table:
        return default
    v = table[key]
    if (not isinstance(v, list) or len(v) != n or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                      or not math.isfinite(x) for x in v)):
        raise DzsimError(f"{where}: {key} = {v!r} should be a list of {n} finite numbers")
    if unit_range and any(not 0.0 <= x <= 1.0 for x in v):
        raise DzsimError(f"{where}: {key} = {v!r} should have values between 0 and 1")
    if limit is not None and any(not abs(x) <= limit for x in v):
        raise DzsimError(f"{where}: {key} = {v!r} should have values at most {limit:g} in magnitude")
    return tuple(float(x) for x in v)


def integer(table, key, default, where, lo=None, hi=None):
    if key not in table:
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise DzsimError(f"{where}: {key} = {v!r} should be an integer")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise DzsimError(f"{where}: {key} = {v} should be between {lo} and {hi}")
    return v


def existing_file(table, key, where, base: Path, kind: str = "") -> Path | None:
    """The file table[key] names, relative to `base`; None when the key is absent.  `kind` is a
    hint for the error when the value is not a string."""
    if key not in table:
        return None
    v = table[key]
    if not isinstance(v, str):
        raise DzsimError(f"{where}: {key} = {v!r} should be a string{f' ({kind})' if kind else ''}")
    path = base / v
    if not path.is_file():
        raise DzsimError(f"{where}: {key} = {v!r}: {path} does not exist")
    return path
