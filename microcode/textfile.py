"""Reading a user's text file (a program, a TOML scene, hardware, CPU or sweep file) safely.

A user file must be a regular file (not a folder, a FIFO or /dev/zero: those would block or
read forever) of at most `MAX_TEXT_BYTES`, in UTF-8.  TOML that is nested too deeply for the
parser is an error like any other.  Every problem is the caller's `UserError` subclass with
a one-line message naming the file.
"""
from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

from microcode.errors import UserError

# 16 MiB: a scene's largest table, 65,536 transfer points at full float precision, is 6.5 MiB; grids and
# other data live in their own files.  The size is checked before a byte is parsed.
MAX_TEXT_BYTES = 16 << 20


def regular_file_size(path: str | Path, what: str, error: type[UserError] = UserError,
                      missing: str | None = None) -> int:
    """The size in bytes of `path`, which must be a regular file (stat only: a FIFO is never opened).
    `missing` replaces the message "WHAT not found"."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{path}: {missing or what + ' not found'}") from None
    except OSError as e:
        raise error(f"{path}: cannot read the {what} ({e.strerror or e})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path}: the {what} is a folder; expected a file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: the {what} is not a regular file (a device, FIFO or socket); expected a file")
    return st.st_size


def read_text(path: str | Path, what: str, error: type[UserError] = UserError,
              max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file `path`; `what` ("scene file", ...) names it in messages."""
    path = Path(path)
    size = regular_file_size(path, what, error)
    if size > max_bytes:
        raise error(f"{path}: the {what} is {size:,} bytes; at most {max_bytes:,} bytes ({max_bytes / 2**20:g} MiB) "
                    f"expected")
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise error(f"{path}: cannot read the {what} ({e.strerror or e})") from None
    if len(data) > max_bytes:
        raise error(f"{path}: the {what} is over {max_bytes:,} bytes; at most {max_bytes:,} bytes expected")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise error(f"{path}: the {what} is not UTF-8 text (byte {data[e.start]:#04x} at line {line}); "
                    f"save it as UTF-8") from None


def parse_toml(text: str, where: str, error: type[UserError] = UserError) -> dict:
    """TOML text -> dict; invalid or too deeply nested TOML is `error` naming `where`."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{where}: not valid TOML ({e})") from None
    except RecursionError:
        raise error(f"{where}: not valid TOML here (arrays or tables nested too deeply for the parser)") from None


def load_toml(path: str | Path, what: str, error: type[UserError] = UserError) -> dict:
    """read_text + parse_toml."""
    return parse_toml(read_text(path, what, error), str(path), error)
