"""Hostile inputs for tests/test_hostile.py: generated cases, each a command line and the files it needs.

A case is valid input (`ok`: exit 0 and its `outputs` written) or not (exit 2, one line on stderr
naming the problem, nothing written or changed).  `cases()` is deterministic; the families are
named after issue 9 §3.  Paths in `args` and `files` are relative to the case's folder, which
the runner makes the working directory.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from hwsim.config import RANGES, load_config

TINY = '[grid]\nsynthetic = "warped_box"\ndims = [3, 3, 3]\n[camera]\nwidth = 16\nheight = 12\n'
SCENE = {"s.toml": TINY}
FIFO, FOLDER = object(), object()          # special file contents: a named pipe, a folder


@dataclass
class Case:
    id: str
    family: str
    args: list[str]
    files: dict = field(default_factory=lambda: dict(SCENE))
    ok: bool = False                        # valid input: exit 0 and every `outputs` path written
    outputs: tuple[str, ...] = ()
    expect: str = ""                        # a substring of the one-line error
    sub: bool = False                       # run in a subprocess (a possible hang, memory, a signal)
    sparse: dict = field(default_factory=dict)      # name -> (header bytes, total size): a sparse file
    read_only: tuple[str, ...] = ()         # folders made read-only (skipped when running as root)
    slow: bool = False                      # only in the fuzz run
    env: dict = field(default_factory=dict)         # environment variables for a subprocess case


def _render(*extra, scene="s.toml"):
    return ["render", scene, "-o", "out/o.exr", "--quiet", *extra]


def output_paths() -> list[Case]:
    out = []
    long_ok = "n" * 248 + ".exr"            # a legal 252-byte name: its temporary name must still fit
    out.append(Case("long_name_ok", "output paths", ["render", "s.toml", "-o", f"out/{long_ok}", "--quiet"],
                    ok=True, outputs=(f"out/{long_ok}",)))
    out.append(Case("name_too_long", "output paths", ["render", "s.toml", "-o", "out/" + "n" * 300 + ".exr"],
                    expect="at most 255"))
    out.append(Case("folder_as_o", "output paths", ["render", "s.toml", "-o", "out/d.exr"],
                    files={**SCENE, "out/d.exr": FOLDER}, expect="existing folder"))
    out.append(Case("folder_as_stats", "output paths", _render("--stats", "out/d.json"),
                    files={**SCENE, "out/d.json": FOLDER}, expect="existing folder"))
    out.append(Case("folder_as_png", "output paths", _render("--png", "out/d.png"),
                    files={**SCENE, "out/d.png": FOLDER}, expect="existing folder"))
    out.append(Case("layers_same_as_o", "output paths", _render("--layers", "out/o.exr"), expect="same path"))
    out.append(Case("stats_same_via_dots", "output paths", _render("--layers", "out/../out/o.exr"),
                    expect="same path"))
    out.append(Case("overwrite_scene", "output paths", ["render", "in.exr", "-o", "in.exr"],
                    files={"in.exr": TINY}, expect="overwrite the input"))
    out.append(Case("overwrite_grid", "output paths", ["render", "g.toml", "-o", "grid.exr"],
                    files={"g.toml": '[grid]\nfile = "grid.exr"\n', "grid.exr": b"\0" * 64},
                    expect="overwrite the input"))
    out.append(Case("overwrite_hw", "output paths", _render("--hw", "out/h.json", "--stats", "out/h.json"),
                    files={**SCENE, "out/h.json": 'base = "ws1991"\n'}, expect="overwrite the input"))
    out.append(Case("overwrite_program", "output paths",
                    ["render", "p.toml", "-o", "out/o.exr", "--stats", "prog.json"],
                    files={"p.toml": TINY + '[render]\nprogram = "prog.json"\n', "prog.json": "x"},
                    expect="overwrite the input"))
    out.append(Case("overwrite_scene_hard_link", "output paths", ["render", "s.toml", "-o", "out/o.exr"],
                    files={**SCENE, "out/o.exr": ("link", "s.toml")}, expect="overwrite the input"))
    out.append(Case("overwrite_scene_symlink", "output paths", ["render", "s.toml", "-o", "out/o.exr"],
                    files={**SCENE, "out/o.exr": ("symlink", "../s.toml")}, expect="overwrite the input"))
    out.append(Case("missing_folder", "output paths", ["render", "s.toml", "-o", "nope/o.exr"],
                    expect="does not exist"))
    out.append(Case("parent_is_file", "output paths", ["render", "s.toml", "-o", "s.toml/o.exr"],
                    expect="not a folder"))
    out.append(Case("proc_folder", "output paths", ["render", "s.toml", "-o", "/proc/dzsim_o.exr"],
                    expect="cannot write"))
    out.append(Case("read_only_folder", "output paths", ["render", "s.toml", "-o", "ro/o.exr"],
                    files={**SCENE, "ro": FOLDER}, read_only=("ro",), expect="cannot write"))
    out.append(Case("layers_not_empty", "output paths", _render("--layers", "out/L"),
                    files={**SCENE, "out/L/keep.txt": "x"}, expect="not empty"))
    out.append(Case("layers_is_file", "output paths", _render("--layers", "out/L"),
                    files={**SCENE, "out/L": "x"}, expect="existing file"))
    out.append(Case("all_outputs_ok", "output paths", _render("--stats", "out/s.json", "--png", "--layers", "out/L"),
                    ok=True, outputs=("out/o.exr", "out/o.png", "out/s.json", "out/L/pass_000.exr")))
    out.append(Case("replace_existing_ok", "output paths", _render("--stats", "out/s.json"),
                    files={**SCENE, "out/o.exr": b"old", "out/s.json": "{}"}, ok=True,
                    outputs=("out/o.exr", "out/s.json")))
    out.append(Case("wrong_suffix", "output paths", ["render", "s.toml", "-o", "out/o.png"], expect=".exr"))
    out.append(Case("png_wrong_suffix", "output paths", _render("--png", "out/o.jpg"), expect=".png"))
    # a late failure (a scene error found only when the grid loads) leaves none of the outputs
    bad_late = '[grid]\nfile = "g.bin"\n[camera]\nwidth = 8\nheight = 8\n'
    out.append(Case("late_error_nothing_written", "output paths",
                    ["render", "b.toml", "-o", "out/o.exr", "--stats", "out/s.json", "--png", "--layers", "out/L"],
                    files={"b.toml": bad_late, "g.bin": b"\x00\x01" * 7}, expect="g.bin"))
    for cmd in ("simulate", "ordering"):
        flag = {"simulate": "--stats", "ordering": "--json"}[cmd]
        out.append(Case(f"{cmd}_folder_as_output", "output paths", [cmd, "s.toml", flag, "out/d.json"],
                        files={**SCENE, "out/d.json": FOLDER}, expect="existing folder"))
        out.append(Case(f"{cmd}_missing_folder", "output paths", [cmd, "s.toml", flag, "nope/x.json"],
                        expect="does not exist"))
        out.append(Case(f"{cmd}_overwrite_scene", "output paths", [cmd, "s.json", flag, "s.json"],
                        files={"s.json": TINY}, expect="overwrite the input"))
    out.append(Case("simulate_ok", "output paths", ["simulate", "s.toml", "--stats", "out/s.json", "-o", "out/o.exr",
                                                     "--quiet"], ok=True, outputs=("out/s.json", "out/o.exr")))
    out.append(Case("sweep_out_folder", "output paths", ["sweep", "w.toml", "--out", "out/d.csv", "--jobs", "1"],
                    files={**SCENE, "w.toml": 'scenes = ["s.toml"]\n', "out/d.csv": FOLDER}, expect="existing folder"))
    out.append(Case("sweep_out_suffix", "output paths", ["sweep", "w.toml", "--out", "out/d.txt", "--jobs", "1"],
                    files={**SCENE, "w.toml": 'scenes = ["s.toml"]\n'}, expect=".csv"))
    return out


BAD_BYTES = {"ff": b"\xff\xfe", "lone_continuation": b"\x80", "latin1": "café".encode("latin-1"),
             "truncated_utf8": b"\xe2\x82", "utf16": "name = 1\n".encode("utf-16")}


def non_utf8() -> list[Case]:
    out = []
    for tag, junk in BAD_BYTES.items():
        toml = b'# ' + junk + b'\nbase = "ws1991"\n'
        out.append(Case(f"hardware_{tag}", "non-UTF-8", _render("--hw", "h.toml"),
                        files={**SCENE, "h.toml": toml}, expect="not UTF-8"))
        out.append(Case(f"scene_{tag}", "non-UTF-8", _render(scene="bad.toml"),
                        files={"bad.toml": TINY.encode() + b"# " + junk + b"\n"}, expect="not UTF-8"))
        out.append(Case(f"program_{tag}", "non-UTF-8", _render(scene="p.toml"),
                        files={"p.toml": TINY + '[render]\nprogram = "p.mc"\n', "p.mc": b"; " + junk + b"\n"},
                        expect="not UTF-8"))
        out.append(Case(f"cpu_{tag}", "non-UTF-8", ["ordering", "s.toml", "--cpu", "c.toml"],
                        files={**SCENE, "c.toml": b"# " + junk + b"\nflops_per_second = 1e6\n"}, expect="not UTF-8"))
        out.append(Case(f"sweep_file_{tag}", "non-UTF-8", ["sweep", "w.toml", "--jobs", "1", "--quiet"],
                        files={**SCENE, "w.toml": b'scenes = ["s.toml"]\n# ' + junk + b"\n"}, expect="not UTF-8"))
        out.append(Case(f"sweep_journal_{tag}", "non-UTF-8", ["sweep", "w.toml", "--jobs", "1", "--quiet"],
                        files={**SCENE, "w.toml": 'scenes = ["s.toml"]\n', "w.jsonl": b'{"key": "' + junk + b'"}\n'},
                        expect="not UTF-8"))
    return out


def base_only() -> list[Case]:
    out = []
    for preset in ("ws1991", "ws1991_microcoded", "modern"):
        files = {**SCENE, "h.toml": f'base = "{preset}"\n'}
        out.append(Case(f"base_{preset}_simulate", "base only",
                        ["simulate", "s.toml", "--hw", "h.toml", "--stats", "out/s.json", "--quiet"],
                        files=files, ok=True, outputs=("out/s.json",)))
        out.append(Case(f"base_{preset}_render", "base only", _render("--hw", "h.toml", "--fidelity", "analytic"),
                        files=files, ok=True, outputs=("out/o.exr",)))
    out.append(Case("base_unknown", "base only", _render("--hw", "h.toml"),
                    files={**SCENE, "h.toml": 'base = "cray"\n'}, expect="not a built-in preset"))
    out.append(Case("base_not_string", "base only", _render("--hw", "h.toml"), files={**SCENE, "h.toml": "base = 3\n"},
                    expect="not a built-in preset"))
    return out


BAD_NUMBERS = ("nan", "inf", "-inf", "-1", "1e300", "4611686018427387904", '"x"', "true", "[]")


def _numeric_keys() -> dict:
    return {k: v for k, v in load_config().flat().items() if isinstance(v, (int, float)) and not isinstance(v, bool)}


def hardware_values() -> list[Case]:
    """Every numeric hardware key with every bad value (by --set), and a hardware file for each key."""
    out = []
    for key, default in _numeric_keys().items():
        for raw in BAD_NUMBERS:
            out.append(Case(f"set_{key}={raw}", "hardware values",
                            ["simulate", "s.toml", "--stats", "out/s.json", "--quiet", "--set", f"{key}={raw}"],
                            expect=key))
        lo, hi = RANGES[key]
        below = lo - 1 if isinstance(default, int) else (lo / 2 if lo > 0 else -1e-9)
        above = hi + 1 if isinstance(default, int) else hi * 2
        for tag, raw in (("below", below), ("above", above)):
            out.append(Case(f"set_{key}_{tag}_range", "hardware values",
                            ["simulate", "s.toml", "--stats", "out/s.json", "--quiet", "--set", f"{key}={raw!r}"],
                            expect=f"{key} = "))
        block, _, name = key.partition(".")
        out.append(Case(f"file_{key}=nan", "hardware values", _render("--hw", "h.toml"),
                        files={**SCENE, "h.toml": f"[{block}]\n{name} = nan\n" if block and name else f"{key} = nan\n"},
                        expect=key))
    return out


def hardware_extremes() -> list[Case]:
    """Valid extremes (each key at the ends of its range) simulate at the cycle level, finite and in time."""
    out = []
    for key, default in _numeric_keys().items():
        lo, hi = RANGES[key]
        for tag, v in (("lo", lo), ("hi", hi)):
            raw = repr(int(v) if isinstance(default, int) else float(v))
            if key == "host.triangle_bytes" and tag == "lo":
                raw = "0"
            extra = ["--set", "memory.id_bits=32"] if key == "memory.id_bits" and tag == "lo" else []
            if key == "memory.id_bits" and tag == "lo":
                continue                                # 8-bit ids cannot number the tiny grid's faces
            out.append(Case(f"extreme_{key}_{tag}", "hardware extremes",
                            ["simulate", "s.toml", "--stats", "out/s.json", "--quiet", "--set", f"{key}={raw}", *extra],
                            ok=True, outputs=("out/s.json",), sub=tag == "hi",
                            slow=tag == "hi" or key.startswith("zunit")))
    out.append(Case("extreme_bus_slowest_cycle", "hardware extremes",
                    ["simulate", "s.toml", "--stats", "out/s.json", "--quiet", "--set", "host.bus_bytes_per_s=1000",
                     "--set", "host.triangle_bytes=4096", "--set", "host.display_list=false"],
                    expect="host.bus_bytes_per_s = 1000", sub=True))
    out.append(Case("extreme_memory_clocks_cycle", "hardware extremes",
                    ["simulate", "s.toml", "--stats", "out/s.json", "--quiet", "--hw", "ws1991_microcoded",
                     "--set", "microcode.clock_hz=1e12", "--set", "memory.read_ns=1e3"],
                    expect="memory.read_ns takes", sub=True))
    out.append(Case("extreme_memory_analytic_ok", "hardware extremes",
                    ["simulate", "s.toml", "--stats", "out/s.json", "--quiet", "--set", "memory.read_ns=1e6",
                     "--fidelity", "analytic"], ok=True, outputs=("out/s.json",)))
    out.append(Case("id_bits_8_overflow", "hardware extremes",
                    ["simulate", "b.toml", "--stats", "out/s.json", "--quiet", "--set", "memory.id_bits=8"],
                    files={"b.toml": TINY.replace("[3, 3, 3]", "[8, 8, 8]")}, expect="8-bit id buffer"))
    return out


CPU_KEYS = ("flops_per_second", "flops_per_exit_test", "flops_per_reentry_test", "flops_per_interpolation",
            "flops_per_segment", "flops_per_layer_decode")


def cpu_values() -> list[Case]:
    out = []
    for key in CPU_KEYS:
        for raw in ("nan", "inf", "-1", "1e300", '"fast"', "true"):
            out.append(Case(f"cpu_{key}={raw}", "CPU values", ["ordering", "s.toml", "--cpu", "c.toml"],
                            files={**SCENE, "c.toml": f"{key} = {raw}\n"}, expect=key))
    out.append(Case("cpu_unknown_key", "CPU values", ["ordering", "s.toml", "--cpu", "c.toml"],
                    files={**SCENE, "c.toml": "mips = 3\n"}, expect="unknown key"))
    out.append(Case("cpu_missing", "CPU values", ["ordering", "s.toml", "--cpu", "nope.toml"], expect="not found"))
    out.append(Case("cpu_partial_ok", "CPU values", ["ordering", "s.toml", "--cpu", "c.toml", "--json", "out/o.json"],
                    files={**SCENE, "c.toml": "flops_per_second = 1e7\n"}, ok=True, outputs=("out/o.json",)))
    return out


def _scene_with(table: str, body: str) -> str:
    """TINY with [table] replaced by `body` lines."""
    parts = {"grid": '[grid]\nsynthetic = "warped_box"\ndims = [3, 3, 3]\n',
             "camera": "[camera]\nwidth = 16\nheight = 12\n"}
    if table in parts:
        parts[table] = body
        return "".join(parts.values())
    return "".join(parts.values()) + body


def scene_shapes() -> list[Case]:
    out = []
    for table in ("grid", "camera", "transfer", "render", "hardware", "grids", "surfaces", "primitives"):
        for raw in ('""', "[]", "1", "true", "[1, 2]"):
            text = f"{table} = {raw}\n" + (TINY if table not in ("grid", "camera") else
                                           ('[grid]\nsynthetic = "warped_box"\n' if table == "camera" else
                                            "[camera]\nwidth = 8\n"))
            empty = raw == "[]" and table in ("surfaces", "primitives")      # no surfaces: a valid scene
            out.append(Case(f"table_{table}={raw}", "scene shapes", _render(scene="x.toml"), files={"x.toml": text},
                            expect=table, ok=empty, outputs=("out/o.exr",) if empty else ()))
    deep = 100_000
    out.append(Case("deep_array", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": TINY + "[render]\nz_bits = " + "[" * deep + "]" * deep + "\n"}, expect="nested"))
    out.append(Case("deep_inline_table", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": TINY + "[render]\nz_bits = " + "{a = " * 50_000 + "1" + "}" * 50_000 + "\n"},
                    expect="x.toml"))
    out.append(Case("deep_hw_override", "scene shapes", _render("--set", "memory.banks_x=" + "[" * 20000 + "]" * 20000),
                    expect="memory.banks_x"))
    render_bad = {"z_bits": ("24.0", "24.5", '"24"', "0", "-24", "true", "[24]"), "order": ('"sideways"', "1"),
                  "thickness": ('"thin"', "[]"), "depth_margin": ("-1.0", "1e308", "nan", "inf", '"x"'),
                  "subpixel_bits": ("3", "17", "16.0", "-1", '"16"'), "program": ('"nope.mc"', "3", "[]"),
                  "transparency": ('"optimized"', '"half"', "1"), "discard_irrelevant": ('"yes"', "1")}
    for key, raws in render_bad.items():
        for raw in raws:
            out.append(Case(f"render_{key}={raw}", "scene shapes", _render(scene="x.toml"),
                            files={"x.toml": TINY + f"[render]\n{key} = {raw}\n"}, expect=key))
    camera_bad = {"width": ("0", "-1", "8193", "1e9", "16.0", '"16"', "4611686018427387904"),
                  "height": ("0", "-5", "100000"), "fov": ("0.0", "180.0", "nan", "-inf", "1e308"),
                  "elevation": ("91.0", "-90.5", "nan"), "azimuth": ("nan", "inf", "1e300"),
                  "projection": ('"fisheye"', "0")}
    for key, raws in camera_bad.items():
        for raw in raws:
            body = "[camera]\nwidth = 16\nheight = 12\n".replace(f"{key} = ", f"#{key} = ") + f"{key} = {raw}\n"
            out.append(Case(f"camera_{key}={raw}", "scene shapes", _render(scene="x.toml"),
                            files={"x.toml": _scene_with("camera", body)}, expect=key))
    out.append(Case("camera_pixels_over_limit", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": _scene_with("camera", "[camera]\nwidth = 8192\nheight = 8192\n")},
                    expect="67,108,864 pixels need about"))
    transfer_bad = {"points": ("[[0, 1e308, 0, 0, 1], [1, 1, 1, 1, 1]]", "[[0, 0, 0, 0, 1e308], [1, 1, 1, 1, 1]]",
                               "[[0, -1, 0, 0, 1], [1, 1, 1, 1, 1]]", "[[0, nan, 0, 0, 1]]", "[[0, 0, 0, 0, -1]]",
                               "[[0.5, 0, 0, 0, 1], [0.2, 0, 0, 0, 1]]", "[[0, 0, 0]]", "[]", '"ramp"',
                               "[[2, 0, 0, 0, 1]]"),
                    "range": ("[1.0, 0.0]", "[nan, 1.0]", "[-1e308, 1e308]", "[0, inf]", "[0]", '"auto"')}
    for key, raws in transfer_bad.items():
        for raw in raws:
            out.append(Case(f"transfer_{key}={raw}", "scene shapes", _render(scene="x.toml"),
                            files={"x.toml": TINY + f"[transfer]\n{key} = {raw}\n"}, expect=key))
    grid_bad = {"dims": ("[256, 256, 256]", "[2, 2, 1]", "[3, 3]", "[1e9, 3, 3]", "[3.0, 3, 3]",
                         "[4611686018427387904, 2, 2]", "[-3, 3, 3]"),
                "warp": ("nan", "1.0", '"x"'), "synthetic": ('"teapot"', "1")}
    for key, raws in grid_bad.items():
        for raw in raws:
            body = f'[grid]\nsynthetic = "warped_box"\n{key} = {raw}\n'.replace('synthetic = "warped_box"\nsynthetic',
                                                                                 "synthetic")
            out.append(Case(f"grid_{key}={raw}", "scene shapes", _render(scene="x.toml"),
                            files={"x.toml": _scene_with("grid", body)}, expect=key if key != "synthetic" else "grid"))
    soup = '[grid]\nsynthetic = "triangle_soup"\n'
    for key, raw in (("count", "1000000000"), ("count", "0"), ("pixels", "1e308"), ("pixels", "nan"), ("seed", "-1")):
        out.append(Case(f"soup_{key}={raw}", "scene shapes", _render(scene="x.toml"),
                        files={"x.toml": _scene_with("grid", soup + f"{key} = {raw}\n")}, expect=key))
    out.append(Case("surface_first_id=2097152_ok", "scene shapes", _render(scene="x.toml"),      # within 24 bits
                    files={"x.toml": '[[surfaces]]\nsynthetic = "box"\nfirst_id = 2097152\n[camera]\nwidth = 8\n'},
                    ok=True, outputs=("out/o.exr",)))
    for raw in ("4294967295", "4294967296", "0", "-1", "1.5"):
        out.append(Case(f"surface_first_id={raw}", "scene shapes", _render(scene="x.toml"),
                        files={"x.toml": f'[[surfaces]]\nsynthetic = "box"\nfirst_id = {raw}\n[camera]\nwidth = 8\n'},
                        expect="first_id"))
    out.append(Case("surface_first_id_over_id_buffer", "scene shapes", _render("--set", "memory.id_bits=16",
                                                                               scene="x.toml"),
                    files={"x.toml": '[[surfaces]]\nsynthetic = "box"\nfirst_id = 2000000\n[camera]\nwidth = 8\n'},
                    expect="16-bit id buffer"))
    out.append(Case("primitive_first_id_huge", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": '[[primitives]]\nshape = "cylinder"\nstart = [0, 0, 0]\nend = [0, 0, 1]\n'
                                     'radius = 0.5\nfirst_id = 4294967295\n[camera]\nwidth = 8\n'},
                    expect="first_id"))
    out.append(Case("optimized_with_grid", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": TINY + '[render]\ntransparency = "optimized"\n'}, expect="optimized"))
    out.append(Case("optimized_polygons_ok", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": '[[surfaces]]\nsynthetic = "box"\nopacity = 0.5\n'
                                     '[camera]\nwidth = 12\nheight = 8\n'
                                     '[render]\ntransparency = "optimized"\n'}, ok=True, outputs=("out/o.exr",)))
    out.append(Case("many_grids_over_limit", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": '[[grids]]\nsynthetic = "warped_box"\ndims = [2, 2, 2]\n' * 5000}, expect="4,096"))
    out.append(Case("hardware_config_not_string", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": TINY + "[hardware]\nconfig = 3\n"}, expect="config"))
    out.append(Case("unknown_top_table", "scene shapes", _render(scene="x.toml"),
                    files={"x.toml": TINY + "[lights]\nn = 1\n"}, expect="lights"))
    return out


def memory_and_files() -> list[Case]:
    out = []
    out.append(Case("scene_dev_zero", "memory", ["render", "/dev/zero", "-o", "out/o.exr"], expect="not a regular file",
                    sub=True))
    out.append(Case("scene_fifo", "memory", ["render", "f.toml", "-o", "out/o.exr"], files={"f.toml": FIFO},
                    expect="not a regular file", sub=True))
    out.append(Case("scene_folder", "memory", ["render", "d.toml", "-o", "out/o.exr"], files={"d.toml": FOLDER},
                    expect="folder"))
    out.append(Case("hw_fifo", "memory", _render("--hw", "h.toml"), files={**SCENE, "h.toml": FIFO},
                    expect="not a regular file", sub=True))
    out.append(Case("program_dev_zero", "memory", _render(scene="p.toml"),
                    files={"p.toml": TINY + '[render]\nprogram = "/dev/zero"\n'}, expect="program", sub=True))
    out.append(Case("sweep_fifo", "memory", ["sweep", "w.toml"], files={"w.toml": FIFO}, expect="not a regular file",
                    sub=True))
    out.append(Case("scene_sparse_huge", "memory", ["render", "big.toml", "-o", "out/o.exr"],
                    files={}, sparse={"big.toml": (b"[grid]\n", 6 << 30)}, expect="at most"))
    header = b"".join(int(v).to_bytes(4, "big") for v in (1000, 1000, 1000))
    out.append(Case("plot3d_header_huge", "memory", _render(scene="g.toml"),
                    files={"g.toml": '[grid]\nfile = "big.xyz"\n'},
                    sparse={"big.xyz": (header, 12 + 12 * 1000 ** 3)}, expect="nodes", sub=True))
    out.append(Case("plot3d_sparse_mismatch", "memory", _render(scene="g.toml"),
                    files={"g.toml": '[grid]\nfile = "big.xyz"\n'},
                    sparse={"big.xyz": (b"".join(int(v).to_bytes(4, "big") for v in (3, 3, 3)), 6 << 30)},
                    expect="big.xyz", sub=True))
    out.append(Case("dims_allowed_max_memory", "memory", _render(scene="x.toml"),
                    files={"x.toml": _scene_with("grid", '[grid]\nsynthetic = "warped_box"\ndims = [256, 256, 256]\n')},
                    expect="dims", sub=True))
    out.append(Case("image_allowed_max_memory", "memory", _render(scene="x.toml"),
                    files={"x.toml": _scene_with("camera", "[camera]\nwidth = 8192\nheight = 8192\n")},
                    expect="pixels", sub=True))
    out.append(Case("first_id_allowed_max_memory", "memory", _render(scene="x.toml"),
                    files={"x.toml": '[[surfaces]]\nsynthetic = "box"\nfirst_id = 2097140\n[camera]\nwidth = 8\n'},
                    ok=True, outputs=("out/o.exr",), sub=True))
    box160 = b"".join(int(v).to_bytes(4, "big") for v in (160, 160, 160))
    out.append(Case("plot3d_160_cubed_over_budget", "memory", _render("--memory-limit", "1G", scene="g.toml"),
                    files={"g.toml": '[grid]\nfile = "big.xyz"\n'}, sparse={"big.xyz": (box160, 12 + 12 * 160 ** 3)},
                    expect="the header's 4,096,000 nodes need about 8.0 GiB, over the memory budget of 1.0 GiB "
                           "(--memory-limit / DZSIM_MEMORY_LIMIT)"))
    out.append(Case("synthetic_100_cubed_over_budget", "memory", _render("--memory-limit", "512M", scene="x.toml"),
                    files={"x.toml": _scene_with("grid", '[grid]\nsynthetic = "warped_box"\ndims = [100, 100, 100]\n')},
                    expect="dims = [100, 100, 100]: 1,000,000 nodes need about 2.0 GiB, over the memory budget of "
                           "512.0 MiB"))
    out.append(Case("soup_over_budget", "memory", _render("--memory-limit", "100M", scene="x.toml"),
                    files={"x.toml": _scene_with("grid", '[grid]\nsynthetic = "triangle_soup"\ncount = 1000000\n')},
                    expect="count = 1,000,000 triangles"))
    out.append(Case("pixels_over_budget", "memory", _render("--memory-limit", "100M", scene="x.toml"),
                    files={"x.toml": _scene_with("camera", "[camera]\nwidth = 1024\nheight = 1024\n")},
                    expect="1,048,576 pixels need about 250.0 MiB, over the memory budget of 100.0 MiB"))
    stack = ('[grid]\nsynthetic = "warped_box"\ndims = [2, 2, 400]\n'
             '[camera]\nwidth = 128\nheight = 128\nelevation = 90.0\n')
    out.append(Case("layer_lists_over_budget", "memory", _render("--memory-limit", "16M", scene="x.toml"),
                    files={"x.toml": stack},
                    expect="x.toml: 4,380,800 fragment slots of the layer lists need about 33.4 MiB"))
    out.append(Case("layer_lists_within_budget_ok", "memory", _render("--memory-limit", "64M", scene="x.toml"),
                    files={"x.toml": stack}, ok=True, outputs=("out/o.exr",)))
    out.append(Case("memory_limit_ok", "memory", _render("--memory-limit", "8G"), ok=True, outputs=("out/o.exr",)))
    out.append(Case("memory_limit_bytes_ok", "memory", ["simulate", "s.toml", "--stats", "out/s.json", "--quiet",
                                                        "--memory-limit", "1500000000"], ok=True,
                    outputs=("out/s.json",)))
    for raw in ("x", "0", "-1", "1e3", "8Q", "", "nan", "99999999T"):
        out.append(Case(f"memory_limit={raw!r}", "memory", _render("--memory-limit", raw), expect="--memory-limit"))
    for raw in ("lots", "0", "-5G"):
        out.append(Case(f"memory_limit_env={raw!r}", "memory", ["render", "s.toml", "-o", "out/o.exr"],
                        env={"DZSIM_MEMORY_LIMIT": raw}, expect="DZSIM_MEMORY_LIMIT", sub=True))
    for raw in ("10000", "0", "-1", "x", "1e3"):
        out.append(Case(f"sweep_jobs={raw}", "memory", ["sweep", "w.toml", "--jobs", raw, "--quiet"],
                        files={**SCENE, "w.toml": 'scenes = ["s.toml"]\n'}, expect="--jobs"))
    return out


GOOD_PROGRAM = ".name mine\n.order front_to_back\nrdz zb ; rdp pz ; step\nclt c0, z, zb ; cgt c1, z, pz\n" \
               "and c2, c0, c1\nwrz c2 ; wri c2 ; mod c2\n"
BAD_PROGRAMS = {
    "empty": ("", "no micro-instructions"), "comments_only": ("# nothing\n", "no micro-instructions"),
    "unknown_op": ("rdz zb ; jmp c0\n", "unknown op"), "operands": ("rdz zb, pz\n", "operand"),
    "no_rdz": ("rdp pz ; step\ncgt c0, z, pz\nwrz c0\n", "never reads Z_buffer"),
    "bad_register": ("rdz c9\n", "operand"), "directive": (".speed 9\nrdz zb\n", "unknown directive"),
    "same_word_clash": ("rdz zb ; clt c0, z, zb\n", "same word"),
    "order_mismatch": (GOOD_PROGRAM.replace("front_to_back", "back_to_front"), "order"),
    "too_many_words": ("rdz zb ; step\n" * 100_000, "at most 256"),
    "one_huge_line": ("rdz zb" + " ; step" * 100_000 + "\n", "at most 32"),
    "never_stops_peeling": ("rdz zb ; rdp pz ; step\nclt c0, z, zb\nwrz c0 ; wri c0 ; mod c0\n", "still writing"),
}


def programs() -> list[Case]:
    out = []
    scene = TINY + '[render]\nprogram = "p.mc"\n'
    for tag, (text, expect) in BAD_PROGRAMS.items():
        out.append(Case(f"program_{tag}", "programs", _render(scene="p.toml"), files={"p.toml": scene, "p.mc": text},
                        expect=expect))
    out.append(Case("program_ok_cycle", "programs", ["simulate", "p.toml", "--stats", "out/s.json", "--quiet"],
                    files={"p.toml": scene, "p.mc": GOOD_PROGRAM}, ok=True, outputs=("out/s.json",)))
    out.append(Case("program_missing", "programs", _render(scene="p.toml"), files={"p.toml": scene},
                    expect="p.mc"))
    out.append(Case("program_is_folder", "programs", _render(scene="p.toml"), files={"p.toml": scene, "p.mc": FOLDER},
                    expect="p.mc"))
    return out


def commands() -> list[Case]:
    out = []
    poly = {"p.toml": '[[surfaces]]\nsynthetic = "box"\nopacity = 0.5\n[camera]\nwidth = 12\nheight = 8\n'}
    out.append(Case("ordering_polygon_scene", "commands", ["ordering", "p.toml"], files=poly, expect="one grid"))
    out.append(Case("sweep_polygon_scene_ok", "commands", ["sweep", "w.toml", "--jobs", "1", "--quiet"],
                    files={**poly, "w.toml": 'scenes = ["p.toml"]\n'}, ok=True, outputs=("w.csv",)))
    out.append(Case("sweep_polygon_grid_knob", "commands", ["sweep", "w.toml", "--jobs", "1", "--quiet"],
                    files={**poly, "w.toml": 'scenes = ["p.toml"]\n[vary]\n"grid.dims" = [[3, 3, 3]]\n'}, ok=True,
                    outputs=("w.csv",)))
    for raw in ("0", "-1", "x", "100000", "", "256,-3"):
        out.append(Case(f"bench_sizes={raw!r}", "commands", ["bench", "--sizes", raw, "--out", "out/b"],
                        expect="--sizes"))
    out.append(Case("bench_repeat_0", "commands", ["bench", "--sizes", "16", "--repeat", "0", "--out", "out/b"],
                    expect="--repeat"))
    out.append(Case("bench_out_is_file", "commands", ["bench", "--sizes", "16", "--repeat", "1", "--out", "s.toml/b"],
                    expect="not a folder"))
    out.append(Case("report_out_existing_file", "commands", ["report", "--out", "s.toml", "--sections", "1"],
                    expect="not a folder"))
    for raw in ("../../x", "a/b", ".hidden", "", ".."):
        out.append(Case(f"report_name={raw!r}", "commands", ["report", "--out", "out", "--name", raw], expect="--name"))
    for raw in ("99", "0", "-1", "x", "1,99"):
        out.append(Case(f"report_sections={raw}", "commands", ["report", "--out", "out", "--sections", raw],
                        expect="--sections"))
    out.append(Case("report_size_0", "commands", ["report", "--out", "out", "--size", "0"], expect="--size"))
    argv_bad = {"no_command": [], "unknown_command": ["paint"], "render_no_o": ["render", "s.toml"],
                "bad_choice": ["render", "s.toml", "-o", "out/o.exr", "--fidelity", "fastest"],
                "jobs_not_int": ["sweep", "w.toml", "--jobs", "many"],
                "tolerance_not_float": ["simulate", "s.toml", "--stats", "out/s.json", "--tolerance", "tiny"],
                "unknown_flag": ["render", "s.toml", "-o", "out/o.exr", "--colour"],
                "size_not_int": ["report", "--size", "big"], "extra_positional": ["render", "a", "b", "-o", "o.exr"]}
    for tag, argv in argv_bad.items():
        out.append(Case(f"argparse_{tag}", "commands", argv, expect="dzsim"))
    for raw in ("nan", "-1", "inf"):
        out.append(Case(f"tolerance={raw}", "commands",
                        ["simulate", "s.toml", "--stats", "out/s.json", "--tolerance", raw], expect="--tolerance"))
    out.append(Case("set_without_equals", "commands", _render("--set", "memory.banks_x"), expect="key=value"))
    out.append(Case("set_unknown_key", "commands", _render("--set", "memory.banks=3"), expect="unknown hardware key"))
    out.append(Case("hw_unknown_preset", "commands", _render("--hw", "cray"), expect="cray"))
    out.append(Case("scene_missing", "commands", ["render", "none.toml", "-o", "out/o.exr"], expect="none.toml"))
    return out


def _plot3d(n: int = 4, bad: bytes | None = None) -> bytes:
    """A whole-file, big-endian, 4-byte n^3 PLOT3D grid of unit cells; `bad` replaces node 5's x bytes (a bit
    flip or a byte-order mix-up)."""
    import numpy as np
    k, j, i = np.meshgrid(*(np.arange(n),) * 3, indexing="ij")
    reals = np.concatenate([i.ravel(), j.ravel(), k.ravel()]).astype(">f4")
    data = bytearray(np.array([n, n, n], ">i4").tobytes() + reals.tobytes())
    if bad is not None:
        data[12 + 4 * 5:12 + 4 * 6] = bad
    return bytes(data)


def _plot3d_q(n: int = 4, bad: bytes | None = None) -> bytes:
    """The solution file for `_plot3d(n)`: a 4-real header, then 5 unit fields; `bad` replaces field 1 at node 5."""
    import numpy as np
    data = bytearray(np.array([n, n, n], ">i4").tobytes() + np.ones(4 + 5 * n ** 3, ">f4").tobytes())
    if bad is not None:
        data[12 + 16 + 4 * 5:12 + 16 + 4 * 6] = bad
    return bytes(data)


SNAN, QNAN, INF = (bytes.fromhex(h) for h in ("7f800001", "ffc00000", "7f800000"))    # big-endian float32
BOX5 = '[grid]\nsynthetic = "warped_box"\ndims = [5, 5, 5]\n{extra}[camera]\nwidth = 16\nheight = 12\n'
HUGE_TRANSFER = TINY + "[transfer]\npoints = [\n" + "[0.5, 0.5, 0.5, 0.5, 0.5],\n" * 1_500_000 + "]\n"


def numeric_extremes() -> list[Case]:
    """Issue 18 item 4: coordinates beyond float64's comfortable range, IBLANK values beyond int32, NaN and Inf
    bit patterns in PLOT3D files (no numpy warning may reach stderr), and text files too large to parse."""
    out = []
    for tag, extra, expect in (("scale_1e300", "scale = 1e300\n", "at most 1e+100 in magnitude"),
                               ("scale_1e-300", "scale = 1e-300\n", "at least 1e-100"),
                               ("translate_1e308", "translate = [1e308, 0, 0]\n", "translate"),
                               ("translate_after_scale", "scale = 1e99\ntranslate = [1e100, 0, 0]\n",
                                "after scale = 1e+99 and translate = [1e+100, 0.0, 0.0]")):
        out.append(Case(f"grid_{tag}", "numeric extremes", _render(scene="x.toml"),
                        files={"x.toml": BOX5.format(extra=extra)}, expect=expect, sub=True))
    out.append(Case("grid_scale_1e90_ok", "numeric extremes", _render(scene="x.toml"),
                    files={"x.toml": BOX5.format(extra="scale = 1e90\ntranslate = [-1e90, 0, 0]\n")}, ok=True,
                    outputs=("out/o.exr",), sub=True))
    out.append(Case("primitive_start_1e300", "numeric extremes", _render(scene="x.toml"),
                    files={"x.toml": '[[primitives]]\nshape = "cylinder"\nstart = [1e300, 0, 0]\nend = [0, 0, 1]\n'
                                     'radius = 1.0\n[camera]\nwidth = 8\n'}, expect="start"))
    out.append(Case("sphere_radius_1e300", "numeric extremes", _render(scene="x.toml"),
                    files={"x.toml": '[[surfaces]]\nsynthetic = "sphere"\nradius = 1e300\n[camera]\nwidth = 8\n'},
                    expect="radius"))
    iblank_scene = '[[grids]]\nfile = "g.bin"\niblank = "ib.npy"\n[camera]\nwidth = 8\nheight = 8\n'
    for tag, values in (("1e20", "1e20"), ("inf", "inf"), ("nan", "nan"), ("minus_1e10", "-1e10")):
        out.append(Case(f"iblank_npy_{tag}", "numeric extremes", _render(scene="b.toml"),
                        files={"b.toml": iblank_scene, "g.bin": _plot3d(), "ib.npy": _npy(float(values), 64)},
                        expect="iblank", sub=True))
    out.append(Case("iblank_npy_int_ok", "numeric extremes", _render(scene="b.toml"),
                    files={"b.toml": iblank_scene, "g.bin": _plot3d(), "ib.npy": _npy(-7.0, 64)}, ok=True,
                    outputs=("out/o.exr",), sub=True))
    grid_scene = '[grid]\nfile = "g.bin"\n{q}[camera]\nwidth = 8\nheight = 8\n'
    for tag, grid, q, expect in (("xyz_snan", _plot3d(bad=SNAN), None, "non-finite coordinate"),
                                 ("xyz_inf", _plot3d(bad=INF), None, "non-finite coordinate"),
                                 ("q_snan", _plot3d(), _plot3d_q(bad=SNAN), "non-finite solution value"),
                                 ("xyz_quiet_nan", _plot3d(bad=QNAN), None, "non-finite coordinate"),
                                 ("q_inf", _plot3d(), _plot3d_q(bad=INF), "non-finite solution value")):
        files = {"g.toml": grid_scene.format(q='q = "g.q"\n' if q else ""), "g.bin": grid}
        if q:
            files["g.q"] = q
        out.append(Case(f"plot3d_{tag}", "numeric extremes", _render(scene="g.toml"), files=files, expect=expect,
                        sub=True))
    out.append(Case("scene_1_5M_transfer_rows", "numeric extremes", _render(scene="big.toml"),
                    files={"big.toml": HUGE_TRANSFER},
                    expect=f"big.toml: the scene file is {len(HUGE_TRANSFER):,} bytes; at most"))
    out.append(Case("sweep_file_oversized", "numeric extremes", ["sweep", "w.toml", "--jobs", "1", "--quiet"],
                    files={**SCENE, "w.toml": 'scenes = ["s.toml"]\n' + "# padding\n" * 2_000_000},
                    expect="the sweep file is 20,000,020 bytes"))
    out.append(Case("hw_file_oversized", "numeric extremes", _render("--hw", "h.toml"),
                    files={**SCENE, "h.toml": 'base = "ws1991"\n' + "# padding\n" * 2_000_000},
                    expect="the hardware config is 20,000,016 bytes"))
    return out


def _npy(value: float, n: int) -> bytes:
    """A .npy file of n float64 copies of value."""
    import io

    import numpy as np
    buf = io.BytesIO()
    np.save(buf, np.full(n, value))
    return buf.getvalue()


def all_cases() -> list[Case]:
    cases = (output_paths() + non_utf8() + base_only() + hardware_values() + hardware_extremes() + cpu_values()
             + scene_shapes() + memory_and_files() + programs() + commands() + numeric_extremes())
    ids = [c.id for c in cases]
    assert len(ids) == len(set(ids)), [i for i in ids if ids.count(i) > 1]
    return cases


def is_finite_json(x) -> bool:
    if isinstance(x, float):
        return math.isfinite(x)
    if isinstance(x, dict):
        return all(is_finite_json(v) for v in x.values())
    if isinstance(x, list):
        return all(is_finite_json(v) for v in x)
    return True
