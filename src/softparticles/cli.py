"""Command-line interface of ``softparticles``.

* ``simulate``: one particle's trajectory;
* ``run STUDY.toml``: a parameter study into a Parquet dataset (resumable; Ctrl-C exits 130),
  here or on a Dask cluster (``--scheduler tcp://HOST:8786`` or ``local:N``);
* ``info DIR``: progress, regimes and spec of a study's output directory;
* ``plot DIR --x G --y aspect_b``: a phase diagram;
* ``cache-clear``: delete numba's compiled-kernel cache.

Bad arguments exit with status 2 and a message naming the argument (or the study file's
field), before any compilation.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and the tests)."""
    parser = argparse.ArgumentParser(
        prog="softparticles",
        description="Dynamics and rheology of soft particles in viscous flow "
        "(Gao, Hu & Ponte Castaneda, JFM 2011).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="integrate one particle and write its trajectory")
    sim.add_argument("--G", type=float, required=True, help="viscous/elastic stress ratio (2.13)")
    sim.add_argument("--dim", type=int, default=3, choices=(2, 3))
    sim.add_argument("--flow", default="shear",
                     help="shear, planar_extension, uniaxial_extension, biaxial_extension, mixed")
    sim.add_argument("--lam", type=float, default=None, help="flow parameter of 'mixed'")
    sim.add_argument("--velocity-gradient", type=_floats, default=None,
                     help="explicit L0 row by row (9 numbers, or 4 with --dim 2)")
    sim.add_argument("--axes", type=_floats, default=None, help="initial semi-axes a,b[,c]")
    sim.add_argument("--orientation", type=_floats, default=None,
                     help="initial angles theta[,phi,psi] in degrees")
    sim.add_argument("--t-end", type=float, default=50.0)
    sim.add_argument("--n-out", type=int, default=501, help="number of output times")
    sim.add_argument("--rtol", type=float, default=1e-8)
    sim.add_argument("--atol", type=float, default=1e-10)
    sim.add_argument("--shape-tensors", default="closed_form",
                     choices=("closed_form", "quadrature"))
    sim.add_argument("--out", type=Path, default=None,
                     help="output file (.parquet or .csv); CSV to stdout if omitted")

    run = sub.add_parser("run", help="run a parameter study into a Parquet dataset (resumes "
                         "an interrupted run of the same study)")
    run.add_argument("study", type=Path, metavar="STUDY.toml", help="study file")
    run.add_argument("--out", type=Path, default=None,
                     help="output directory (default: study.output of the file)")
    run.add_argument("--threads", type=int, default=None,
                     help="numba threads (default: all); with --scheduler, per chunk on a "
                     "worker, at most its thread count (the default)")
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run the chunks on a Dask cluster: a scheduler address "
                     "(tcp://HOST:8786) or local:N (a LocalCluster of N worker processes on "
                     "this machine); this process writes the part files (docs/distributed.md)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace a study already in the output directory")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")

    info = sub.add_parser("info", help="summarise a study's output directory")
    info.add_argument("directory", type=Path, metavar="DIR")

    plot = sub.add_parser("plot", help="draw a phase diagram of a study's results")
    plot.add_argument("directory", type=Path, metavar="DIR")
    plot.add_argument("--x", required=True, help="column on the x axis, e.g. G")
    plot.add_argument("--y", required=True, help="column on the y axis, e.g. aspect_b")
    plot.add_argument("--color", default="regime",
                      help="column shown as colour: regime (default), status, mu_int_mean, ...")
    plot.add_argument("--where", default=None,
                      help='pandas query selecting the cases, e.g. "theta0_deg == 45"')
    plot.add_argument("--facet", default=None, help="one panel per value of this column")
    plot.add_argument("--logx", action=argparse.BooleanOptionalAction, default=None,
                      help="log x axis (default: if sampled on a log range, or positive "
                      "values span > 2 decades)")
    plot.add_argument("--logy", action=argparse.BooleanOptionalAction, default=None,
                      help="log y axis (default: if sampled on a log range, or positive "
                      "values span > 2 decades)")
    plot.add_argument("--boundary", action="store_true",
                      help="draw the regime boundary: lines between neighbouring grid points "
                      "or refined nodes of different regime (of the --color labels)")
    plot.add_argument("-o", "--output", type=Path, required=True,
                      help="image file (.png, .pdf, .svg, ...)")

    sub.add_parser("cache-clear", help="delete numba's compiled-kernel cache of this package")
    return parser


def _simulate(args, parser) -> int:
    import numpy as np

    from .api import simulate

    l0 = None
    if args.velocity_gradient is not None:
        n = len(args.velocity_gradient)
        side = 2 if n == 4 else 3
        if n not in (4, 9):
            parser.error("--velocity-gradient: expected 9 numbers (3x3) or 4 (2x2)")
        l0 = np.array(args.velocity_gradient).reshape(side, side)
    orientation = None
    if args.orientation is not None:
        orientation = np.radians(args.orientation)
    if args.out is not None and args.out.suffix.lower() not in (".parquet", ".csv"):
        parser.error(f"--out: expected a .parquet or .csv file, got {args.out}")
    try:
        df = simulate(
            args.G, flow=args.flow, velocity_gradient=l0, lam=args.lam, axes=args.axes,
            orientation=orientation, t_end=args.t_end, n_out=args.n_out, rtol=args.rtol,
            atol=args.atol, dim=args.dim, shape_tensors=args.shape_tensors,
        )
    except ValueError as exc:
        parser.error(_cli_message(str(exc)))
    if args.out is None:
        df.to_csv(sys.stdout, index=False)
    elif args.out.suffix.lower() == ".csv":
        df.to_csv(args.out, index=False)
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[b"softparticles"] = json.dumps(
            {k: v for k, v in df.attrs.items()}, default=str
        ).encode()
        pq.write_table(table.replace_schema_metadata(meta), args.out)
    if df.attrs["status"] != "ok":
        print(f"softparticles: integration ended with status {df.attrs['status']}",
              file=sys.stderr)
        return 1
    return 0


def _cli_message(message: str) -> str:
    """Turn 'name: text' from the API into '--name: text' for the command line."""
    name, sep, rest = message.partition(":")
    if sep and name.isidentifier():
        flag = {"G": "--G", "velocity_gradient": "--velocity-gradient", "t_end": "--t-end",
                "n_out": "--n-out"}.get(name, "--" + name.replace("_", "-"))
        return f"{flag}:{rest}"
    return message


def _run(args, parser) -> int:
    import importlib.util

    from .backends import dask as dask_backend
    from .backends.local import run_local, validate_threads
    from .study import read_spec, resolve_output, sink

    if not args.study.is_file():
        parser.error(f"STUDY.toml: no such file: {args.study}")
    try:
        spec, spec_text = read_spec(args.study)
    except ValueError as exc:
        message = str(exc)
        parser.error(message if message.startswith(str(args.study)) else
                     f"{args.study}: {message}")
    try:
        out = resolve_output(spec, args.out)
        if args.scheduler is None:
            threads = validate_threads(args.threads)
        else:  # the workers' core counts, not this machine's, bound the threads
            dask_backend.parse_scheduler(args.scheduler)
            threads = dask_backend.validate_threads(args.threads)
        sink.check_target(out, spec, overwrite=args.overwrite)
    except ValueError as exc:
        parser.error(_cli_message(str(exc)))
    if args.scheduler is not None and importlib.util.find_spec("distributed") is None:
        print("softparticles run: --scheduler needs dask.distributed (pip install "
              "'softparticles[dask]')", file=sys.stderr)
        return 1
    try:
        if args.scheduler is None:
            run_local(spec, out, spec_text=spec_text, threads=threads,
                      overwrite=args.overwrite, progress=not args.no_progress)
        else:
            dask_backend.run_dask(spec, out, scheduler=args.scheduler, spec_text=spec_text,
                                  threads=threads, overwrite=args.overwrite,
                                  progress=not args.no_progress)
    except KeyboardInterrupt:
        return 130
    except (ConnectionError, ValueError) as exc:  # ValueError: another run holds the directory
        print(f"softparticles run: error: {_cli_message(str(exc))}", file=sys.stderr)
        return 1
    summary = sink.info(out)
    print(f"{summary['cases_done']:,} cases in {out}: {_counts_text(summary['regimes'])}")
    if spec["plot"] is not None:
        from .plots import save_study_plot

        try:
            print(f"wrote {save_study_plot(out, spec['plot'])}")
        except ValueError as exc:
            parser.error(str(exc))
    return 0


def _counts_text(counts: dict) -> str:
    return ", ".join(f"{label} {count:,}" for label, count in counts.items()) or "none"


def _info(args, parser) -> int:
    from .study import sink

    try:
        summary = sink.info(args.directory)
    except ValueError as exc:
        parser.error(str(exc))
    done = "complete" if summary["cases_done"] == summary["n_cases"] else "incomplete"
    versions = summary["versions"]
    rows = [
        ("directory", f"{summary['path']} ({summary['size_bytes'] / 1e6:.3g} MB in "
                      f"{summary['chunks_done']} part files)"),
        ("progress", f"{summary['cases_done']:,} of {summary['n_cases']:,} cases, "
                     f"{summary['chunks_done']} of {summary['n_chunks']} chunks of "
                     f"{summary['chunk_size']}: {done}"),
        ("regimes", _counts_text(summary["regimes"])),
        ("status", _counts_text(summary["status"])),
        *summary["summary"],
        ("spec hash", summary["spec_hash"]),
        ("versions", ", ".join(f"{name} {v}" for name, v in versions.items())),
    ]
    width = max(len(name) for name, _ in rows) + 2
    for name, text in rows:
        print(f"{name:<{width}}{text}")
    return 0


def _plot(args, parser) -> int:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        print("softparticles plot: needs matplotlib (pip install 'softparticles[plot]')",
              file=sys.stderr)
        return 1
    from .plots import phase_diagram
    from .study import load

    formats = Figure().canvas.get_supported_filetypes()
    if args.output.suffix.lower().lstrip(".") not in formats:
        parser.error(f"--output: unsupported image type {args.output.suffix!r}; use one of "
                     f"{', '.join('.' + ext for ext in formats)}")
    try:
        df = load(args.directory)
    except ValueError as exc:
        parser.error(str(exc))
    if df.empty:
        parser.error(f"{args.directory}: no finished cases yet")
    if len(df) < df.attrs["n_cases"]:
        planned = " planned so far" if df.attrs["spec"]["sampling"]["method"] == "refine" else ""
        print(f"note: the study is incomplete ({len(df):,} of {df.attrs['n_cases']:,} "
              f"cases{planned})", file=sys.stderr)
    if args.where:
        try:
            df = df.query(args.where)
        except Exception as exc:  # pandas raises SyntaxError, NameError, TypeError, ...
            parser.error(f"--where: {type(exc).__name__}: {exc}")
        if df.empty:
            parser.error(f"--where: no case matches {args.where!r}")
    try:
        fig = phase_diagram(df, args.x, args.y, color=args.color, logx=args.logx,
                            logy=args.logy, facet=args.facet, boundary=args.boundary)
    except ValueError as exc:
        parser.error(_cli_message(str(exc)))
    fig.savefig(args.output, dpi=150)
    if (args.output.resolve().parent == args.directory.resolve()
            and not args.output.name.startswith(("_", "."))):
        print(f"note: {args.output.name} is inside the dataset directory, so "
              f"pandas.read_parquet({str(args.directory)!r}) will try to read it as Parquet "
              "and fail; name it _*.png or write it elsewhere (softparticles.load is not "
              "affected)", file=sys.stderr)
    print(f"wrote {args.output}")
    return 0


def _cache_clear() -> int:
    from ._jit import cache_dirs, cache_files

    removed = cache_files()
    for path in removed:
        path.unlink(missing_ok=True)
    where = ", ".join(str(folder) for folder in cache_dirs())
    print(f"removed {len(removed)} numba cache files from {where}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``softparticles`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    commands = {"simulate": _simulate, "run": _run, "info": _info, "plot": _plot}
    try:
        command = commands.get(args.command)
        code = command(args, parser) if command is not None else _cache_clear()
        sys.stdout.flush()  # here, so that a closed pipe is caught below, not at exit
    except BrokenPipeError:
        # The reader went away (`softparticles info DIR | head`): stop quietly, as the Python
        # docs advise, with stdout sent to devnull so that the exit flush cannot fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main())
