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


DEFAULT_BACKGROUND = (0.32, 0.34, 0.43)      # ParaView's default background colour


def parse_background(text: str, what: str = "--background") -> tuple[float, float, float] | None:
    """A colour 'R,G,B' (each in [0, 1]), a matplotlib colour name or '#rrggbb'; 'none' (straight alpha) -> None."""
    from matplotlib.colors import to_rgb
    t = text.strip()
    if t.lower() in ("none", "transparent"):
        return None
    if "," in t:
        try:
            rgb = tuple(float(x) for x in t.split(","))
        except ValueError:
            rgb = ()
        if len(rgb) != 3 or not all(0.0 <= x <= 1.0 for x in rgb):
            raise DzsimError(f"{what} {text!r}: expected R,G,B with each in [0, 1], a colour name, #rrggbb or none")
        return rgb
    try:
        return tuple(float(x) for x in to_rgb(t))
    except ValueError:
        raise DzsimError(f"{what} {text!r}: expected R,G,B with each in [0, 1], a colour name (white, black, ...), "
                         f"#rrggbb or none") from None


def over_background(rgba: np.ndarray, background) -> np.ndarray:
    """Premultiplied RGBA (H, W, 4) -> colour over an opaque background (H, W, 3): C + (1 - A) background."""
    rgba = np.asarray(rgba, np.float64)
    return rgba[..., :3] + (1.0 - rgba[..., 3:]) * np.asarray(background, np.float64)


def preview_pixels(rgba: np.ndarray, background=DEFAULT_BACKGROUND) -> np.ndarray:
    """8-bit preview pixels: (H, W, 3) over `background`, or (H, W, 4) straight alpha when it is None.

    The values are the image's own, rounded to 1/255 with no gamma curve: the transfer function's
    colours (matplotlib's colormaps are sRGB) are display colours, as in ParaView and VTK.
    """
    rgba = np.asarray(rgba, np.float64)
    if background is None:
        a = rgba[..., 3:]
        rgb = np.divide(rgba[..., :3], a, out=np.zeros_like(rgba[..., :3]), where=a > 0)
        img = np.concatenate([rgb, a], axis=-1)
    else:
        img = over_background(rgba, background)
    return np.round(np.clip(img, 0.0, 1.0) * 255.0).astype(np.uint8)


def write_png(path, rgba: np.ndarray, background=DEFAULT_BACKGROUND) -> None:
    """PNG preview (`preview_pixels`): opaque RGB over `background`, or RGBA straight alpha when it is None.

    Written with Pillow (matplotlib's own PNG writer), which keeps RGB as RGB; matplotlib's imsave
    would add an alpha channel.
    """
    from PIL import Image
    img = preview_pixels(rgba, background)
    with atomic_path(path, ".png") as tmp:
        Image.fromarray(img).save(tmp, format="PNG")      # uint8 (H, W, 3) is RGB, (H, W, 4) RGBA


def save_figure(path, fig) -> None:
    """A matplotlib Figure (Agg canvas) to a PNG, atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    FigureCanvasAgg(fig)
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, format="png", facecolor=fig.get_facecolor())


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
