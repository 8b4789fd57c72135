"""Outputs (SPEC §6): EXR images and layer dumps, PNG previews, stats JSON; all written atomically.

Every file is written to a temporary name in its destination folder and renamed into place,
so an error never leaves a partial file.
"""
from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import OpenEXR

from host.errors import DzsimError


@contextmanager
def atomic_path(path: str | Path, suffix: str = ""):
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds."""
    path = Path(path)
    if not path.parent.exists():
        raise DzsimError(f"{path}: output folder {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)          # mkstemp makes 0600; outputs get the usual permissions
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _write_exr(path, channels: dict) -> None:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)


def write_image(path, rgba: np.ndarray) -> None:
    """(H, W, 4) premultiplied RGBA -> float32 R, G, B, A channels, scanline, ZIP."""
    rgba = np.asarray(rgba, np.float32)
    _write_exr(path, {c: np.ascontiguousarray(rgba[..., n]) for n, c in enumerate("RGBA")})


def write_layer(path, ids: np.ndarray, z: np.ndarray) -> None:
    """One pass: UINT channel id (0 where none) and FLOAT channel z (normalized, 1 where none)."""
    _write_exr(path, {"id": np.ascontiguousarray(ids, np.uint32), "z": np.ascontiguousarray(z, np.float32)})


def read_exr(path) -> dict[str, np.ndarray]:
    """Channels of an EXR file by name (R, G, B, A split out of an RGBA group)."""
    with OpenEXR.File(str(path)) as f:
        out = {}
        for name, ch in f.channels().items():
            px = np.array(ch.pixels)
            if name == "RGBA":
                out.update({c: px[..., n] for n, c in enumerate("RGBA")})
            elif name == "RGB":
                out.update({c: px[..., n] for n, c in enumerate("RGB")})
            else:
                out[name] = px
        return out


def read_rgba(path) -> np.ndarray:
    ch = read_exr(path)
    return np.stack([ch[c] for c in "RGBA"], axis=-1)


def write_png(path, rgba: np.ndarray) -> None:
    """8-bit preview: premultiplied colour over black, sRGB-ish gamma 1/2.2, alpha kept."""
    from matplotlib.image import imsave
    rgba = np.clip(np.asarray(rgba, np.float64), 0.0, 1.0)
    img = np.concatenate([rgba[..., :3] ** (1 / 2.2), rgba[..., 3:]], axis=-1)
    with atomic_path(path, ".png") as tmp:
        imsave(tmp, img, format="png")


def psnr(a, b) -> float:
    """Peak signal-to-noise ratio in dB of two images with peak 1 (inf when identical)."""
    mse = float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * float(np.log10(1.0 / mse))


def write_json(path, data: dict) -> None:
    with atomic_path(path, ".json") as tmp:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=2, sort_keys=False, default=_jsonable)
            f.write("\n")


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serializable: {type(x)}")
