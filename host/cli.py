"""The `dzsim` command line (SPEC §6; README, "Commands and reference")."""
from __future__ import annotations

import time

_IMPORTED = [time.perf_counter()]   # a new process's first command counts its imports from here (stage_wall_seconds)

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from host.errors import is_interrupt, noting_sigint  # noqa: E402
from microcode.errors import UserError  # noqa: E402


THREADS_HELP = "cores for the numba kernels (default: DZSIM_THREADS, else all); results do not depend on it"


class _Parser(argparse.ArgumentParser):
    """argparse with dzsim's error format: one line on stderr, exit status 2 (no usage block)."""

    def error(self, message):
        self.exit(2, f"dzsim: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="dzsim", description="Double Z Item Buffer simulator (Uselton 1991): "
                                "volume rendering of curvilinear and unstructured grids by depth peeling.")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (_render_parser, _simulate_parser, _ordering_parser, _report_parser, _bench_parser, _sweep_parser,
                _layers_parser, _gallery_parser):
        add(sub)
    from host.rtl_cmd import add_parser as add_rtl
    add_rtl(sub)
    return p


def _fidelity(levels: tuple[str, ...]):
    """--fidelity's type: one of `levels`, or sampled[:E] (E checked by hwsim.sampled.parse_target)."""
    def check(text: str) -> str:
        name, colon, option = text.partition(":")
        if name == "sampled":
            if colon:
                from hwsim.sampled import parse_target
                try:
                    parse_target(option)
                except UserError as e:
                    raise argparse.ArgumentTypeError(str(e)) from None
            return text
        if text not in levels:
            raise argparse.ArgumentTypeError(f"invalid choice {text!r} (choose from {', '.join(levels)}, sampled[:E])")
        return text
    return check


SAMPLED_HELP = ("sampled[:E]: the cycle level on a sample of the passes, the rest estimated from their exact counts, "
                "to a 95 %% interval of half-width E of the cycles (default 0.01; in the stats' `sampled`)")


def _scene_arg(p) -> None:
    p.add_argument("scene", nargs="?", help="scene TOML (omit for the built-in default scene)")
    _memory_arg(p)


def _memory_arg(p) -> None:
    p.add_argument("--memory-limit", metavar="SIZE", help="memory budget, e.g. 8G, 512M or bytes (default: "
                   "$DZSIM_MEMORY_LIMIT, else the memory available to the process); see docs/outputs.md")


def _hardware_args(p, hw_help="hardware preset or TOML (default: the scene's [hardware] or ws1991)") -> None:
    p.add_argument("--hw", help=hw_help)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="hardware override")


def _render_parser(sub) -> None:
    r = sub.add_parser("render", help="render a scene to an EXR image (the exact fast path unless --fidelity)")
    _scene_arg(r)
    r.add_argument("-o", "--output", required=True, help="output image, .exr")
    r.add_argument("--stats", help="write stats JSON here")
    r.add_argument("--layers", help="write one EXR per pass (id, z) into this new folder")
    r.add_argument("--png", nargs="?", const="", help="also write a PNG preview (default: OUTPUT with .png)")
    r.add_argument("--background", default="0.32,0.34,0.43", metavar="COLOUR",
                   help="--png / --figure background: R,G,B in [0, 1], a colour name or #rrggbb (default "
                   "0.32,0.34,0.43, ParaView's dark grey); none: straight (un-premultiplied) alpha")
    r.add_argument("--figure", help="also write a captioned figure (image, transfer-function colour bar), .png")
    r.add_argument("--method", choices=("peel", "raycast"), default="peel",
                   help="peel: the Double Z Item Buffer; raycast: the reference ray caster")
    r.add_argument("--fidelity", type=_fidelity(("exact", "functional", "layers", "analytic", "cycle", "rtl", "auto")),
                   default="exact",
                   help="exact (default): the cheapest level whose image is the literal peel's bit for bit (layers: "
                        "one sort per pixel, for the double-Z programs; else functional); functional: the literal "
                        "pass-by-pass peel; layers, analytic, cycle, rtl (small scenes); auto; or " + SAMPLED_HELP)
    _hardware_args(r)
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.add_argument("--threads", help=THREADS_HELP)


def _simulate_parser(sub) -> None:
    s = sub.add_parser("simulate", help="cycle-level simulation of a scene: passes, cycles, polys/s, stalls")
    _scene_arg(s)
    _hardware_args(s)
    s.add_argument("--stats", required=True, help="write stats JSON here")
    s.add_argument("-o", "--output", help="also write the image, .exr")
    s.add_argument("--fidelity", type=_fidelity(("analytic", "cycle", "rtl", "auto")), default="cycle",
                   help="cycle (default), analytic, rtl (small scenes), auto: the cheapest level within --tolerance, "
                        "or " + SAMPLED_HELP)
    s.add_argument("--tolerance", type=float, default=0.05,
                   help="auto: largest relative error of cycles against the cycle level (default 0.05)")
    s.add_argument("--trace", action="append", default=[], metavar="OUT",
                   help="write a pipeline trace of one pass: .vcd (GTKWave, Surfer) or .json (Perfetto, "
                        "chrome://tracing); may be given twice")
    s.add_argument("--trace-pass", type=int, default=0, metavar="K", help="pass to trace (default 0)")
    s.add_argument("--trace-cycles", default="0:20000", metavar="A:B",
                   help="clocks A to B-1 of the pass (default 0:20000; at most 200,000 clocks)")
    s.add_argument("--jobs", type=int, help="cycle and sampled levels: passes simulated on this many threads at "
                   "once (default: all cores; 1 = one after another)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="cycle and sampled levels: simulate the passes on a Dask "
                   "cluster (distributed scheduler address)")
    s.add_argument("--quiet", action="store_true", help="no progress line")
    s.add_argument("--threads", help=THREADS_HELP)


def _ordering_parser(sub) -> None:
    o = sub.add_parser("ordering", help="the paper's claim: Double Z ordering time vs ray-casting cell stepping")
    _scene_arg(o)
    _hardware_args(o, "hardware preset or TOML")
    o.add_argument("--cpu", help="CPU cost model preset or TOML (default cpu1991)")
    o.add_argument("--fidelity", choices=("analytic", "cycle"), default="analytic")
    o.add_argument("--json", help="write the comparison here")


def _report_parser(sub) -> None:
    rp = sub.add_parser("report", help="write a throughput report to perf_reports/NAME/ (Markdown, PNG, CSV)")
    _memory_arg(rp)
    rp.add_argument("--name", default="report", help="report folder name under --out (default: report)")
    rp.add_argument("--out", default="perf_reports", help="parent folder (default: perf_reports)")
    rp.add_argument("--size", type=int, default=128, help="image size for the data-set sections (default 128)")
    rp.add_argument("--quick", action="store_true", help="fewer points per section (a smoke run)")
    rp.add_argument("--sections", default="", help="comma-separated section numbers to run (default: all)")


def _bench_parser(sub) -> None:
    b = sub.add_parser("bench", help="time the simulator on Blunt Fin; writes perf_reports/bench/")
    _memory_arg(b)
    b.add_argument("--sizes", default="256,512", help="image sizes, comma separated (default 256,512)")
    b.add_argument("--fidelity", default="functional", help="comma separated: functional,analytic,cycle")
    b.add_argument("--out", default="perf_reports/bench", help="output folder")
    b.add_argument("--repeat", type=int, default=3, help="renders per size and fidelity; the fastest is reported "
                   "with the median beside it (default 3)")
    b.add_argument("--threads", help=THREADS_HELP)
    b.add_argument("--peer", choices=("vtk",), help="also render the scene with VTK's unstructured-grid ray caster "
                   "(the optional extra .[peers]) and write the time ratio")


def _sweep_parser(sub) -> None:
    w = sub.add_parser("sweep", help="run a sweep file's points in parallel into one CSV (resumable)")
    _memory_arg(w)
    w.add_argument("sweep", help="sweep TOML (see docs/sweeps.md)")
    w.add_argument("--jobs", type=int, help="local worker processes (default: all cores; 1 = in this process)")
    w.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster (distributed scheduler address)")
    w.add_argument("--out", help="CSV path (default: NAME.csv beside the sweep file); journal: OUT with .jsonl")
    w.add_argument("--retry-errors", action="store_true", help="run again the journal's points that failed")
    w.add_argument("--quiet", action="store_true", help="no progress bar")


def _layers_parser(sub) -> None:
    lay = sub.add_parser("layers", help="pictures of a render --layers DIR: depth images, depth complexity")
    lay.add_argument("dir", help="a folder written by dzsim render --layers DIR")
    lay.add_argument("--figure", required=True, help="write the figure here, .png")
    lay.add_argument("--first", type=int, default=8, help="layers in the mosaic (default 8)")


def _gallery_parser(sub) -> None:
    g = sub.add_parser("gallery", help="render the example scenes of the shared data sets to small PNGs")
    _memory_arg(g)
    g.add_argument("dir", help="output folder (created, with its parents, if absent)")
    g.add_argument("--size", type=int, default=256, help="longer image side in pixels, aspect kept (default 256)")
    g.add_argument("--background", default="0.32,0.34,0.43", metavar="COLOUR", help="as for render")


def _sweep(args) -> int:
    from host.studies.sweep import run_sweep
    r = run_sweep(args.sweep, jobs=args.jobs, scheduler=args.scheduler, out=args.out, quiet=args.quiet,
                  retry_errors=args.retry_errors)
    print(f"dzsim: {r.csv}: {r.points} points ({r.ran} run, {r.skipped} from the journal, {r.errors} with errors"
          f"{f', {r.missing} not run' if r.missing else ''}), {r.seconds:.1f} s", file=sys.stderr)
    return 1 if r.missing else 0


def _bench(args) -> int:
    from host.studies.bench import run_bench
    from host.errors import DzsimError
    try:
        sizes = tuple(int(s) for s in args.sizes.split(","))
    except ValueError:
        raise DzsimError(f"--sizes {args.sizes!r}: expected comma-separated integers") from None
    for s in sizes:
        if not 8 <= s <= 2048:
            raise DzsimError(f"--sizes {args.sizes!r}: size {s} should be between 8 and 2048 pixels")
    fids = tuple(args.fidelity.split(","))
    for f in fids:
        if f not in ("functional", "functional-raster", "analytic", "cycle"):
            raise DzsimError(f"--fidelity {f!r}: expected functional, analytic or cycle")
    fids = tuple(dict.fromkeys(("functional", "functional-raster") + fids))
    if not 1 <= args.repeat <= 100:
        raise DzsimError(f"--repeat {args.repeat}: expected 1 to 100")
    result = run_bench(sizes, fids, args.out, args.repeat, args.peer)
    for r in result["rows"]:
        print(f"{r['size']}x{r['size']} {r['fidelity']:>10} {r['threads']} thread(s): {r['passes']} passes, "
              f"{r['fragments']:,} fragments, "
              f"{r['fragments_per_second'] / 1e6:.1f} M fragments/s (median of {r['repeats']}: "
              f"{r['fragments_per_second_median'] / 1e6:.1f} M), wall {r['wall_seconds']:.3f} s"
              + (f", {r['speedup_over_one_thread']:.2f}x one thread" if "speedup_over_one_thread" in r else ""))
    for c in result["commands"]:
        kernel = (f", {c['ratio_to_kernel']:.2f}x the in-process {c['kernel_seconds']:.3f} s"
                  if "kernel_seconds" in c else "")
        functional = (f"; {c['ratio_to_functional_render_median']:.2f}x render --fidelity functional (medians)"
                      if "ratio_to_functional_render_median" in c else "")
        print(f"{c['size']}x{c['size']} {c['command']} (new process): {c['seconds']:.3f} s (median "
              f"{c['seconds_median']:.3f}){kernel}{functional}")
    for v in result["peers"]:
        print(f"{v['size']}x{v['size']} vtk: first {v['first_seconds']:.3f} s, warm {v['warm_seconds']:.3f} s "
              f"(median {v['warm_seconds_median']:.3f}); dzsim exact {v['dzsim_exact_seconds']:.3f} s (median "
              f"{v['dzsim_exact_seconds_median']:.3f}) = {v['ratio_dzsim_to_vtk_warm']:.2f}x VTK warm "
              f"(medians: {v['ratio_dzsim_to_vtk_warm_median']:.2f}x, "
              f"median per round: {v['ratio_per_round_median']:.2f}x); "
              f"dzsim warm {v['dzsim_warm_seconds']:.3f} s (median {v['dzsim_warm_seconds_median']:.3f}) = "
              f"{v['ratio_warm_to_vtk_warm']:.2f}x VTK warm (medians: {v['ratio_warm_to_vtk_warm_median']:.2f}x, "
              f"median per round: {v['ratio_warm_per_round_median']:.2f}x)")
    return 0


def _hw_inputs(hw) -> list:
    """--hw when it names a file: an input no output may replace."""
    return [hw] if hw and Path(hw).is_file() else []


def _ordering(args) -> int:
    from host.studies.ordering import check_ordering_scene, describe, load_cpu, ordering_comparison
    from host.render.output import OutputSet, write_json
    from host.scene.scene import load_scene, scene_inputs
    with OutputSet(inputs=[args.scene, args.cpu if args.cpu and Path(args.cpu).is_file() else None,
                           *_hw_inputs(args.hw)]) as outs:
        js = outs.file(args.json, ".json", "--json")
        scene = load_scene(args.scene)
        outs.protect(*scene_inputs(scene))
        check_ordering_scene(scene)
        r = ordering_comparison(scene, args.hw, args.set, args.fidelity, load_cpu(args.cpu))
        if js is not None:
            write_json(js, r)
    print(describe(r))
    return 0


def _report(args) -> int:
    from host.errors import DzsimError
    from host.studies.report import SECTIONS, run_report
    try:
        only = tuple(int(x) for x in args.sections.split(",") if x.strip())
    except ValueError:
        raise DzsimError(f"--sections {args.sections!r}: expected comma-separated section numbers") from None
    for n in only:
        if not 1 <= n <= len(SECTIONS):
            raise DzsimError(f"--sections {args.sections!r}: section {n} does not exist; sections are 1 to "
                             f"{len(SECTIONS)}")
    name = args.name
    if not name or "/" in name or "\\" in name or name.startswith(".") or name != name.strip():
        raise DzsimError(f"--name {name!r}: expected a plain folder name (no '/', not starting with '.')")
    if not 16 <= args.size <= 2048:
        raise DzsimError(f"--size {args.size}: expected 16 to 2048 pixels")
    path = run_report(name, args.out, args.size, args.quick, only)
    print(f"dzsim: {path / 'report.md'}", file=sys.stderr)
    return 0


def _render(args) -> int:
    from host.render.output import OutputSet, parse_background
    from host.render.run import run_scene, write_outputs
    from host.scene.scene import load_scene, scene_inputs
    png = None
    if args.png is not None:
        png = args.png or str(Path(args.output).with_suffix(".png"))
    background = parse_background(args.background)
    with OutputSet(inputs=[args.scene, *_hw_inputs(args.hw)]) as outs:
        exr = outs.file(args.output, ".exr", "-o")
        stats_path = outs.file(args.stats, ".json", "--stats")
        png_path = outs.file(png, ".png", "--png")
        figure = outs.file(args.figure, ".png", "--figure")
        layers = outs.folder(args.layers, "--layers")
        scene = load_scene(args.scene)
        outs.protect(*scene_inputs(scene))
        before = time.perf_counter() - args.started
        image, stats = run_scene(scene, method=args.method, fidelity=args.fidelity, hw=args.hw, overrides=args.set,
                                 layers_dir=layers, progress=False if args.quiet else None)
        stats["stage_wall_seconds"]["load"] += before
        write_outputs(image, stats, exr, stats_path, png_path, background, figure)
    tr = stats.get("scene", {}).get("transfer", {})
    rng = (f", range [{tr['range'][0]:.4g}, {tr['range'][1]:.4g}] ({tr['range_from']})"
           if "range_from" in tr else "")
    print(f"dzsim: {args.output}: {stats.get('passes', 1)} pass(es), {stats.get('faces', 0):,} faces, "
          f"{stats['wall_seconds']:.2f} s{rng}", file=sys.stderr)
    return 0


def _layers(args) -> int:
    from host.errors import DzsimError
    from host.render.figures import depth_complexity, layers_figure, read_layers
    from host.render.output import OutputSet, save_figure
    if not 1 <= args.first <= 64:
        raise DzsimError(f"--first {args.first}: expected 1 to 64 layers")
    with OutputSet(inputs=[args.dir]) as outs:
        figure = outs.file(args.figure, ".png", "--figure")
        ids, z = read_layers(args.dir)
        save_figure(figure, layers_figure(ids, z, args.first, Path(args.dir).name))
    dc = depth_complexity(ids)
    print(f"dzsim: {args.figure}: {ids.shape[0]} passes, depth complexity max {int(dc.max())}, "
          f"mean {dc[dc > 0].mean() if dc.any() else 0:.2f} over {int((dc > 0).sum()):,} covered pixels",
          file=sys.stderr)
    return 0


def _gallery(args) -> int:
    from host.studies.gallery import run_gallery
    from host.render.output import parse_background
    for path, line in run_gallery(args.dir, args.size, parse_background(args.background)):
        print(f"dzsim: {path}: {line}", file=sys.stderr)
    return 0


def _simulate(args) -> int:
    from host.errors import DzsimError
    from host.render.output import OutputSet
    from host.render.run import run_scene, write_outputs
    from host.render.report_text import summary
    from host.scene.scene import load_scene, scene_inputs
    from host.render.passes import check_jobs
    from host.render.traces import recorded, trace_request, write_trace
    if not 0 <= args.tolerance <= 1e6:
        raise DzsimError(f"--tolerance {args.tolerance}: expected a relative error from 0 to 1e6")
    request = trace_request(args.trace, args.trace_pass, args.trace_cycles)
    check_jobs(args.jobs)
    with OutputSet(inputs=[args.scene, *_hw_inputs(args.hw)]) as outs:
        exr = outs.file(args.output, ".exr", "-o")
        stats_path = outs.file(args.stats, ".json", "--stats")
        traces = [(outs.file(p, Path(p).suffix.lower(), "--trace"), Path(p).suffix.lower()[1:]) for p in args.trace]
        scene = load_scene(args.scene)
        outs.protect(*scene_inputs(scene))
        before = time.perf_counter() - args.started
        image, stats = run_scene(scene, fidelity=args.fidelity, hw=args.hw, overrides=args.set,
                                 progress=False if args.quiet else None, timed=True, tolerance=args.tolerance,
                                 trace=request, jobs=args.jobs, scheduler=args.scheduler)
        stats["stage_wall_seconds"]["load"] += before
        if request is not None:
            trace = recorded(request, stats["passes"])
            stats["trace"] = dict(trace.summary(), files=list(args.trace))
        write_outputs(image, stats, exr, stats_path)
        written = [write_trace(trace, tmp, kind) for tmp, kind in traces]
    for path, n in zip(args.trace, written):
        print(f"dzsim: {path}: pass {trace.pass_index}, clocks {trace.first:,}-{trace.last:,} of "
              f"{trace.pass_cycles:,}, {n:,} changes/events", file=sys.stderr)
    print(summary(stats))
    return 0


def _rtl(args) -> int:
    from host.rtl_cmd import main as rtl_main
    return rtl_main(args)


def main(argv=None) -> int:
    """The `dzsim` command: returns the exit status (0 done, 1 sweep points not run, 2 user error, 130 Ctrl-C)."""
    started = _IMPORTED.pop() if _IMPORTED else time.perf_counter()
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:             # argparse: --help (0) or a usage error (2, one line printed)
        return e.code if isinstance(e.code, int) else 2
    args.started = started
    from host.compiling import compile_notice
    try:
        if hasattr(args, "threads"):
            from host.threads import set_threads
            set_threads(args.threads)
        from host.budget import memory_limit
        with noting_sigint(), memory_limit(getattr(args, "memory_limit", None)), \
                compile_notice(False if getattr(args, "quiet", False) else None):
            return _command(args)
    except UserError as e:
        print(f"dzsim: error: {e}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Exception) as e:        # outputs were discarded by their OutputSet
        if not is_interrupt(e):
            raise
        print("dzsim: interrupted", file=sys.stderr)
        return 130


def _command(args) -> int:
    return {"render": _render, "simulate": _simulate, "bench": _bench, "sweep": _sweep, "ordering": _ordering,
            "report": _report, "layers": _layers, "gallery": _gallery, "rtl": _rtl}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
