"""Command-line interface: ``softparticles simulate ...`` and ``softparticles cache-clear``.

Bad arguments exit with status 2 and a message naming the argument, before any compilation.
"""

from __future__ import annotations

import argparse
import json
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
    if df.attrs["status"] != "success":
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


def _cache_clear() -> int:
    from ._jit import PACKAGE_DIR, cache_files

    removed = cache_files()
    for path in removed:
        path.unlink(missing_ok=True)
    print(f"removed {len(removed)} numba cache files under {PACKAGE_DIR}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``softparticles`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "simulate":
        return _simulate(args, parser)
    return _cache_clear()


if __name__ == "__main__":
    sys.exit(main())
