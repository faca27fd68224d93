"""Throughput with time-dependent flows: steady studies side by side, an SAOS study's cases/s.

``steady`` times the W2 and W3 workloads of ``bench_throughput`` (2 threads, after a warm-up
call) with whatever ``softparticles`` is on the path, and prints one JSON line: run it
alternately with two checkouts to compare them in the same session::

    for i in 1 2 3; do
        PYTHONPATH=/path/to/main/src python benchmarks/bench_flows.py steady --label main
        PYTHONPATH=src python benchmarks/bench_flows.py steady --label branch
    done

``saos`` runs an oscillatory study over the Pipkin plane: a log grid of strain amplitude
``gamma_0`` in [1e-2, 10] x Deborah number ``De = omega G`` in [1e-2, 1e2] (``G = De gamma_0``),
an initially spherical 3-D particle in oscillatory shear, the engine's defaults (rtol 1e-6,
``periodic_tol`` 1e-5, early termination), and prints cases/s, RHS per case and cycles per
case by decade of De, and the regimes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_throughput import case_table, measure, workload  # sibling module

SIZES = {2: 8000, 3: 2000}


def steady(label: str, sizes=SIZES, threads: int = 2) -> dict:
    """cases/s of the W2 and W3 workloads (2 threads by default); the process's CPU seconds.

    The CPU time (all threads) is less sensitive than the wall time to other jobs on the
    machine, which take cores but not this process's CPU time.
    """
    out = {"label": label, "threads": threads, "load": os.getloadavg()[0]}
    for dim, n in sizes.items():
        cases = workload(dim, n)
        measure(dim, cases.iloc[:2], threads)  # compile or load the cache
        cpu = time.process_time()
        wall, result = measure(dim, cases, threads)
        cpu = time.process_time() - cpu
        out[f"W{dim}"] = {"cases": n, "wall": wall, "rate": n / wall, "cpu": cpu,
                          "cpu_ms_per_case": 1e3 * cpu / n,
                          "rhs_per_case": float(result["n_rhs"].mean())}
    return out


def pipkin_cases(n_gamma: int, n_de: int, dim: int = 3):
    """The oscillatory cases of a gamma_0 x De log grid (sphere, shear)."""
    gamma0, de = np.meshgrid(np.geomspace(1e-2, 10.0, n_gamma), np.geomspace(1e-2, 1e2, n_de),
                             indexing="ij")
    gamma0, de = gamma0.ravel(), de.ravel()
    n = gamma0.size
    cases = case_table(de * gamma0, np.ones(n), np.ones(n) if dim == 3 else np.full(n, np.nan),
                       np.zeros(n), np.zeros(n))
    cases["protocol"] = "oscillatory"
    cases["omega"] = 1.0 / gamma0
    cases["strain_amplitude"] = gamma0
    cases["De"] = de
    return cases


def saos(n_gamma: int, n_de: int, dim: int = 3) -> dict:
    """cases/s of the oscillatory study over the Pipkin plane."""
    from softparticles.engine import evaluate_chunk

    cases = pipkin_cases(n_gamma, n_de, dim)
    integration = {"t_end": math.inf, "rtol": 1e-6, "atol": 1e-9, "max_steps": 10**7}
    evaluate_chunk(cases.iloc[:2], dim, integration, {}, 2)  # compile or load the cache
    start = time.perf_counter()
    result = evaluate_chunk(cases, dim, integration, {}, 2)
    wall = time.perf_counter() - start
    decades = np.floor(np.log10(result["De"]) + 1e-9).astype(int)
    by_de = {f"1e{d}": {"cases": int((decades == d).sum()),
                        "rhs_per_case": float(result["n_rhs"][decades == d].mean()),
                        "cycles_per_case": float(result["n_cycles"][decades == d].mean())}
             for d in sorted(set(decades))}
    return {"cases": len(cases), "wall": wall, "rate": len(cases) / wall,
            "rhs_per_case": float(result["n_rhs"].mean()),
            "cycles_per_case": float(result["n_cycles"].mean()),
            "regimes": result["regime"].value_counts().to_dict(),
            "steppers": result["stepper"].value_counts().to_dict(), "by_De": by_de,
            "load": os.getloadavg()[0]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("steady")
    s.add_argument("--label", default="")
    s.add_argument("--threads", type=int, default=2)
    s.add_argument("--cases-2d", type=int, default=SIZES[2])
    s.add_argument("--cases-3d", type=int, default=SIZES[3])
    o = sub.add_parser("saos")
    o.add_argument("--n-gamma", type=int, default=100)
    o.add_argument("--n-de", type=int, default=100)
    o.add_argument("--dim", type=int, default=3, choices=(2, 3))
    args = parser.parse_args(argv)
    if args.command == "steady":
        result = steady(args.label, {2: args.cases_2d, 3: args.cases_3d}, args.threads)
    else:
        result = saos(args.n_gamma, args.n_de, args.dim)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
