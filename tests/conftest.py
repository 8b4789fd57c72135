"""Shared test helpers: where the real data sets live."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

# Let the tests import `host`, `hwsim`, ... from the checkout without installing it.
_REPO = str(Path(__file__).resolve().parents[1])
if _REPO not in sys.path:
    sys.path.insert(0, _REPO)


def data_dir() -> Path:
    """The shared data folder: $DZSIM_DATA, else shared/data beside the repository."""
    env = os.environ.get("DZSIM_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"


def require_data(relpath: str) -> Path:
    """Path of a data file under data_dir(); skips the calling test when it is absent."""
    path = data_dir() / relpath
    if not path.is_file():
        pytest.skip(f"data file {path} not found (set DZSIM_DATA to the shared data folder)")
    return path
