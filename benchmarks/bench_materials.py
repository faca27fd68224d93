"""Cost of viscous and Gent particles in the batch engine, side by side with a reference checkout.

W2/W3-like workloads (``bench_throughput.workload``: 2-D and 3-D shear, G log-uniform in
[1e-2, 10], random initial shapes and angles; t_end 200 / 100, rtol 1e-6, early termination on,
2 threads) run in a fresh process per measurement, alternating between the checkouts, so that
the machine's load (shared, noisy) hits both alike::

    .venv/bin/python benchmarks/bench_materials.py --ref /tmp/main-ref/src --pairs 3

Particles (``--particles``): ``neo`` the seed's (neo-Hookean, kappa = 0; run with both
checkouts), and, with this checkout only, ``gent_inf`` (Gent with Jm = inf: the same physics as
``neo`` through the Gent kernel, so any difference is the law's cost), ``kappa`` (viscosity
ratio log-uniform in [1e-2, 1e2] per case), ``gent`` (Jm log-uniform in [5, 50]) and
``kappa_gent`` (both). The physics of the last three differs (other regimes, other stiffness),
so their cases/s are not comparable with ``neo``'s: nanoseconds per right-hand-side evaluation
are (CPU time of the process / RHS evaluations; CPU time, unlike wall time, does not count
the time other jobs hold the cores).

Prints a Markdown table (median and range over the pairs) and writes it to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
PARTICLES = ("neo", "gent_inf", "kappa", "gent", "kappa_gent")
SIZES = {2: 4000, 3: 800}
T_END = {2: 200.0, 3: 100.0}


def _particle_columns(particle: str, n: int, seed: int):
    """Per-case viscosity ratio and Jm of a particle kind (None: the default particle)."""
    import numpy as np

    rng = np.random.default_rng(100 + seed)
    kappa = np.zeros(n)
    jm = np.full(n, np.inf)
    if particle in ("kappa", "kappa_gent"):
        kappa = 10.0 ** rng.uniform(-2.0, 2.0, n)
    if particle in ("gent", "kappa_gent"):
        jm = 10.0 ** rng.uniform(np.log10(5.0), np.log10(50.0), n)
    return kappa, jm


def _run_direct(dim, cases, particle, integration, classification, threads):
    """The batch kernel with the particle's parameters (what ``evaluate_chunk`` does)."""
    import numpy as np

    from softparticles.codes import MATERIAL_GENT, model_code
    from softparticles.engine import summary_frame
    from softparticles.kernels.drivers.batch import run_batch, settings_vector
    from softparticles.kernels.model.params import pack_params
    from softparticles.settings import stepper_codes, stiff_threshold, stiffness_G

    n = len(cases)
    kappa, jm = _particle_columns(particle, n, dim)
    material = MATERIAL_GENT if particle in ("gent", "gent_inf", "kappa_gent") else 0
    g = cases["G"].to_numpy(np.float64)
    shapes = np.empty((n, 5))
    shapes[:, 0] = cases["aspect_b"].to_numpy(np.float64)
    shapes[:, 1] = cases["aspect_c"].to_numpy(np.float64) if dim == 3 else 1.0
    shapes[:, 2:] = np.radians(cases[["theta0_deg", "phi0_deg", "psi0_deg"]].to_numpy(np.float64))
    l0 = np.empty((n, 3, 3))
    for i in range(3):
        for j in range(3):
            l0[:, i, j] = cases[f"L0_{i + 1}{j + 1}"].to_numpy(np.float64)
    settings = settings_vector({**integration, **classification})
    steppers = stepper_codes(integration["method"], stiffness_G(g, kappa, dim),
                             stiff_threshold(integration.get("stiff_below_G"), dim))
    floats, ints = run_batch(model_code(dim, 0, material), shapes, pack_params(g, l0, kappa, jm),
                             settings, steppers, threads)
    return summary_frame(cases, floats, ints)


def worker(particle: str, dims, threads: int) -> dict:
    """One measurement in this process: each workload once after a warm-up; JSON-able."""
    from bench_throughput import workload

    from softparticles.engine import (
        CLASSIFICATION_DEFAULTS,
        INTEGRATION_DEFAULTS,
        evaluate_chunk,
    )

    out = {}
    for dim in dims:
        cases = workload(dim, SIZES[dim])
        integration = {**INTEGRATION_DEFAULTS, "t_end": T_END[dim], "rtol": 1e-6}
        classification = dict(CLASSIFICATION_DEFAULTS)

        def run(part, dim=dim, integration=integration, classification=classification):
            if particle == "neo":
                return evaluate_chunk(part, dim, integration, classification, threads)
            return _run_direct(dim, part, particle, integration, classification, threads)

        run(cases.iloc[:4])  # compile or load the kernels
        start, cpu_start = time.perf_counter(), time.process_time()
        result = run(cases)
        wall = time.perf_counter() - start
        cpu = time.process_time() - cpu_start
        out[f"W{dim}"] = {"wall": wall, "cpu": cpu, "cases": len(cases),
                          "rhs": int(result["n_rhs"].sum()),
                          "regimes": result["regime"].value_counts().to_dict(),
                          "failed": int((result["status"] != "ok").sum())}
    return out


def _measure(src: Path, particle: str, dims, threads: int) -> dict:
    env = {**os.environ, "PYTHONPATH": f"{src}{os.pathsep}{HERE}"}
    code = (f"import json, bench_materials as b; "
            f"print(json.dumps(b.worker({particle!r}, {list(dims)!r}, {threads})))")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _git_head(src: Path) -> str:
    try:
        return subprocess.run(["git", "-C", str(src), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


def _stats(values):
    return statistics.median(values), min(values), max(values)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ref", type=Path, required=True, help="src/ of the reference checkout")
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--dims", default="2,3")
    parser.add_argument("--particles", default=",".join(PARTICLES))
    parser.add_argument("--out", type=Path, default=HERE / "output" / "materials.md")
    args = parser.parse_args(argv)
    dims = [int(d) for d in args.dims.split(",")]
    particles = args.particles.split(",")
    runs = {("ref", "neo"): [], **{("new", p): [] for p in particles}}
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    load_start = os.getloadavg()[0]
    for k in range(args.pairs):
        for key in runs:
            src = args.ref if key[0] == "ref" else SRC
            result = _measure(src, key[1], dims, args.threads)
            runs[key].append(result)
            walls = ", ".join(f"{w}: {r['wall']:.2f} s" for w, r in result.items())
            print(f"pair {k + 1}: {key[0]} {key[1]}: {walls}", flush=True)
    lines = [
        "| checkout | particle | workload | cases | wall s, median [min, max] | cases/s | "
        "RHS/case | CPU ns/RHS, median [min, max] | vs reference neo (CPU) | "
        "vs this checkout's neo (CPU ns/RHS) | failed | regimes |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    ref_cpu = {w: statistics.median(r[w]["cpu"] for r in runs[("ref", "neo")])
               for w in runs[("ref", "neo")][0]}
    neo_ns = {w: statistics.median(r[w]["cpu"] / r[w]["rhs"] * 1e9 for r in runs[("new", "neo")])
              for w in runs[("ref", "neo")][0]} if ("new", "neo") in runs else {}
    for (tree, particle), results in runs.items():
        for w in results[0]:
            walls = [r[w]["wall"] for r in results]
            rhs = results[0][w]["rhs"]
            cases = results[0][w]["cases"]
            ns = [r[w]["cpu"] / r[w]["rhs"] * 1e9 for r in results]
            mw, lo, hi = _stats(walls)
            mn, nlo, nhi = _stats(ns)
            mc = statistics.median(r[w]["cpu"] for r in results)
            vs_neo = f"{mn / neo_ns[w]:.3f}" if w in neo_ns else ""
            regimes = ", ".join(f"{k} {v}" for k, v in sorted(results[0][w]["regimes"].items()))
            lines.append(
                f"| {tree} | {particle} | {w} | {cases} | {mw:.2f} [{lo:.2f}, {hi:.2f}] | "
                f"{cases / mw:.0f} | {rhs / cases:.0f} | {mn:.0f} [{nlo:.0f}, {nhi:.0f}] | "
                f"{mc / ref_cpu[w]:.3f} | {vs_neo} | {results[0][w]['failed']} | {regimes} |")
    header = [
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"{started}; 1-min load average {load_start:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end.",
        f"Reference: {args.ref} ({_git_head(args.ref)}); this checkout: {_git_head(SRC)}. "
        f"{args.pairs} rounds, each running every row once in a fresh process (warm numba "
        f"cache), {args.threads} threads.",
        "",
    ]
    text = "\n".join(header + lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
