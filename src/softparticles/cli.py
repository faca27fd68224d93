"""Command-line interface of ``softparticles`` (also ``python -m softparticles``).

* ``simulate``: one particle's trajectory;
* ``run STUDY.toml``: a parameter study into a Parquet dataset (resumable; Ctrl-C exits 130),
  here or on a Dask cluster (``--scheduler tcp://HOST:8786`` or ``local:N``); ``--dry-run``
  says what a run would do without writing anything;
* ``info DIR``: progress, regimes and spec of a study's output directory;
* ``verify DIR``: check every file of a study's dataset;
* ``plot DIR [DIR ...]``: a phase diagram of one or several studies (by default the one of the
  dataset's ``[plot]`` section);
* ``cache-clear``: delete numba's compiled-kernel cache.

Bad arguments exit with status 2 and a message naming the argument (or the study file's
field), after the usage of the subcommand, before any compilation. Options must be spelled
out: an abbreviation such as ``--over`` is an error, never taken for ``--overwrite``. A Ctrl-C
exits with status 130 without a traceback, also while the package is still importing.

Only the standard library is imported at module level: numpy, pandas, numba and the study
engine are imported by the subcommands, inside :func:`main`'s handling of Ctrl-C.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from . import __version__
from .codes import MATERIAL_LABELS  # plain Python: no numpy at import

#: ``--method`` of ``simulate``: the steppers of :func:`softparticles.simulate`
#: (``softparticles.engine.METHODS``, spelled out so that ``--help`` imports no numpy).
SIMULATE_METHODS = ("auto", "dop853", "dopri5", "rodas4")
#: Exit status after a Ctrl-C (128 + SIGINT), as a shell reports it.
INTERRUPTED = 130

_SIMULATE_DESCRIPTION = """\
Integrate one soft particle (elastic, neo-Hookean or Gent, with an optional solid viscosity),
initially stress-free unless --tau0 is given, in a uniform flow at unit rate, steady or
time-dependent (--protocol), and write its trajectory (one row per output time; columns as in
softparticles.simulate, with the applied rate and strain last). Times are in units of 1/rate;
angles on the command line are in degrees. Exit status 1 if the integration stopped before
--t-end (the status is printed)."""

_SIMULATE_EXAMPLES = """\
examples:
  softparticles simulate --G 0.3 --dim 2 --t-end 20 --out traj.parquet
  softparticles simulate --G 0.1 --axes 2,1,0.5 --orientation 30,10,0 --flow planar_extension
  softparticles simulate --G 0.002 --method rodas4 --t-end 100 --out slow.csv
  softparticles simulate --G 1 --viscosity-ratio 3 --axes 2,1,1 --out viscous.csv
  softparticles simulate --G 2 --flow uniaxial_extension --material gent --Jm 10
  softparticles simulate --G 0.5 --protocol oscillatory --strain-amplitude 2 --t-end 60
  softparticles simulate --G 0.5 --protocol cessation --t-off 20 --material gent --Jm 5"""

_RUN_DESCRIPTION = """\
Run a parameter study (a TOML study file, format in docs/study-format.md) into a Parquet
dataset, one part file per chunk of cases. A run interrupted (Ctrl-C, exit status 130) or
killed resumes where it stopped when the same command is run again; a directory holding a
different study is refused unless --overwrite is given. With a [plot] section, the phase
diagram is drawn when the study is complete."""

_RUN_EXAMPLES = """\
examples:
  softparticles run studies/demo_shear_2d.toml
  softparticles run study.toml --out results/ --threads 4 --no-progress
  softparticles run study.toml --scheduler local:4
  softparticles run study.toml --dry-run"""

_INFO_DESCRIPTION = """\
Summarise a study's output directory: progress (cases and chunks done), regime and status
counts, the spec and the versions that wrote it."""

_VERIFY_DESCRIPTION = """\
Check a study's dataset: every part file readable with the right schema and row count, the
case ids complete and unique. Names every bad file; exit status 0 if all is well, 1 if
anything is wrong."""

_PLOT_DESCRIPTION = """\
Draw a phase diagram: one result column as colour over two parameters, from one study or
several combined (their units, specs and log axes kept). Without --x and --y the plot is the
one of the (first) dataset's [plot] section, every option given here replacing the section's
value. Grid data are drawn as cells, scattered data as points, refined data as nested cells."""

_PLOT_EXAMPLES = """\
examples:
  softparticles plot results/                  (the study's [plot] section)
  softparticles plot results/ --x G --y aspect_b -o phase.png
  softparticles plot results/ --x G --y aspect_b --color mu_int_mean --where "theta0_deg == 0" \\
      --boundary -o mu.png
  softparticles plot low_G/ high_G/ --x G --y aspect_b -o both.png"""


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and examples as written; each option's default appended to its help."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (action.option_strings and "default" not in text and default is not None
                and default is not False and default is not argparse.SUPPRESS):
            text += " (default: %(default)s)"
        return text


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and the tests)."""
    common = {"formatter_class": _HelpFormatter, "allow_abbrev": False}
    parser = argparse.ArgumentParser(
        prog="softparticles",
        description="Dynamics and rheology of soft particles in viscous flow (Gao, Hu &\n"
        "Ponte Castaneda, JFM 2011). 'softparticles COMMAND --help' shows a command's\n"
        "options, defaults and examples.",
        epilog="example:\n  softparticles run studies/demo_shear_2d.toml && "
        "softparticles plot studies/output/demo_shear_2d",
        **common,
    )
    parser.add_argument("--version", action="version", version=f"softparticles {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("simulate", help="integrate one particle and write its trajectory",
                         description=_SIMULATE_DESCRIPTION, epilog=_SIMULATE_EXAMPLES, **common)
    sim.add_argument("--G", type=float, required=True,
                     help="viscous/elastic stress ratio mu_f rate / eta_s (2.13), > 0")
    sim.add_argument("--dim", type=int, default=3, choices=(2, 3),
                     help="3: an ellipsoid; 2: an elliptic cylinder in the x1-x2 plane")
    sim.add_argument("--flow", default="shear",
                     help="shear, planar_extension, uniaxial_extension, biaxial_extension or "
                     "mixed (with --lam)")
    sim.add_argument("--lam", type=float, default=None,
                     help="flow-type parameter of 'mixed', in [-1, 1]: L0 = [[0, 1, 0], "
                     "[lam, 0, 0], [0, 0, 0]]")
    sim.add_argument("--velocity-gradient", type=_floats, default=None, metavar="L0",
                     help="explicit traceless L0[i][j] = du_i/dx_j row by row, instead of "
                     "--flow: 9 numbers, or 4 with --dim 2")
    sim.add_argument("--protocol", default="steady",
                     choices=("steady", "oscillatory", "cessation", "rest"),
                     help="time dependence g(t) of the flow L0(t) = g(t) L_hat: steady (g = 1), "
                     "oscillatory (g = cos(omega t), unit rate amplitude; with --omega or "
                     "--strain-amplitude), cessation (g = 1 until --t-off, then 0) or rest "
                     "(g = 0, with --tau0)")
    sim.add_argument("--omega", type=float, default=None,
                     help="angular frequency of --protocol oscillatory, in units of the rate "
                     "amplitude, > 0")
    sim.add_argument("--strain-amplitude", type=float, default=None, metavar="GAMMA0",
                     help="strain amplitude 1/omega of --protocol oscillatory, instead of "
                     "--omega")
    sim.add_argument("--t-off", type=float, default=None,
                     help="time at which --protocol cessation stops the flow, in (0, --t-end]")
    sim.add_argument("--axes", type=_floats, default=None, metavar="A,B[,C]",
                     help="initial semi-axes a,b[,c] (default: a sphere, or a circle in 2-D)")
    sim.add_argument("--orientation", type=_floats, default=None, metavar="THETA[,PHI,PSI]",
                     help="initial angles in degrees: theta (azimuth of axis a in the x1-x2 "
                     "plane), phi (elevation towards x3), psi (roll of b, c about a); theta "
                     "only in 2-D (default: axes along x1, x2, x3)")
    sim.add_argument("--tau0", type=_floats, default=None, metavar="TAU",
                     help="initial extra stress (lab frame), symmetric, row by row: 9 numbers, "
                     "or 4 with --dim 2; I + G tau0 must be positive definite (default: 0, a "
                     "stress-free initial shape)")
    sim.add_argument("--t-end", type=float, default=50.0,
                     help="final time, in units of 1/rate")
    times = sim.add_mutually_exclusive_group()
    times.add_argument("--n-out", type=int, default=501,
                       help="number of evenly spaced output times from 0 to --t-end")
    times.add_argument("--t-eval", type=_floats, default=None, metavar="T1,T2,...",
                       help="output times instead of --n-out: non-decreasing, in [0, --t-end]")
    sim.add_argument("--rtol", type=float, default=1e-8,
                     help="relative tolerance of the step-size control, in [1e-14, 1)")
    sim.add_argument("--atol", type=float, default=1e-10,
                     help="absolute tolerance of the step-size control, > 0")
    sim.add_argument("--method", default="auto", choices=SIMULATE_METHODS,
                     help="stepper: dop853 or dopri5 (explicit Dormand-Prince 8(5,3) or "
                     "5(4)), rodas4 (linearly implicit Rosenbrock, for the stiff stress "
                     "relaxation at small G), or auto: rodas4 when G < --stiff-below-G, else "
                     "dop853")
    sim.add_argument("--stiff-below-G", type=float, default=None, metavar="G",
                     help="threshold of --method auto (default: 0.01 in 2-D, 0.003 in 3-D)")
    sim.add_argument("--h-max", type=float, default=float("inf"),
                     help="largest step, in units of 1/rate")
    sim.add_argument("--max-steps", type=int, default=2_000_000,
                     help="budget of attempted steps; beyond it the integration stops with "
                     "status max_steps")
    sim.add_argument("--max-aspect", type=float, default=1e4,
                     help="stop with status max_aspect once a_max/a_min exceeds this (the "
                     "particle stretches without bound); inf to follow it further")
    sim.add_argument("--max-cpu-seconds", type=float, default=float("inf"),
                     help="CPU-time budget; beyond it the integration stops with status budget")
    sim.add_argument("--viscosity-ratio", type=float, default=0.0, metavar="KAPPA",
                     help="the particle's (Kelvin-Voigt) viscosity over the fluid's, >= 0: 0 is "
                     "the seed paper's elastic particle, large values approach a rigid one")
    sim.add_argument("--material", default="neo_hookean", choices=MATERIAL_LABELS,
                     help="neo_hookean (the seed paper's solid) or gent (finitely extensible: "
                     "the stress diverges as I1 - 3 approaches --Jm)")
    sim.add_argument("--Jm", type=float, default=None, metavar="JM",
                     help="extensibility of --material gent, > 0 (inf: neo-Hookean); required "
                     "by gent, refused otherwise")
    sim.add_argument("--shape-tensors", default="closed_form",
                     choices=("closed_form", "quadrature"),
                     help="closed_form (Carlson integrals) or quadrature (eq. 3.17 on the "
                     "sphere: slow, for cross-checks, 3-D only)")
    sim.add_argument("--out", type=Path, default=None, metavar="FILE",
                     help="output file, .parquet or .csv (default: CSV to stdout)")

    run = sub.add_parser("run", help="run a parameter study into a Parquet dataset (resumes "
                         "an interrupted run of the same study)",
                         description=_RUN_DESCRIPTION, epilog=_RUN_EXAMPLES, **common)
    run.add_argument("study", type=Path, metavar="STUDY.toml", help="study file")
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="output directory (default: study.output of the file)")
    run.add_argument("--threads", type=int, default=None,
                     help="numba threads (default: all); with --scheduler, per chunk on a "
                     "worker, at most its thread count (the default)")
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run the chunks on a Dask cluster: a scheduler address "
                     "(tcp://HOST:8786) or local:N (a LocalCluster of N worker processes on "
                     "this machine); this process writes the part files (docs/distributed.md)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace a study already in the output directory (its part files "
                     "are deleted)")
    run.add_argument("--dry-run", action="store_true",
                     help="print the number of cases and chunks, the estimated run time and "
                     "disk size, and write nothing")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")

    info = sub.add_parser("info", help="summarise a study's output directory",
                          description=_INFO_DESCRIPTION,
                          epilog="example:\n  softparticles info studies/output/demo_shear_2d",
                          **common)
    info.add_argument("directory", type=Path, metavar="DIR", help="a study's output directory")

    verify = sub.add_parser("verify", help="check every file of a study's dataset",
                            description=_VERIFY_DESCRIPTION,
                            epilog="example:\n  softparticles verify studies/output/"
                            "demo_shear_2d", **common)
    verify.add_argument("directory", type=Path, metavar="DIR",
                        help="a study's output directory")

    plot = sub.add_parser("plot", help="draw a phase diagram of one or several studies",
                          description=_PLOT_DESCRIPTION, epilog=_PLOT_EXAMPLES, **common)
    plot.add_argument("directories", type=Path, nargs="+", metavar="DIR",
                      help="study output directories (several: combined into one diagram)")
    plot.add_argument("--x", default=None,
                      help="column on the x axis, e.g. G (default: the [plot] section's)")
    plot.add_argument("--y", default=None,
                      help="column on the y axis, e.g. aspect_b (default: the [plot] "
                      "section's)")
    plot.add_argument("--color", default=None,
                      help="column shown as colour: regime, status, or a numeric one such as "
                      "mu_int_mean (a colour map; diverging around 0 for signed quantities) "
                      "(default: the [plot] section's, else regime)")
    plot.add_argument("--where", default=None,
                      help='pandas query selecting the cases, e.g. "theta0_deg == 45" '
                      "(default: the [plot] section's, else all cases)")
    plot.add_argument("--facet", default=None,
                      help="one panel per value of this column (default: the [plot] "
                      "section's, else automatic when one other parameter varies over at "
                      "most 6 values)")
    plot.add_argument("--logx", action=argparse.BooleanOptionalAction, default=None,
                      help="log x axis (default: if sampled on a log range, or positive "
                      "values span > 2 decades)")
    plot.add_argument("--logy", action=argparse.BooleanOptionalAction, default=None,
                      help="log y axis (default: if sampled on a log range, or positive "
                      "values span > 2 decades)")
    plot.add_argument("--boundary", action=argparse.BooleanOptionalAction, default=None,
                      help="draw the regime boundary: lines between neighbouring grid points "
                      "or refined nodes of different regime (of the --color labels) "
                      "(default: off)")
    plot.add_argument("-o", "--output", type=Path, default=None, metavar="FILE",
                      help="image file (.png, .pdf, .svg, ...) (default: the [plot] "
                      "section's file, in the first DIR)")

    clear = sub.add_parser("cache-clear", help="delete numba's compiled-kernel cache of this "
                           "package", description="Delete the numba cache files of this "
                           "package's kernels (they are compiled again on first use).",
                           epilog="example:\n  softparticles cache-clear", **common)
    for subparser in (sim, run, info, verify, plot, clear):
        subparser.set_defaults(subparser=subparser)  # errors print this command's usage
    return parser


# --- simulate -------------------------------------------------------------------------------

def _simulate(args, parser) -> int:
    if args.out is not None:
        _check_output_file(args.out, "--out", parser, suffixes=(".parquet", ".csv"))
    import numpy as np

    from .api import IntegrationWarning, simulate

    matrices = {}
    for flag, values in (("--velocity-gradient", args.velocity_gradient),
                         ("--tau0", args.tau0)):
        if values is None:
            continue
        if len(values) not in (4, 9):
            parser.error(f"{flag}: expected 9 numbers (3x3, row by row) or 4 (2x2), got "
                         f"{len(values)}")
        side = 2 if len(values) == 4 else 3
        matrices[flag] = np.array(values).reshape(side, side)
    try:
        with _collected(IntegrationWarning) as stopped:  # said once, below, with the status
            df = simulate(
                args.G, flow=args.flow, velocity_gradient=matrices.get("--velocity-gradient"),
                lam=args.lam, axes=args.axes, orientation_deg=args.orientation,
                t_end=args.t_end, t_eval=args.t_eval, n_out=args.n_out, rtol=args.rtol,
                atol=args.atol, dim=args.dim, tau0=matrices.get("--tau0"), h_max=args.h_max,
                max_steps=args.max_steps, max_aspect=args.max_aspect,
                max_cpu_seconds=args.max_cpu_seconds, shape_tensors=args.shape_tensors,
                method=args.method, stiff_below_G=args.stiff_below_G,
                protocol=args.protocol, omega=args.omega,
                strain_amplitude=args.strain_amplitude, t_off=args.t_off,
                viscosity_ratio=args.viscosity_ratio, material=args.material, Jm=args.Jm,
            )
    except ValueError as exc:
        parser.error(_cli_message(str(exc)))
    if args.out is None:
        df.to_csv(sys.stdout, index=False)
    elif args.out.suffix.lower() == ".csv":
        df.to_csv(args.out, index=False)
    else:
        import json

        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[b"softparticles"] = json.dumps(
            {k: v for k, v in df.attrs.items()}, default=str
        ).encode()
        pq.write_table(table.replace_schema_metadata(meta), args.out)
    if df.attrs["status"] != "ok":
        detail = f" ({stopped[0]})" if stopped else ""
        print(f"softparticles simulate: integration ended with status "
              f"{df.attrs['status']}{detail}", file=sys.stderr)
        return 1
    return 0


def _check_output_file(path: Path, flag: str, parser, suffixes=None) -> None:
    """Refuse an output file that could not be written, before any work."""
    if suffixes is not None and path.suffix.lower() not in suffixes:
        parser.error(f"{flag}: expected a {' or '.join(suffixes)} file, got {path}")
    if path.is_dir():
        parser.error(f"{flag}: {path} is a directory; give a file name")
    folder = path.parent
    if not folder.is_dir():
        parser.error(f"{flag}: no such directory: {folder} (create it first)")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        parser.error(f"{flag}: cannot write {path} (permission denied)")


#: API argument names whose command-line flag is not ``--`` + the name with dashes.
_FLAGS = {"G": "--G", "orientation_deg": "--orientation", "Jm": "--Jm"}


def _cli_message(message: str) -> str:
    """Turn 'name: text' from the API into '--name: text' for the command line."""
    name, sep, rest = message.partition(":")
    if sep and name.isidentifier():
        flag = _FLAGS.get(name, "--" + name.replace("_", "-"))
        return f"{flag}:{rest}"
    return message


# --- run ------------------------------------------------------------------------------------

def _run(args, parser) -> int:
    import importlib.util

    from .backends import dask as dask_backend
    from .backends.local import validate_threads
    from .plots import PlotWarning, check_plot_section
    from .study import read_spec, resolve_output, sink

    if not args.study.is_file():
        parser.error(f"STUDY.toml: no such file: {args.study}")
    try:
        spec, _ = read_spec(args.study)
    except ValueError as exc:
        message = str(exc)
        parser.error(message if message.startswith(str(args.study)) else
                     f"{args.study}: {message}")
    try:
        check_plot_section(spec)
    except ValueError as exc:
        parser.error(f"{args.study}: {exc}")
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
    if args.dry_run:
        return _dry_run(args, out, threads)
    if args.scheduler is not None and importlib.util.find_spec("distributed") is None:
        print("softparticles run: --scheduler needs dask.distributed (pip install "
              "'softparticles[dask]')", file=sys.stderr)
        return 1
    from . import run_study

    try:
        with _quiet_local_workers(args.scheduler), _collected(PlotWarning) as plot_problems:
            out = run_study(args.study, out=out, threads=threads, overwrite=args.overwrite,
                            progress=not args.no_progress, scheduler=args.scheduler)
    except KeyboardInterrupt:
        return INTERRUPTED
    except (ConnectionError, ValueError) as exc:  # ValueError: another run holds the directory
        print(f"softparticles run: error: {_cli_message(str(exc))}", file=sys.stderr)
        return 1
    summary = sink.info(out)
    print(f"{summary['cases_done']:,} cases in {out}: {_counts_text(summary['regimes'])}")
    for problem in plot_problems:
        print(f"softparticles run: warning: the phase diagram was not drawn: {problem}",
              file=sys.stderr)
    if spec["plot"] is not None and not plot_problems:
        from .plots import study_plot_path

        print(f"wrote {study_plot_path(out, spec['plot'])}")
    return 0


@contextlib.contextmanager
def _collected(category):
    """Collect the messages of the block's warnings of ``category``; others pass through.

    For warnings the command reports in its own words (a PlotWarning after a run, the
    IntegrationWarning of a truncated trajectory) instead of Python's warning format.
    """
    import warnings

    messages = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", category)
        try:
            yield messages
        finally:
            others = []
            for item in caught:
                if issubclass(item.category, category):
                    messages.append(str(item.message))
                else:
                    others.append(item)
    for item in others:
        warnings.warn_explicit(item.message, item.category, item.filename, item.lineno)


def _dry_run(args, out: Path, threads) -> int:
    """What ``run`` would do: cases, chunks, estimated time and disk size; nothing written."""
    from .study import dry_run

    plan = dry_run(args.study, out=out, overwrite=args.overwrite, threads=threads)
    _print_rows(plan.summary())
    return 0


@contextlib.contextmanager
def _quiet_local_workers(scheduler):
    """Keep the worker processes of a ``local:N`` cluster from reacting to Ctrl-C.

    A Ctrl-C in a terminal reaches the whole process group, so the LocalCluster's worker
    processes get it too and each prints a KeyboardInterrupt traceback after the run's
    "interrupted" message. Only this process should handle it (cancel the chunks, close the
    cluster): the workers load :func:`dask_setup` as a preload, which ignores SIGINT there.
    """
    if scheduler is None or not scheduler.strip().startswith("local:"):
        yield
        return
    import dask

    preloads = list(dask.config.get("distributed.worker.preload", []) or [])
    with dask.config.set({"distributed.worker.preload": [*preloads, __name__]}):
        yield


def dask_setup(worker) -> None:
    """Preload of the local workers of ``run --scheduler local:N`` (see _quiet_local_workers).

    Ignore SIGINT in the worker process (its main thread runs this), and drop the worker's
    warnings about the chunks the client cancelled on purpose after a Ctrl-C.
    """
    import logging
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.getLogger("distributed.worker.state_machine").addFilter(_CancelledTaskFilter())


class _CancelledTaskFilter:
    """Drop "Async instruction ... ended with CancelledError" records (cancelled chunks)."""

    def filter(self, record) -> bool:
        return "ended with CancelledError" not in record.getMessage()


def _counts_text(counts: dict) -> str:
    return ", ".join(f"{label} {count:,}" for label, count in counts.items()) or "none"


def _print_rows(rows) -> None:
    width = max(len(name) for name, _ in rows) + 2
    for name, text in rows:
        print(f"{name:<{width}}{text}")


# --- info, verify ---------------------------------------------------------------------------

def _info(args, parser) -> int:
    from .study import sink

    try:
        summary = sink.info(args.directory)
    except ValueError as exc:
        parser.error(str(exc))
    done = "complete" if summary["cases_done"] == summary["n_cases"] else "incomplete"
    versions = summary["versions"]
    _print_rows([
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
    ])
    return 0


def _verify(args, parser) -> int:
    from .study import verify

    try:
        report = verify(args.directory)
    except ValueError as exc:  # not a study directory at all
        parser.error(str(exc))
    print(report.summary())
    if not report.ok:
        print(f"softparticles verify: {len(report.problems)} problem(s); rerun the study "
              "(softparticles run) to recompute the damaged parts", file=sys.stderr)
        return 1
    return 0


# --- plot -----------------------------------------------------------------------------------

def _plot(args, parser) -> int:
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:  # a dependency: a broken install
        print("softparticles plot: needs matplotlib (pip install matplotlib)", file=sys.stderr)
        return 1
    from .datasets import combine
    from .plots import phase_diagram, query_cases
    from .study import load

    if args.output is not None:
        _check_image_file(args.output, parser)
    frames = []
    for directory in args.directories:
        try:
            df = load(directory)
        except ValueError as exc:
            parser.error(str(exc))
        if len(df) < df.attrs["n_cases"]:
            refine = df.attrs["spec"]["sampling"]["method"] == "refine"
            print(f"note: {directory}: the study is incomplete ({len(df):,} of "
                  f"{df.attrs['n_cases']:,} cases{' planned so far' if refine else ''})",
                  file=sys.stderr)
        frames.append(df)
    try:
        df = combine(frames) if len(frames) > 1 else frames[0]
    except ValueError as exc:
        parser.error(f"DIR: {str(exc).partition(': ')[2]}")
    if df.empty:
        parser.error(f"{' '.join(map(str, args.directories))}: no finished cases yet")
    options = _plot_options(args, parser)
    if args.output is None:
        _check_image_file(options["output"], parser)
    if options["where"]:
        try:
            df = query_cases(df, options["where"], "--where")
        except ValueError as exc:
            parser.error(str(exc))
    try:
        fig = phase_diagram(df, options["x"], options["y"], color=options["color"],
                            logx=args.logx, logy=args.logy, facet=options["facet"],
                            boundary=options["boundary"])
    except ValueError as exc:
        parser.error(_cli_message(str(exc)))
    output = options["output"]
    fig.savefig(output, dpi=150)
    for directory in args.directories:
        if (output.resolve().parent == directory.resolve()
                and not output.name.startswith(("_", "."))):
            print(f"note: {output.name} is inside the dataset directory, so "
                  f"pandas.read_parquet({str(directory)!r}) will try to read it as Parquet "
                  "and fail; name it _*.png or write it elsewhere (softparticles.load is not "
                  "affected)", file=sys.stderr)
    print(f"wrote {output}")
    return 0


def _plot_options(args, parser) -> dict:
    """x, y, color, where, facet, boundary, output: given, else the [plot] section's.

    The section (of the first dataset that has one) is used only when neither --x nor --y is
    given; then every option not given takes its value.
    """
    given = {"x": args.x, "y": args.y, "color": args.color, "where": args.where,
             "facet": args.facet, "boundary": args.boundary, "output": args.output}
    section = None
    if args.x is None and args.y is None:
        section = next(filter(None, map(_plot_section, args.directories)), None)
        if section is None:
            parser.error("--x, --y: required (the dataset has no [plot] section to take "
                         "them from)")
    elif args.x is None or args.y is None:
        parser.error(f"{'--x' if args.x is None else '--y'}: required with "
                     f"{'--y' if args.x is None else '--x'}")
    options = dict(given)
    if section is not None:
        from .plots import study_plot_path

        defaults = {**section, "boundary": section.get("boundary", False),
                    "output": study_plot_path(args.directories[0], section)}
        options = {key: defaults.get(key) if value is None else value
                   for key, value in given.items()}
    if options["output"] is None:
        parser.error("-o/--output: required when --x and --y are given (the image file, "
                     "e.g. -o phase.png)")
    options["color"] = options["color"] or "regime"
    options["boundary"] = bool(options["boundary"])
    return options


def _plot_section(directory: Path) -> dict | None:
    """The validated ``[plot]`` section of the study file kept in a dataset, if any.

    The manifest's spec leaves it out (it does not change the results); the copy of the
    study file (``_spec.toml``) keeps it.
    """
    from .study import read_spec, sink

    path = directory / sink.SPEC_COPY_NAME
    if not path.is_file():
        return None
    try:
        return read_spec(path)[0]["plot"]
    except ValueError:  # written by another version: use no defaults rather than fail
        return None


def _check_image_file(path: Path, parser) -> None:
    from matplotlib.figure import Figure

    formats = Figure().canvas.get_supported_filetypes()
    if path.suffix.lower().lstrip(".") not in formats:
        parser.error(f"--output: unsupported image type {path.suffix!r}; use one of "
                     f"{', '.join('.' + ext for ext in formats)}")
    _check_output_file(path, "--output", parser)


# --- cache-clear, main ----------------------------------------------------------------------

def _cache_clear(args, parser) -> int:
    from ._jit import cache_dirs, cache_files

    removed = cache_files()
    for path in removed:
        path.unlink(missing_ok=True)
    where = ", ".join(str(folder) for folder in cache_dirs())
    print(f"removed {len(removed)} numba cache files from {where}")
    return 0


_COMMANDS = {"simulate": _simulate, "run": _run, "info": _info, "verify": _verify,
             "plot": _plot, "cache-clear": _cache_clear}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``softparticles`` command; returns the exit status.

    A Ctrl-C exits with status 130 and no traceback wherever it lands, including the imports
    of numpy, pandas, numba and the study engine, which the subcommands do here.
    """
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        code = _COMMANDS[args.command](args, args.subparser)
        sys.stdout.flush()  # here, so that a closed pipe is caught below, not at exit
    except KeyboardInterrupt:
        return INTERRUPTED
    except BrokenPipeError:
        # The reader went away (`softparticles info DIR | head`): stop quietly, as the Python
        # docs advise, with stdout sent to devnull so that the exit flush cannot fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main())
