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


from host.geometry.loaders import data_dir  # noqa: E402  (the shared data folder: $DZSIM_DATA or ../shared/data)
from host.render.output import psnr  # noqa: E402,F401
from host.geometry.plot3d import write_plot3d  # noqa: E402,F401
from host.geometry.synthetic import box_nodes  # noqa: E402,F401


def require_data(relpath: str) -> Path:
    """Path of a data file under data_dir(); skips the calling test when it is absent."""
    path = data_dir() / relpath
    if not path.is_file():
        if os.environ.get("DZSIM_REQUIRE_DATA") == "1":
            pytest.fail(f"data file {path} not found and DZSIM_REQUIRE_DATA=1 (CI must not skip)")
        pytest.skip(f"data file {path} not found (set DZSIM_DATA to the shared data folder)")
    return path


# The shared data sets as scene [grid] tables (absolute paths under data_dir()).
DATA_GRIDS = {
    "bluntfin": ("bluntfin/bluntfinxyz.bin", "bluntfin/bluntfinq.bin", "density"),
    "combustor": ("combustor/combxyz.bin", "combustor/combq.bin", "density"),
    "oxygen_post": ("oxygen_post/postxyz.bin", "oxygen_post/postq.bin", "velocity_magnitude"),
    "post_tets": ("oxygen_post/post.vtk", None, "Pressure"),
    "tetramesh": ("tets/tetraMesh.vtk", None, "scalars"),
}


def data_scene(name: str, camera: dict | None = None, render: dict | None = None, transfer: str = "") -> str:
    """Scene TOML text for a shared data set; skips the test when the data is absent."""
    xyz, q, scalar = DATA_GRIDS[name]
    grid = f'[grid]\nfile = "{require_data(xyz)}"\nscalar = "{scalar}"\n'
    if q:
        grid += f'q = "{require_data(q)}"\n'
    return grid + _tables(camera, render) + transfer


def synthetic_scene(name: str, keys: str = "", camera: dict | None = None, render: dict | None = None) -> str:
    return f'[grid]\nsynthetic = "{name}"\n{keys}\n' + _tables(camera, render)


def _toml(v):
    return f'"{v}"' if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else repr(v)


def _tables(camera, render) -> str:
    out = ""
    for title, table in (("camera", camera), ("render", render)):
        if table:
            out += f"[{title}]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in table.items())
    return out



ALL_DATA = tuple(DATA_GRIDS)


