"""The `dzsim` command line (SPEC §6)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from microcode.errors import UserError


THREADS_HELP = "cores for the numba kernels (default: DZSIM_THREADS, else all); results do not depend on it"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dzsim", description="Double Z Item Buffer simulator (Uselton 1991): "
                                "volume rendering of curvilinear and unstructured grids by depth peeling.")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a scene to an EXR image (functional model unless --fidelity)")
    r.add_argument("scene", nargs="?", help="scene TOML (omit for the built-in default scene)")
    r.add_argument("-o", "--output", required=True, help="output image, .exr")
    r.add_argument("--stats", help="write stats JSON here")
    r.add_argument("--layers", help="write one EXR per pass (id, z) into this new folder")
    r.add_argument("--png", nargs="?", const="", help="also write a PNG preview (default: OUTPUT with .png)")
    r.add_argument("--method", choices=("peel", "raycast"), default="peel",
                   help="peel: the Double Z Item Buffer; raycast: the reference ray caster")
    r.add_argument("--fidelity", choices=("exact", "functional", "layers", "analytic", "cycle", "auto"),
                   default="exact",
                   help="exact (default): the cheapest level whose image is the literal peel's bit for bit (layers: "
                        "one sort per pixel, for the double-Z programs; else functional); functional: the literal "
                        "pass-by-pass peel; layers, analytic, cycle; or auto")
    r.add_argument("--hw", help="hardware preset or TOML (default: the scene's [hardware] or ws1991)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="hardware override")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.add_argument("--threads", help=THREADS_HELP)

    s = sub.add_parser("simulate", help="cycle-level simulation of a scene: passes, cycles, polys/s, stalls")
    s.add_argument("scene", nargs="?", help="scene TOML (omit for the built-in default scene)")
    s.add_argument("--hw", help="hardware preset or TOML (default: the scene's [hardware] or ws1991)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="hardware override")
    s.add_argument("--stats", required=True, help="write stats JSON here")
    s.add_argument("-o", "--output", help="also write the image, .exr")
    s.add_argument("--fidelity", choices=("analytic", "cycle", "auto"), default="cycle",
                   help="cycle (default), analytic, or auto: the cheapest level within --tolerance")
    s.add_argument("--tolerance", type=float, default=0.05,
                   help="auto: largest relative error of cycles against the cycle level (default 0.05)")
    s.add_argument("--quiet", action="store_true", help="no progress line")
    s.add_argument("--threads", help=THREADS_HELP)
    o = sub.add_parser("ordering", help="the paper's claim: Double Z ordering time vs ray-casting cell stepping")
    o.add_argument("scene", nargs="?", help="scene TOML (omit for the built-in default scene)")
    o.add_argument("--hw", help="hardware preset or TOML")
    o.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="hardware override")
    o.add_argument("--cpu", help="CPU cost model preset or TOML (default cpu1991)")
    o.add_argument("--fidelity", choices=("analytic", "cycle"), default="analytic")
    o.add_argument("--json", help="write the comparison here")

    rp = sub.add_parser("report", help="write a throughput report to perf_reports/NAME/ (Markdown, PNG, CSV)")
    rp.add_argument("--name", default="report", help="report folder name under --out (default: report)")
    rp.add_argument("--out", default="perf_reports", help="parent folder (default: perf_reports)")
    rp.add_argument("--size", type=int, default=128, help="image size for the data-set sections (default 128)")
    rp.add_argument("--quick", action="store_true", help="fewer points per section (a smoke run)")
    rp.add_argument("--sections", default="", help="comma-separated section numbers to run (default: all)")

    b = sub.add_parser("bench", help="time the simulator on Blunt Fin; writes perf_reports/bench/")
    b.add_argument("--sizes", default="256,512", help="image sizes, comma separated (default 256,512)")
    b.add_argument("--fidelity", default="functional", help="comma separated: functional,analytic,cycle")
    b.add_argument("--out", default="perf_reports/bench", help="output folder")
    b.add_argument("--repeat", type=int, default=3, help="renders per size and fidelity; the fastest is reported "
                   "with the median beside it (default 3)")
    b.add_argument("--threads", help=THREADS_HELP)
    b.add_argument("--peer", choices=("vtk",), help="also render the scene with VTK's unstructured-grid ray caster "
                   "(the optional extra .[peers]) and write the time ratio")

    w = sub.add_parser("sweep", help="run a sweep file's points in parallel into one CSV (resumable)")
    w.add_argument("sweep", help="sweep TOML (see README, Sweeps)")
    w.add_argument("--jobs", type=int, help="local worker processes (default: all cores; 1 = in this process)")
    w.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster (distributed scheduler address)")
    w.add_argument("--out", help="CSV path (default: NAME.csv beside the sweep file); journal: OUT with .jsonl")
    w.add_argument("--retry-errors", action="store_true", help="run again the journal's points that failed")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _sweep(args) -> int:
    from host.sweep import run_sweep
    r = run_sweep(args.sweep, jobs=args.jobs, scheduler=args.scheduler, out=args.out, quiet=args.quiet,
                  retry_errors=args.retry_errors)
    print(f"dzsim: {r.csv}: {r.points} points ({r.ran} run, {r.skipped} from the journal, {r.errors} with errors"
          f"{f', {r.missing} not run' if r.missing else ''}), {r.seconds:.1f} s", file=sys.stderr)
    return 1 if r.missing else 0


def _bench(args) -> int:
    from host.bench import run_bench
    from host.errors import DzsimError
    try:
        sizes = tuple(int(s) for s in args.sizes.split(","))
    except ValueError:
        raise DzsimError(f"--sizes {args.sizes!r}: expected comma-separated integers") from None
    fids = tuple(args.fidelity.split(","))
    for f in fids:
        if f not in ("functional", "functional-raster", "analytic", "cycle"):
            raise DzsimError(f"--fidelity {f!r}: expected functional, analytic or cycle")
    fids = tuple(dict.fromkeys(("functional", "functional-raster") + fids))
    if args.repeat < 1:
        raise DzsimError(f"--repeat {args.repeat}: expected at least 1")
    result = run_bench(sizes, fids, args.out, args.repeat, args.peer)
    for r in result["rows"]:
        print(f"{r['size']}x{r['size']} {r['fidelity']:>10} {r['threads']} thread(s): {r['passes']} passes, "
              f"{r['fragments']:,} fragments, "
              f"{r['fragments_per_second'] / 1e6:.1f} M fragments/s (median of {r['repeats']}: "
              f"{r['fragments_per_second_median'] / 1e6:.1f} M), wall {r['wall_seconds']:.3f} s"
              + (f", {r['speedup_over_one_thread']:.2f}x one thread" if "speedup_over_one_thread" in r else ""))
    for v in result["peers"]:
        print(f"{v['size']}x{v['size']} vtk: first {v['first_seconds']:.3f} s, warm {v['warm_seconds']:.3f} s; dzsim "
              f"exact {v['dzsim_exact_seconds']:.3f} s = {v['ratio_dzsim_to_vtk_warm']:.2f}x VTK warm")
    return 0


def _ordering(args) -> int:
    from host.ordering import describe, load_cpu, ordering_comparison
    from host.output import write_json
    from host.render import _check_out
    from host.scene import load_scene
    _check_out(args.json, ".json", "--json")
    r = ordering_comparison(load_scene(args.scene), args.hw, args.set, args.fidelity, load_cpu(args.cpu))
    if args.json:
        write_json(args.json, r)
    print(describe(r))
    return 0


def _report(args) -> int:
    from host.errors import DzsimError
    from host.report import run_report
    try:
        only = tuple(int(x) for x in args.sections.split(",") if x.strip())
    except ValueError:
        raise DzsimError(f"--sections {args.sections!r}: expected comma-separated section numbers") from None
    path = run_report(args.name, args.out, args.size, args.quick, only)
    print(f"dzsim: {path / 'report.md'}", file=sys.stderr)
    return 0


def _render(args) -> int:
    from host.render import _check_out, run_scene, write_outputs
    from host.scene import load_scene
    png = None
    if args.png is not None:
        png = args.png or str(Path(args.output).with_suffix(".png"))
    _check_out(args.output, ".exr", "-o")
    _check_out(args.stats, ".json", "--stats")
    _check_out(png, ".png", "--png")
    scene = load_scene(args.scene)
    image, stats = run_scene(scene, method=args.method, fidelity=args.fidelity, hw=args.hw, overrides=args.set,
                             layers_dir=args.layers, progress=False if args.quiet else None)
    write_outputs(image, stats, args.output, args.stats, png)
    print(f"dzsim: {args.output}: {stats.get('passes', 1)} pass(es), {stats.get('faces', 0):,} faces, "
          f"{stats['wall_seconds']:.2f} s", file=sys.stderr)
    return 0


def _simulate(args) -> int:
    from host.render import _check_out, run_scene, write_outputs
    from host.report_text import summary
    from host.scene import load_scene
    _check_out(args.output, ".exr", "-o")
    _check_out(args.stats, ".json", "--stats")
    scene = load_scene(args.scene)
    if not args.tolerance >= 0:
        from host.errors import DzsimError
        raise DzsimError(f"--tolerance {args.tolerance}: expected a relative error >= 0")
    image, stats = run_scene(scene, fidelity=args.fidelity, hw=args.hw, overrides=args.set,
                             progress=False if args.quiet else None, timed=True, tolerance=args.tolerance)
    write_outputs(image, stats, args.output, args.stats)
    print(summary(stats))
    return 0


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        if hasattr(args, "threads"):
            from host.threads import set_threads
            set_threads(args.threads)
        return {"render": _render, "simulate": _simulate, "bench": _bench, "sweep": _sweep, "ordering": _ordering,
                "report": _report}[args.command](args)
    except UserError as e:
        print(f"dzsim: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dzsim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
