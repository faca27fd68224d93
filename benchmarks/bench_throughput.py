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

from softparticles.flows import named_velocity_gradient
from softparticles.settings import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS
from softparticles.study.evaluate import evaluate_chunk

OUTPUT = Path(__file__).resolve().parent / "output"


def case_table(g, aspect_b, aspect_c, theta, phi, flow="shear", lam=None) -> pd.DataFrame:
    """An engine case table from per-case arrays (angles in degrees, psi0 = 0).

    Parameters
    ----------
    g, aspect_b, aspect_c, theta, phi : array_like
        Per-case G, b/a, c/a (NaN in 2-D), theta0 and phi0 in degrees.
    flow : str
        ``"shear"`` or ``"mixed"`` (then ``lam`` gives each case's flow-type parameter).
    lam : array_like, optional
        Per-case lam of the mixed flow.
    """
    g = np.asarray(g, dtype=float)
    n = g.size
    lam_col = np.full(n, np.nan) if lam is None else np.asarray(lam, dtype=float)
    df = pd.DataFrame({"case_id": np.arange(n), "G": g, "aspect_b": aspect_b,
                       "aspect_c": aspect_c, "theta0_deg": theta, "phi0_deg": phi,
                       "psi0_deg": np.zeros(n), "flow": flow, "lam": lam_col})
    if flow == "mixed":
        l0 = np.array([named_velocity_gradient("mixed", float(v)) for v in lam_col])
    else:
        l0 = np.broadcast_to(named_velocity_gradient(flow), (n, 3, 3))
    for i in range(3):
        for j in range(3):
            df[f"L0_{i + 1}{j + 1}"] = l0[:, i, j]
    return df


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
    return case_table(g, aspect_b, aspect_c, theta, phi)


T_END = {2: 200.0, 3: 100.0}
G_EDGES = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0)


def integration_settings(dim: int, **changes) -> dict:
    """The engine's integration defaults with the workload's t_end and rtol 1e-6."""
    return {**INTEGRATION_DEFAULTS, "t_end": T_END[dim], "rtol": 1e-6, **changes}


def measure(dim: int, cases: pd.DataFrame, threads: int, integration: dict | None = None,
            classification: dict | None = None) -> tuple[float, pd.DataFrame]:
    """Wall time of one evaluate_chunk call over all cases (after a warm-up call).

    Parameters
    ----------
    dim : int
    cases : pandas.DataFrame
        Engine case table, e.g. from :func:`workload`.
    threads : int
        numba threads for the call.
    integration, classification : dict, optional
        Engine settings; by default :func:`integration_settings` and the engine's
        classification defaults (early termination on).

    Returns
    -------
    wall : float
        Seconds.
    result : pandas.DataFrame
        The engine's summary table.
    """
    integration = integration_settings(dim) if integration is None else integration
    classification = CLASSIFICATION_DEFAULTS if classification is None else classification
    evaluate_chunk(cases.iloc[:2], dim, integration, classification, threads)
    start = time.perf_counter()
    result = evaluate_chunk(cases, dim, integration, classification, threads)
    return time.perf_counter() - start, result


def thread_scaling(sizes, threads=(1, 2)):
    """Throughput of W2 and W3 with 1 and 2 threads.

    Parameters
    ----------
    sizes : dict
        Number of cases per dimension, e.g. ``{2: 4000, 3: 800}``.
    threads : tuple of int

    Returns
    -------
    rows : list of dict
        One per (workload, threads): ``dim, threads, cases, wall, rate, rhs_per_case,
        ns_per_rhs, efficiency`` (efficiency None for the first thread count).
    results : dict
        The engine's summary table of the last thread count, per dimension.
    """
    rows, results = [], {}
    for dim, n in sizes.items():
        cases = workload(dim, n)
        rate1 = None
        for nt in threads:
            wall, result = measure(dim, cases, nt)
            rhs = int(result["n_rhs"].sum())
            rate = n / wall
            rate1 = rate if rate1 is None else rate1
            rows.append({"dim": dim, "threads": nt, "cases": n, "wall": wall, "rate": rate,
                         "rhs_per_case": rhs / n, "ns_per_rhs": wall * nt / rhs * 1e9,
                         "efficiency": None if nt == threads[0]
                         else rate / (nt / threads[0] * rate1)})
        results[dim] = result
    return rows, results


def cost_by_g(result: pd.DataFrame, edges=G_EDGES):
    """Mean RHS evaluations per case and share of all evaluations, by G interval."""
    by_g = result.groupby(pd.cut(result["G"], list(edges)), observed=True)["n_rhs"]
    share = by_g.sum() / result["n_rhs"].sum()
    return by_g.mean(), share, by_g.size()


def render_scaling(rows):
    """Markdown table of :func:`thread_scaling` rows."""
    lines = ["| workload | threads | cases | wall s | cases/s | RHS/case | ns/RHS | efficiency |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        eff = "" if r["efficiency"] is None else f"{r['efficiency']:.0%}"
        lines.append(f"| W{r['dim']} | {r['threads']} | {r['cases']} | {r['wall']:.2f} | "
                     f"{r['rate']:.0f} | {r['rhs_per_case']:.0f} | {r['ns_per_rhs']:.0f} | "
                     f"{eff} |")
    return "\n".join(lines)


def render_cost_by_g(dim, result, note="2 threads"):
    """Markdown of the cost by G interval and the regime counts of one result table."""
    mean, share, count = cost_by_g(result)
    lines = [f"W{dim}: RHS evaluations per case by G ({note}), and share of cost", "",
             "| G | cases | RHS/case | share of cost |", "|---|---|---|---|"]
    lines += [f"| {interval} | {c} | {m:.0f} | {s:.0%} |"
              for interval, c, m, s in zip(mean.index, count, mean, share, strict=True)]
    lines += ["", "regimes: " + ", ".join(f"{k} {v}"
                                          for k, v in result["regime"].value_counts().items())]
    return "\n".join(lines)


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
    ]
    rows, results = thread_scaling({2: args.cases_2d, 3: args.cases_3d})
    lines.append(render_scaling(rows))
    for dim, result in results.items():
        lines += ["", render_cost_by_g(dim, result)]
    lines += ["", f"1-min load average at end {os.getloadavg()[0]:.2f}"]
    text = "\n".join(lines) + "\n"
    OUTPUT.mkdir(exist_ok=True)
    (OUTPUT / "throughput.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
