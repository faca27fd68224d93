"""Steady-flow results of two checkouts, compared bit for bit.

Runs :func:`softparticles.engine.evaluate_chunk` on a few hundred 2-D and 3-D cases (the W2/W3
workloads of ``bench_throughput``, a few stiff cases at G < 0.01, planar extension and mixed
flows) with each of the methods auto, dopri5, rodas4 and dop853, and ``simulate`` on a few
trajectories, with whatever ``softparticles`` is on the path; ``compare`` then checks two such
result files with ``pandas.testing.assert_frame_equal(check_exact=True)``. Columns that only
the newer checkout writes are reported, not compared. Run::

    PYTHONPATH=/path/to/checkout-a/src python benchmarks/steady_bit_identity.py run a.pkl
    PYTHONPATH=/path/to/checkout-b/src python benchmarks/steady_bit_identity.py run b.pkl
    python benchmarks/steady_bit_identity.py compare a.pkl b.pkl
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_throughput import case_table, workload  # sibling module

METHODS = ("auto", "dopri5", "rodas4", "dop853")
T_END = {2: 100.0, 3: 60.0}


def cases(dim: int) -> pd.DataFrame:
    """The compared cases of one dimension: W2/W3-like, stiff, extensional and mixed."""
    rng = np.random.default_rng(7 + dim)
    base = workload(dim, 60 if dim == 2 else 40, seed=dim)
    n_stiff = 12
    stiff = case_table(10.0 ** rng.uniform(-3.5, -2.0, n_stiff), rng.uniform(0.3, 1.0, n_stiff),
                       np.full(n_stiff, np.nan) if dim == 2 else rng.uniform(0.3, 1.0, n_stiff),
                       rng.uniform(0.0, 90.0, n_stiff), np.zeros(n_stiff))
    n_ext = 10
    ext = case_table(10.0 ** rng.uniform(-2.0, 0.0, n_ext), rng.uniform(0.5, 1.0, n_ext),
                     np.full(n_ext, np.nan) if dim == 2 else np.ones(n_ext),
                     rng.uniform(0.0, 90.0, n_ext), np.zeros(n_ext), flow="planar_extension")
    mixed = case_table(10.0 ** rng.uniform(-2.0, 0.5, n_ext), rng.uniform(0.3, 1.0, n_ext),
                       np.full(n_ext, np.nan) if dim == 2 else rng.uniform(0.3, 1.0, n_ext),
                       rng.uniform(0.0, 90.0, n_ext), np.zeros(n_ext), flow="mixed",
                       lam=rng.uniform(-0.8, 0.8, n_ext))
    table = pd.concat([base, stiff, ext, mixed], ignore_index=True)
    table["case_id"] = np.arange(len(table))
    table["flow"] = table["flow"].astype("string")
    return table


TRAJECTORIES = (
    {"G": 0.3, "dim": 2, "t_end": 30.0},
    {"G": 0.1, "dim": 3, "axes": (2.0, 1.0, 0.5), "orientation_deg": (30.0, 10.0, 5.0),
     "t_end": 40.0},
    {"G": 0.002, "dim": 3, "method": "rodas4", "t_end": 20.0},
    {"G": 0.5, "dim": 3, "flow": "planar_extension", "method": "dop853", "t_end": 10.0},
    {"G": 0.2, "dim": 2, "flow": "mixed", "lam": 0.3, "method": "dopri5", "t_end": 20.0,
     "axes": (1.5, 1.0 / 1.5)},
    {"G": 0.05, "dim": 3, "axes": (1.2, 1.0, 1.0 / 1.2), "shape_tensors": "quadrature",
     "t_end": 2.0, "n_out": 21},
)


def run(out: Path) -> None:
    from softparticles import simulate
    from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS, evaluate_chunk

    results = {}
    start = time.perf_counter()
    for dim in (2, 3):
        table = cases(dim)
        for method in METHODS:
            integration = {**INTEGRATION_DEFAULTS, "t_end": T_END[dim], "rtol": 1e-6,
                           "method": method}
            results[f"chunk dim={dim} method={method}"] = evaluate_chunk(
                table, dim, integration, dict(CLASSIFICATION_DEFAULTS), threads=2)
            print(f"dim {dim} {method}: {len(table)} cases, {time.perf_counter() - start:.0f} s",
                  flush=True)
    for k, kwargs in enumerate(TRAJECTORIES):
        df = simulate(**kwargs)
        results[f"simulate {k} {kwargs}"] = df
    with out.open("wb") as fh:
        pickle.dump(results, fh)
    print(f"wrote {out} ({len(results)} frames)")


def compare(old: Path, new: Path) -> int:
    a = pickle.loads(old.read_bytes())
    b = pickle.loads(new.read_bytes())
    assert a.keys() == b.keys(), (a.keys() ^ b.keys())
    rows = 0
    for key in a:
        extra = [c for c in b[key].columns if c not in a[key].columns]
        pd.testing.assert_frame_equal(a[key], b[key][list(a[key].columns)], check_exact=True)
        rows += len(a[key])
        print(f"identical: {key} ({len(a[key])} rows x {a[key].shape[1]} columns)"
              + (f"; new columns not compared: {', '.join(extra)}" if extra else ""))
    print(f"all {len(a)} frames identical ({rows} rows)")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("out", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    args = parser.parse_args(argv)
    if args.command == "run":
        run(args.out)
        return 0
    return compare(args.old, args.new)


if __name__ == "__main__":
    raise SystemExit(main())
