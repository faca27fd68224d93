"""Throughput of the batch engine on W2- and W3-like workloads, 1 and 2 threads.

W2: 2-D shear, G log-uniform in [1e-2, 10], initial b/a uniform in [0.1, 1], initial angle 0 or
45 degrees, t_end 200, rtol 1e-6. W3: 3-D shear, G log-uniform in [1e-2, 10], b/a and c/a
uniform in [0.1, 1], in-plane angle uniform in [0, 90] degrees and out-of-plane angle uniform in
[0, 30] degrees, t_end 100, rtol 1e-6. Early termination on (the engine's defaults).

Reports cases/s, right-hand-side evaluations per case, ns per RHS (wall time x threads / RHS),
parallel efficiency 1 -> 2 threads, and the cost by G decade. Run::

    .venv/bin/python benchmarks/bench_throughput.py [--cases-2d 4000] [--cases-3d 800]

Writes ``benchmarks/output/throughput.md``. Numbers are only comparable within one run.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numba
import numpy as np
import pandas as pd

from softparticles.engine import (
    CLASSIFICATION_DEFAULTS,
    INTEGRATION_DEFAULTS,
    evaluate_chunk,
)
from softparticles.flows import named_velocity_gradient

OUTPUT = Path(__file__).resolve().parent / "output"


def workload(dim: int, n: int, seed: int = 0) -> pd.DataFrame:
    """Random cases of the W2 (dim 2) or W3 (dim 3) workload as an engine case table."""
    rng = np.random.default_rng(seed)
    g = 10.0 ** rng.uniform(-2.0, 1.0, n)
    aspect_b = rng.uniform(0.1, 1.0, n)
    if dim == 2:
        aspect_c = np.full(n, np.nan)
        theta = rng.choice([0.0, 45.0], n)
        phi = np.zeros(n)
    else:
        aspect_c = rng.uniform(0.1, 1.0, n)
        theta = rng.uniform(0.0, 90.0, n)
        phi = rng.uniform(0.0, 30.0, n)
    l0 = named_velocity_gradient("shear")
    df = pd.DataFrame({"case_id": np.arange(n), "G": g, "aspect_b": aspect_b,
                       "aspect_c": aspect_c, "theta0_deg": theta, "phi0_deg": phi,
                       "psi0_deg": np.zeros(n), "flow": "shear", "lam": np.nan})
    for i in range(3):
        for j in range(3):
            df[f"L0_{i + 1}{j + 1}"] = l0[i, j]
    return df


def measure(dim: int, cases: pd.DataFrame, threads: int) -> tuple[float, pd.DataFrame]:
    """Wall time of one evaluate_chunk call over all cases (after a warm-up call)."""
    integration = {**INTEGRATION_DEFAULTS, "t_end": 200.0 if dim == 2 else 100.0, "rtol": 1e-6}
    evaluate_chunk(cases.iloc[:2], dim, integration, CLASSIFICATION_DEFAULTS, threads)
    start = time.perf_counter()
    result = evaluate_chunk(cases, dim, integration, CLASSIFICATION_DEFAULTS, threads)
    return time.perf_counter() - start, result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases-2d", type=int, default=4000)
    parser.add_argument("--cases-3d", type=int, default=800)
    args = parser.parse_args(argv)
    lines = [
        "# Batch-engine throughput",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"numba {numba.__version__}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
        f"1-min load average at start {os.getloadavg()[0]:.2f}",
        "",
        "| workload | threads | cases | wall s | cases/s | RHS/case | ns/RHS | efficiency |",
        "|---|---|---|---|---|---|---|---|",
    ]
    buckets = []
    for dim, n in ((2, args.cases_2d), (3, args.cases_3d)):
        cases = workload(dim, n)
        rate1 = None
        for threads in (1, 2):
            wall, result = measure(dim, cases, threads)
            rhs = result["n_rhs"].sum()
            rate = n / wall
            rate1 = rate if threads == 1 else rate1
            eff = f"{rate / (threads * rate1):.0%}" if rate1 else ""
            lines.append(f"| W{dim} | {threads} | {n} | {wall:.2f} | {rate:.0f} | "
                         f"{rhs / n:.0f} | {wall * threads / rhs * 1e9:.0f} | {eff} |")
        by_g = result.groupby(pd.cut(result["G"], [0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0]),
                              observed=True)["n_rhs"]
        share = by_g.sum() / result["n_rhs"].sum()
        buckets.append((dim, by_g.mean(), share, result["regime"].value_counts()))
    for dim, mean, share, regimes in buckets:
        lines += ["", f"W{dim}: RHS evaluations per case by G (2 threads), and share of cost",
                  "", "| G | RHS/case | share of cost |", "|---|---|---|"]
        lines += [f"| {interval} | {m:.0f} | {s:.0%} |"
                  for interval, m, s in zip(mean.index, mean, share, strict=True)]
        lines += ["", "regimes: " + ", ".join(f"{k} {v}" for k, v in regimes.items())]
    lines += ["", f"1-min load average at end {os.getloadavg()[0]:.2f}"]
    text = "\n".join(lines) + "\n"
    OUTPUT.mkdir(exist_ok=True)
    (OUTPUT / "throughput.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
