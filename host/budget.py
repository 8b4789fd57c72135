"""The memory budget: sizes are bounded by an estimate of the memory they need, made before anything is
allocated, against the memory this process may use, not by fixed caps (issue 19 item 1).

The budget is `DZSIM_MEMORY_LIMIT` (`--memory-limit` sets it for one command and the processes it starts):
plain bytes or a number with K, M, G or T (binary: 8G = 8 GiB).  Without it, the budget is what the process
may still use: the least of /proc/meminfo's MemAvailable, the cgroup's limit less its usage, and the
address-space limit (RLIMIT_AS, `ulimit -v`) less the process's present size.

The estimates are peak resident bytes above the process's own (about 170 MiB with numba's kernels loaded),
measured with ru_maxrss of `dzsim render` / `simulate` in a fresh process (warped PLOT3D grids of 48^3 and
64^3 nodes and a 36^3 warped_box_tets at 32x32; a 3^3 grid at 32x32, 1024x1024 and 2048x2048; a box surface
at first_id = 2,000,000; a soup of 10^6 one-pixel triangles):
- BYTES_PER_FACE_ID: a face id of a grid, with its share of nodes, cells, face and id tables, triangles and
  mesh checks: 569 B (48^3) and 574 B (64^3) measured on structured grids, 3 ids per node (1.72 kB/node);
  691 B on the tetrahedral grid (521,850 faces, 11.2 per node).
- BYTES_PER_EMPTY_ID: an id below a surface's first_id that no face uses (the id-indexed tables): 67 B.
- BYTES_PER_PIXEL: the unit's buffers, rays and compositor: 107 B (exact), 171 B (functional), 240 B
  (cycle level) measured at 1024x1024.
- BYTES_PER_TRIANGLE: a triangle-soup triangle (records, setup, id tables): 230 B measured.
- BYTES_PER_FRAGMENT: a soup fragment of one pass (the per-pass fragment stream): 13 B (exact) to 19 B
  (functional) measured on the 64^3 grid at 512x512.
"""
from __future__ import annotations

import contextlib
import os
import re
import resource

from host.errors import DzsimError

BYTES_PER_FACE_ID = 700
BYTES_PER_EMPTY_ID = 70
BYTES_PER_PIXEL = 250
BYTES_PER_TRIANGLE = 240
BYTES_PER_FRAGMENT = 20
ENV = "DZSIM_MEMORY_LIMIT"
KNOB = "--memory-limit / DZSIM_MEMORY_LIMIT"
_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def parse_size(text: str, where: str = ENV) -> int:
    """'8G', '512M', '1.5G', '1000000' -> bytes (K, M, G, T binary; an optional B or iB); a one-line error
    naming `where` otherwise."""
    text = str(text)
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?)\s*([KMGT]?)(?:i?B)?\s*", text, re.IGNORECASE)
    value = float(m.group(1)) * _UNITS[m.group(2).upper()] if m else 0.0
    if not 1 <= value < 1 << 60:
        raise DzsimError(f"{where} = {text!r}: expected a memory size such as 8G, 512M or a number of bytes")
    return int(value)


@contextlib.contextmanager
def memory_limit(text: str | None):
    """`--memory-limit TEXT` for the duration of a command: sets DZSIM_MEMORY_LIMIT (checked here) and restores
    it afterwards; None leaves the environment as it is (a DZSIM_MEMORY_LIMIT there is checked)."""
    if text is None:
        if os.environ.get(ENV, "").strip():
            parse_size(os.environ[ENV])
        yield
        return
    parse_size(text, "--memory-limit")
    old = os.environ.get(ENV)
    os.environ[ENV] = text
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = old


def _read_int(path: str) -> int | None:
    try:
        with open(path) as f:
            text = f.read().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _meminfo(key: str, path: str = "/proc/meminfo") -> int | None:
    """A `key:  N kB` line of /proc/meminfo or /proc/self/status, in bytes."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def available() -> tuple[int, str]:
    """(bytes this process may still allocate, where that figure comes from)."""
    found = []
    free = _meminfo("MemAvailable")
    if free is not None:
        found.append((free, "the machine's available memory"))
    v1 = "/sys/fs/cgroup/memory/memory."
    for limit, usage in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                         (v1 + "limit_in_bytes", v1 + "usage_in_bytes")):
        lim, used = _read_int(limit), _read_int(usage)
        if lim is not None and used is not None and lim < 1 << 60:
            found.append((max(lim - used, 0), "the cgroup's memory limit"))
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        found.append((max(soft - (_meminfo("VmSize", "/proc/self/status") or 0), 0), "the address-space limit"))
    return min(found) if found else (1 << 60, "no known limit")


def budget() -> tuple[int, str]:
    """(the memory budget in bytes, its source): DZSIM_MEMORY_LIMIT when set, else `available()`."""
    text = os.environ.get(ENV)
    if text is not None and text.strip():
        return parse_size(text), ENV
    return available()


def size_text(n: float) -> str:
    """Bytes for a message: 9.8 GiB, 512.0 MiB, 700 KiB."""
    for unit, scale in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} bytes"


def check(where: str, what: str, need: float) -> None:
    """A one-line error when `need` bytes (the estimate for `what`, e.g. "4,096,000 nodes") are over the budget:
    `WHERE: WHAT need about 9.8 GiB, over the memory budget of 8.0 GiB (--memory-limit / DZSIM_MEMORY_LIMIT)`."""
    limit, source = budget()
    if need > limit:
        knob = KNOB if source == ENV else f"{source}; set {KNOB}"
        raise DzsimError(f"{where}: {what} need about {size_text(need)}, over the memory budget of "
                         f"{size_text(limit)} ({knob})")
