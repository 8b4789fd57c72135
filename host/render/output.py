"""Outputs (SPEC §6; docs/outputs.md): EXR images and layer dumps, PNG previews, stats JSON, CSV, report folders.

Every command writes every output through one `OutputSet`, so the outputs of a command appear
together or not at all: each is written to a temporary name in its destination folder, checked
before the work starts, and renamed into place only when the whole command succeeds.  The
`write_*` functions below write exactly the path they are given (an `OutputSet` temporary).
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import OpenEXR

from host.errors import DzsimError

_TEMP_STEM = 40          # characters of the final name kept in a temporary name (names stay legal)


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


class OutputSet:
    """All the outputs of one command, committed together.

    Usage::

        with OutputSet(inputs=[scene_path]) as outs:       # inputs: files no output may replace
            exr = outs.file(args.output, ".exr", "-o")     # -> temporary Path (None for a None path)
            stats = outs.file(args.stats, ".json", "--stats")
            layers = outs.folder(args.layers, "--layers")  # an empty temporary folder to fill
            outs.protect(*grid_files)                      # more inputs, once they are known
            ... the work ...
            write_image(exr, image)                        # always write the temporary path
            write_json(stats, data)
        # the block ends normally: every temporary is renamed onto its final name, in order.
        # an exception (DzsimError, KeyboardInterrupt, anything): every temporary is removed.

    `file` and `folder` create their temporary at once, in the destination folder, so every
    problem with an output path is a one-line `DzsimError` before any work: a missing or
    read-only folder, a folder where a file is wanted (or a non-empty folder where a new
    folder is wanted), a name longer than the file system allows, two outputs with one name,
    an output that would replace one of the inputs, a wrong suffix.  An existing file is
    replaced (an existing folder only with `folder(..., replace=True)`).  The renames at the
    end are the commit; a rename can fail only if the folder changes under the command (then
    the temporaries not yet renamed are removed and the error names the output).
    """

    def __init__(self, inputs=()):
        self._outputs: list[tuple[Path, Path, str, bool]] = []    # (final, temporary, what, is_folder)
        self._inputs: list[tuple[str, str]] = []                  # (real path, as given)
        self.protect(*inputs)

    # -- registering outputs

    def file(self, path, suffix: str | None = None, what: str = "output") -> Path | None:
        """A file output: returns the temporary path to write; `suffix` (".exr", ...) is required."""
        if path is None:
            return None
        final = self._check(path, what)
        if suffix is not None and final.suffix.lower() != suffix:
            raise DzsimError(f"{final}: {what} should be a {suffix} file")
        if final.is_dir():
            raise DzsimError(f"{final}: {what} is an existing folder; expected a file name")
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{final.stem[:_TEMP_STEM]}.", suffix=f".tmp{final.suffix}",
                                       dir=final.parent)
        except OSError as e:
            raise DzsimError(f"{final}: cannot write {what} in folder {final.parent} ({e.strerror or e})") from None
        os.close(fd)
        self._outputs.append((final, Path(tmp), what, False))
        return Path(tmp)

    def folder(self, path, what: str = "output folder", replace: bool = False) -> Path | None:
        """A folder output: returns an empty temporary folder to fill.  The final folder must not
        exist or be empty, unless `replace` (then an existing folder is replaced at commit)."""
        if path is None:
            return None
        final = self._check(path, what)
        if final.exists() and not final.is_dir():
            raise DzsimError(f"{final}: {what} is an existing file; expected a folder name")
        if final.is_dir() and not replace and any(final.iterdir()):
            raise DzsimError(f"{final}: {what} exists and is not empty")
        try:
            tmp = tempfile.mkdtemp(prefix=f".{final.name[:_TEMP_STEM]}.", suffix=".tmp", dir=final.parent)
        except OSError as e:
            raise DzsimError(f"{final}: cannot write {what} in folder {final.parent} ({e.strerror or e})") from None
        self._outputs.append((final, Path(tmp), what, True))
        return Path(tmp)

    def files_in(self, folder, names, what: str = "output folder") -> list[Path]:
        """Files `names` in `folder`, as temporary paths: each a `file` output when the folder exists,
        else all inside one new `folder` output (the folder appears with them)."""
        folder = Path(folder)
        if folder.is_dir():
            return [self.file(folder / n, Path(n).suffix, f"{what} {n}") for n in names]
        tmp = self.folder(folder, what)
        return [tmp / n for n in names]

    def protect(self, *paths) -> None:
        """Inputs of the command: an output naming one of them is an error (now or when added later)."""
        for p in paths:
            if p is None:
                continue
            real = os.path.realpath(p)
            self._inputs.append((real, str(p)))
            for final, _, what, _ in self._outputs:
                if os.path.realpath(final) == real or _same_file(real, final):
                    raise DzsimError(f"{final}: {what} would overwrite the input {p}; choose another name")

    def _check(self, path, what: str) -> Path:
        final = Path(path)
        if not final.name or final.name in (".", ".."):
            raise DzsimError(f"{path}: {what} should name a file or folder")
        limit = 255
        parent = final.parent
        if not parent.exists():
            raise DzsimError(f"{final}: output folder {parent} does not exist")
        if not parent.is_dir():
            raise DzsimError(f"{final}: {parent} is not a folder")
        try:
            limit = os.pathconf(parent, "PC_NAME_MAX")
        except (OSError, ValueError, AttributeError):
            pass
        if len(os.fsencode(final.name)) > limit:
            raise DzsimError(f"{final.name[:40]}...: {what} name is {len(os.fsencode(final.name))} bytes long; "
                             f"the file system allows at most {limit}")
        real = os.path.realpath(final)
        for other, _, other_what, _ in self._outputs:
            if os.path.realpath(other) == real:
                raise DzsimError(f"{final}: {what} names the same path as {other_what}; choose another name")
        for inp, given in self._inputs:
            if inp == real or _same_file(inp, final):
                raise DzsimError(f"{final}: {what} would overwrite the input {given}; choose another name")
        return final

    # -- commit / discard

    def __enter__(self) -> "OutputSet":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False

    def commit(self) -> None:
        umask = _umask()
        pending = list(self._outputs)
        try:
            while pending:
                final, tmp, what, is_folder = pending[0]
                if is_folder:
                    os.chmod(tmp, 0o777 & ~umask)          # mkdtemp makes 0700
                    old = None
                    if final.is_dir():
                        old = Path(tempfile.mkdtemp(prefix=f".{final.name[:_TEMP_STEM]}.", suffix=".old",
                                                    dir=final.parent))
                        os.replace(final, old / "x")
                    os.replace(tmp, final)
                    if old is not None:
                        shutil.rmtree(old, ignore_errors=True)
                else:
                    os.chmod(tmp, 0o666 & ~umask)          # mkstemp makes 0600
                    os.replace(tmp, final)
                pending.pop(0)
        except OSError as e:
            self._outputs = pending
            self.discard()
            raise DzsimError(f"{pending[0][0]}: cannot write {pending[0][2]} ({e.strerror or e})") from None
        self._outputs = []

    def discard(self) -> None:
        for _, tmp, _, is_folder in self._outputs:
            if is_folder:
                shutil.rmtree(tmp, ignore_errors=True)
            elif os.path.lexists(tmp):
                os.unlink(tmp)
        self._outputs = []


def _same_file(a, b) -> bool:
    """Two existing paths of one file (a hard link too)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _write_exr(path, channels: dict) -> None:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, channels) as f:
        f.write(str(path))


def write_image(path, rgba: np.ndarray) -> None:
    """(H, W, 4) premultiplied RGBA -> float32 R, G, B, A channels, scanline, ZIP."""
    rgba = np.asarray(rgba, np.float32)
    if not np.all(np.isfinite(rgba)):
        raise DzsimError(f"{path}: the image holds non-finite pixels (a bug: please report it)")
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
    from matplotlib.colors import to_rgb         # only for colour names: matplotlib takes 0.3 s to import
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
    Image.fromarray(preview_pixels(rgba, background)).save(path, format="PNG")   # uint8 (H, W, 3) RGB, (H, W, 4) RGBA


def save_figure(path, fig) -> None:
    """A matplotlib Figure (Agg canvas) to a PNG at `path` (an `OutputSet` temporary)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    FigureCanvasAgg(fig)
    fig.savefig(path, format="png", facecolor=fig.get_facecolor())


def psnr(a, b) -> float:
    """Peak signal-to-noise ratio in dB of two images with peak 1 (inf when identical)."""
    mse = float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * float(np.log10(1.0 / mse))


def write_json(path, data: dict) -> None:
    """Strict JSON (no NaN or Infinity); a non-finite number is a DzsimError naming its key."""
    bad = _non_finite(data)
    if bad is not None:
        key, value = bad
        raise DzsimError(f"{path}: {key} = {value} is not a finite number; nothing written "
                         f"(a hardware or scene value beyond its range?)")
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2, sort_keys=False, default=_jsonable, allow_nan=False)
        f.write("\n")


def _non_finite(x, key: str = "") -> tuple[str, float] | None:
    """(dotted key, value) of the first NaN or infinity in plain data, else None."""
    if isinstance(x, dict):
        items = x.items()
    elif isinstance(x, (list, tuple)):
        items = ((f"[{n}]", v) for n, v in enumerate(x))
    elif isinstance(x, np.ndarray):
        if x.dtype.kind in "fc" and not np.all(np.isfinite(x)):
            return key, float(x.ravel()[np.flatnonzero(~np.isfinite(x.ravel()))[0]])
        return None
    elif isinstance(x, (float, np.floating)) and not math.isfinite(x):
        return key, float(x)
    else:
        return None
    for k, v in items:
        sub = f"{key}{k}" if str(k).startswith("[") else (f"{key}.{k}" if key else str(k))
        found = _non_finite(v, sub)
        if found is not None:
            return found
    return None


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serializable: {type(x)}")
