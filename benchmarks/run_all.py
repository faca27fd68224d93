"""The whole benchmark suite in one command: a Markdown report and PNG plots.

Usage::

    .venv/bin/python benchmarks/run_all.py           # full run, about 15-22 minutes
    .venv/bin/python benchmarks/run_all.py --quick   # smoke run, about 4 minutes

Writes ``benchmarks/output/report.md`` and ``benchmarks/output/*.png`` (git-ignored); progress
goes to stderr. Every ratio in the report is between numbers measured in this run, on this
machine, on the same cases. Nothing is asserted: the targets table says met or missed.
``benchmarks/README.md`` explains every section.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import pandas as pd
from _common import (
    OUTPUT_DIR,
    _sig,
    cpu_info,
    git_state,
    load_average,
    load_naive,
    machine_line,
    peak_rss_mb,
    spread,
    table,
    time_min,
)

BENCH_DIR = Path(__file__).resolve().parent
FLOP_COUNT = BENCH_DIR.parent / "research" / "flop_count.py"
REPORT = OUTPUT_DIR / "report.md"
RTOL_STUDY = 1e-6
#: Work-precision group of numbalsoda on benchmarks/prototype.py's right-hand side (3-D).
PROTOTYPE_GROUP = "baseline 3, prototype rhs"


@dataclass(frozen=True)
class Plan:
    """Sizes of one run (``FULL`` or ``QUICK``).

    Attributes
    ----------
    name : str
    flop_states : int
        Random states per dimension for the flop count.
    thread_sizes : dict
        Cases per dimension for the 1 -> 2 thread comparison (also baseline 3's case sets).
    scaling_sizes : dict
        Numbers of cases per dimension for the growth of cost with the number of cases.
    decade_cases : dict
        Cases per G decade and dimension for the cost by G.
    w3x_grid : tuple
        (number of lam values, number of G values) of the W3x grid, each for two shapes.
    wp_cases : int
        Cases per workload in the work-precision sample (G log-spaced over [1e-2, 10]).
    wp_rtols : tuple
        Tolerances of the work-precision diagrams.
    naive_rtols : tuple
        The subset at which baseline 1 (numpy right-hand side, slow) runs.
    agreement_cases : dict
        Cases per dimension for the regime and period agreement.
    repeat_fast : int
        Repetitions (minimum taken) of the compiled methods in the work-precision runs.
    engine_repeat : int
        The work-precision sample is repeated this many times in one engine call, whose time
        is divided by it (amortises the engine's fixed cost per call).
    core_settings : str
        ``"FULL"`` or ``"QUICK"``: the ``bench_core`` settings of the kernel and trajectory
        sections.
    """

    name: str
    flop_states: int
    thread_sizes: dict
    scaling_sizes: dict
    decade_cases: dict
    w3x_grid: tuple
    wp_cases: int
    wp_rtols: tuple
    naive_rtols: tuple
    agreement_cases: dict
    repeat_fast: int
    engine_repeat: int
    core_settings: str

    @property
    def core(self):
        """The ``bench_core.Settings`` of this plan (imported late: it loads the kernels)."""
        import bench_core

        return getattr(bench_core, self.core_settings)


FULL = Plan(
    name="full", flop_states=200, thread_sizes={2: 4000, 3: 800},
    scaling_sizes={2: (1000, 10_000, 100_000), 3: (1000, 10_000)},
    decade_cases={2: 1000, 3: 200}, w3x_grid=(21, 12), wp_cases=12,
    wp_rtols=(1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9), naive_rtols=(1e-4, 1e-6, 1e-8),
    agreement_cases={2: 500, 3: 200}, repeat_fast=3, engine_repeat=10, core_settings="FULL")
QUICK = Plan(
    name="quick", flop_states=40, thread_sizes={2: 1000, 3: 200},
    scaling_sizes={2: (1000, 10_000), 3: (1000,)}, decade_cases={2: 300, 3: 60},
    w3x_grid=(9, 6), wp_cases=4, wp_rtols=(1e-4, 1e-6, 1e-8), naive_rtols=(1e-6,),
    agreement_cases={2: 100, 3: 40}, repeat_fast=1, engine_repeat=5, core_settings="QUICK")

START = time.perf_counter()


def log(msg):
    """Progress line on stderr with the elapsed time."""
    print(f"[{time.perf_counter() - START:7.1f} s] {msg}", file=sys.stderr, flush=True)


class Sections:
    """Runs the sections, keeps their results, failures, run times and the peak RSS after each.

    A failing section is recorded (its last error line goes into the report) and the run
    goes on, so that one broken part does not cost the others' numbers.
    """

    def __init__(self):
        self.results = {}
        self.failures = {}
        self.seconds = {}
        self.rss = []

    def run(self, name, func, *args):
        """Run ``func(*args)`` as section ``name``; return its result or None."""
        log(name)
        t0 = time.perf_counter()
        try:
            result = func(*args)
        except Exception as exc:  # report and continue: see the class docstring
            traceback.print_exc(file=sys.stderr)
            self.failures[name] = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
            result = None
        self.seconds[name] = time.perf_counter() - t0
        self.results[name] = result
        self.rss.append((name, peak_rss_mb()))
        return result

    def failed(self, name):
        """Markdown line for a failed section, or None."""
        if name in self.failures:
            return f"**This section failed**: `{self.failures[name]}` (traceback on stderr).\n"
        return None


# --------------------------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------------------------


def wp_sample(dim, m, seed=11):
    """Fixed sample for the work-precision runs: G log-spaced (bin midpoints) over [1e-2, 10].

    The other inputs are drawn from the workload's distributions (W2: b/a in [0.1, 1], angle
    0 or 45 degrees; W3: b/a, c/a in [0.1, 1], theta in [0, 90], phi in [0, 30] degrees).
    """
    import bench_throughput as bt

    rng = np.random.default_rng(seed + dim)
    g = 10.0 ** (-2.0 + 3.0 * (np.arange(m) + 0.5) / m)
    aspect_b = rng.uniform(0.1, 1.0, m)
    if dim == 2:
        return bt.case_table(g, aspect_b, np.full(m, np.nan), rng.choice([0.0, 45.0], m),
                             np.zeros(m))
    return bt.case_table(g, aspect_b, rng.uniform(0.1, 1.0, m), rng.uniform(0.0, 90.0, m),
                         rng.uniform(0.0, 30.0, m))


def geometries(cases, dim):
    """Per-case geometry dicts (see ``baselines.case_geometry``)."""
    import baselines

    return [baselines.case_geometry(row, dim) for _, row in cases.iterrows()]


def no_early_stop():
    """The engine's classification defaults with early termination off."""
    from softparticles.settings import CLASSIFICATION_DEFAULTS

    return {**CLASSIFICATION_DEFAULTS, "early_stop": False}


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


def sec_kernels(plan, naive):
    """bench_core sections 1-2 (shape tensors, right-hand side) and this process's first call."""
    import bench_core as core

    rng = np.random.default_rng(core.SEED)
    first = core.bench_first_call()
    shape_rows = core.bench_shape_tensors(rng, plan.core)
    rhs_out = core.bench_rhs(rng, plan.core, naive)
    return {"first": first, "shape_rows": shape_rows, "rhs_out": rhs_out}


def sec_flops(plan):
    """Flops per right-hand side, counted in a separate process (``research/flop_count.py``)."""
    proc = subprocess.run([sys.executable, str(FLOP_COUNT), "--states",
                           str(plan.flop_states)], capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def sec_throughput(plan):
    """Thread scaling of W2/W3 with early termination, and the same cases without it."""
    import bench_throughput as bt

    rows, results = bt.thread_scaling(plan.thread_sizes)
    no_stop = {}
    for dim, n in plan.thread_sizes.items():
        wall, res = bt.measure(dim, bt.workload(dim, n), 2, classification=no_early_stop())
        no_stop[dim] = {"wall": wall, "rate": n / wall, "rhs_per_case": res["n_rhs"].mean(),
                        "ns_per_rhs": wall * 2 / res["n_rhs"].sum() * 1e9}
    return {"rows": rows, "results": results, "no_stop": no_stop}


def sec_numbalsoda(plan):
    """Baseline 3 on the thread-scaling case sets (2 threads), and its RHS call overhead."""
    import baselines
    import bench_core as core
    import bench_throughput as bt

    if baselines.numbalsoda is None:
        return {"error": baselines.NUMBALSODA_ERROR}
    out = {"runs": [], "overhead": [], "version": _version("numbalsoda")}
    rng = np.random.default_rng(core.SEED + 1)
    n = plan.core.n_inputs
    states = {3: core.random_states_3d(rng, n).y, 2: core.random_states_2d(rng, n)}
    data = baselines.case_data([{"G": 0.4, "l0": core.SHEAR}])[0]
    for dim in (3, 2):
        bare_loop = core._loop_rhs_3d if dim == 3 else core._loop_rhs_2d
        bare = core.time_compiled_loop(bare_loop, (states[dim], core.SHEAR, 5.0, 0), n,
                                       plan.core)
        views = core.time_compiled_loop(
            baselines.cfunc_call_loop(baselines.make_cfunc(dim), states[dim].shape[1]),
            (states[dim], data), n, plan.core)
        alloc = core.time_compiled_loop(
            baselines.cfunc_call_loop(baselines.make_cfunc(dim, allocate=True),
                                      states[dim].shape[1]), (states[dim], data), n, plan.core)
        out["overhead"].append({"dim": dim, "bare": bare, "views": views, "alloc": alloc})
    # The prototype on the same 3-D states, as (A, tau), through its cfunc.
    proto_states = np.array([baselines.prototype_state_from_y(y) for y in states[3]])
    out["prototype"] = core.time_compiled_loop(
        baselines.cfunc_call_loop(baselines.make_prototype_cfunc(), 12), (proto_states, data), n,
        plan.core)
    for dim, n_cases in plan.thread_sizes.items():
        cases = bt.workload(dim, n_cases)
        geoms = geometries(cases, dim)
        # The package's rhs; in 3-D also the straightforward prototype (benchmarks/prototype.py).
        for state in ("package", "prototype") if dim == 3 else ("package",):
            cf = (baselines.make_prototype_cfunc() if state == "prototype"
                  else baselines.make_cfunc(dim))
            for solver in ("dop853", "lsoda"):
                r = baselines.run_numbalsoda(solver, dim, geoms, bt.T_END[dim], RTOL_STUDY,
                                             RTOL_STUDY * 1e-3, threads=2, cfunc=cf,
                                             state=state)
                out["runs"].append({"dim": dim, "solver": solver, "rhs": state,
                                    "cases": n_cases, "wall": r["wall"],
                                    "nfev": float(r["nfev"].sum()),
                                    "failed": int((~r["ok"]).sum())})
    return out


def sec_w3x(plan):
    """W3x: 3-D mixed flows, lam in [-1, 1] x G, initially spherical and ellipsoidal."""
    import baselines
    import bench_throughput as bt

    n_lam, n_g = plan.w3x_grid
    lam = np.linspace(-1.0, 1.0, n_lam)
    g = np.logspace(-2.0, 1.0, n_g)
    shapes = {"sphere": (1.0, 1.0, 0.0, 0.0), "ellipsoid b/a 0.5, c/a 0.25": (0.5, 0.25, 30.0,
                                                                               15.0)}
    parts = []
    for name, (wb, wc, th, ph) in shapes.items():
        ll, gg = np.meshgrid(lam, g, indexing="ij")
        m = ll.size
        part = bt.case_table(gg.ravel(), np.full(m, wb), np.full(m, wc), np.full(m, th),
                             np.full(m, ph), flow="mixed", lam=ll.ravel())
        part["shape"] = name
        parts.append(part)
    cases = pd.concat(parts, ignore_index=True)
    cases["case_id"] = np.arange(len(cases))
    shape_col = cases.pop("shape")
    wall, res = bt.measure(3, cases, 2)
    res["shape"] = shape_col.to_numpy()
    out = {"cases": len(cases), "wall": wall, "result": res, "baselines": []}
    if baselines.numbalsoda is not None:
        geoms = geometries(cases, 3)
        cf = baselines.make_cfunc(3)
        # A particle that stretches without bound (extension-dominated flow, large G) makes
        # the explicit solvers stall once it is needle-like; the engine stops it at the
        # max_aspect of its classification. The baselines integrate those cases to the time
        # the engine stopped, all others to t_end.
        stretching = (res["regime"] == "stretching").to_numpy()
        t_ends = np.where(stretching, res["t_stop"].to_numpy(), bt.T_END[3])
        out["n_stretching"] = int(stretching.sum())
        for solver in ("dop853", "lsoda"):
            r = baselines.run_numbalsoda(solver, 3, geoms, t_ends, RTOL_STUDY,
                                         RTOL_STUDY * 1e-3, threads=2, cfunc=cf)
            out["baselines"].append({"solver": solver, "wall": r["wall"],
                                     "nfev": float(r["nfev"].sum()),
                                     "failed": int((~r["ok"]).sum())})
    return out


def sec_scaling(plan):
    """Cost with the number of cases (2 threads) and by G decade."""
    import bench_throughput as bt

    runs, largest, decades = [], {}, []
    for dim, sizes in plan.scaling_sizes.items():
        for n in sizes:
            rss0 = peak_rss_mb()
            wall, res = bt.measure(dim, bt.workload(dim, n, seed=1000 + n), 2)
            runs.append({"dim": dim, "cases": n, "wall": wall, "rate": n / wall,
                         "rhs_per_case": res["n_rhs"].mean(),
                         "ns_per_rhs": wall * 2 / res["n_rhs"].sum() * 1e9,
                         "rss_before": rss0, "rss_after": peak_rss_mb()})
            largest[dim] = res[["G", "n_rhs", "regime"]].copy()
            del res
    for dim, n in plan.decade_cases.items():
        for lo in (-2, -1, 0):
            cases = bt.workload(dim, n, seed=77 + lo)
            cases["G"] = 10.0 ** np.random.default_rng(5 - lo).uniform(lo, lo + 1, n)
            wall, res = bt.measure(dim, cases, 2)
            decades.append({"dim": dim, "decade": (10.0**lo, 10.0 ** (lo + 1)), "cases": n,
                            "wall": wall, "core_ms_per_case": wall * 2 / n * 1e3,
                            "rhs_per_case": res["n_rhs"].mean(),
                            "ns_per_rhs": wall * 2 / res["n_rhs"].sum() * 1e9, "method": ""})
            if lo == -2:  # the stiff decade: also each stepper on its own, same cases
                for name, changes in engine_variants().items():
                    if not changes:
                        continue
                    wall, res = bt.measure(dim, cases, 2, integration=bt.integration_settings(
                        dim, **changes))
                    decades.append({
                        "dim": dim, "decade": (10.0**lo, 10.0 ** (lo + 1)), "cases": n,
                        "wall": wall, "core_ms_per_case": wall * 2 / n * 1e3,
                        "rhs_per_case": res["n_rhs"].mean(),
                        "ns_per_rhs": wall * 2 / res["n_rhs"].sum() * 1e9,
                        "method": name.split(", ", 1)[1]})
    return {"runs": runs, "largest": largest, "decades": decades}


ENGINE = "softparticles engine"


def engine_variants():
    """The engine configurations of the work-precision runs: name -> integration changes.

    The defaults always; where the engine offers a choice of stepper (``settings.METHODS``),
    also every stepper other than the default on its own (for every case).
    """
    from softparticles import settings

    variants = {ENGINE: {}}
    default = settings.INTEGRATION_DEFAULTS.get("method")
    for method in getattr(settings, "METHODS", ()):
        if method not in (default, "auto"):
            variants[f"{ENGINE}, method={method}"] = {"method": method}
    return variants


def reference_check_variant(variants):
    """The engine variant used to check the reference: explicit Dormand-Prince if offered."""
    name = f"{ENGINE}, method=dopri5"
    return (name, variants[name]) if name in variants else (ENGINE, variants[ENGINE])


def work_precision(dim, plan, naive):
    """All methods on the fixed sample at every tolerance, errors against a tight reference.

    Returns
    -------
    dict
        ``cases`` (the sample), ``reference`` (cost and its own check), ``points`` (one dict
        per method and tolerance: ``method, rtol, time, err_max, err_median, nfev, failed``)
        and ``early`` (the engine with early termination at rtol 1e-6 on the same cases).
    """
    import baselines
    import bench_throughput as bt

    from softparticles.settings import CLASSIFICATION_DEFAULTS
    from softparticles.study.evaluate import evaluate_chunk

    cases = wp_sample(dim, plan.wp_cases)
    geoms = geometries(cases, dim)
    t_end = bt.T_END[dim]
    n = len(geoms)
    variants = engine_variants()

    t0 = time.perf_counter()
    refs, ref_nfev = zip(*(baselines.reference(dim, g, t_end) for g in geoms), strict=True)
    ref_seconds = time.perf_counter() - t0

    def engine_outcomes(res):
        return [(baselines.observables_from_summary(dim, row), row["n_rhs"],
                 row["status"] == "ok") for _, row in res.iterrows()]

    # The reference's own error: its distance to the engine's explicit stepper at rtol 1e-12
    # (a different integrator and error control).
    check_name, check_changes = reference_check_variant(variants)
    res = evaluate_chunk(cases, dim, bt.integration_settings(dim, rtol=1e-12, atol=1e-15,
                                                             **check_changes),
                         no_early_stop(), 2)
    ref_check = max(baselines.relative_error(o, r) if ok else math.inf
                    for (o, _, ok), r in zip(engine_outcomes(res), refs, strict=True))

    points = []

    def add(method, rtol, seconds, outcomes):
        errs = np.array([baselines.relative_error(o, r) if ok else np.nan
                         for (o, _, ok), r in zip(outcomes, refs, strict=True)])
        finite = np.isfinite(errs).any()
        points.append({"method": method, "rtol": rtol, "time": seconds,
                       "err_max": float(np.nanmax(errs)) if finite else math.nan,
                       "err_median": float(np.nanmedian(errs)) if finite else math.nan,
                       "nfev": float(sum(nf for _, nf, _ in outcomes)),
                       "failed": int(sum(not ok for _, _, ok in outcomes))})

    cf = baselines.make_cfunc(dim) if baselines.numbalsoda is not None else None
    cf_proto = (baselines.make_prototype_cfunc()
                if baselines.numbalsoda is not None and dim == 3 else None)
    early = None
    # The engine's fixed cost per call (building tables, about 10 ms) is amortised over
    # thousands of cases in a study: time it on the sample repeated plan.engine_repeat times
    # in one call and divide (a case's result does not depend on the chunk it is in).
    rep = plan.engine_repeat
    replicated = pd.concat([cases] * rep, ignore_index=True)
    replicated["case_id"] = np.arange(len(replicated))

    def engine_call(integration, classification):
        def call():
            return evaluate_chunk(replicated, dim, integration, classification, 1)

        seconds, res = time_min(call, plan.repeat_fast)
        return seconds / rep, res.iloc[:n]

    for rtol in plan.wp_rtols:
        atol = rtol * 1e-3
        log(f"  W{dim} rtol {rtol:.0e}")
        for name, changes in variants.items():
            integration = bt.integration_settings(dim, rtol=rtol, atol=atol, **changes)
            evaluate_chunk(cases.iloc[:1], dim, integration, no_early_stop(), 1)  # warm-up
            seconds, res = engine_call(integration, no_early_stop())
            add(name, rtol, seconds, engine_outcomes(res))
            if rtol == RTOL_STUDY and name == ENGINE:
                seconds, res = engine_call(integration, CLASSIFICATION_DEFAULTS)
                early = {"time": seconds, "nfev": float(res["n_rhs"].sum()),
                         "regimes": res["regime"].value_counts().to_dict()}

        for method in ("RK45", "LSODA"):
            t0 = time.perf_counter()
            outcomes = [baselines.solve_scipy_njit(dim, g, t_end, rtol, atol, method)
                        for g in geoms]
            add(f"scipy {method} + njit rhs (baseline 2)", rtol, time.perf_counter() - t0,
                outcomes)

        if cf is not None:
            for solver in ("dop853", "lsoda"):
                def nbl(solver=solver, rtol=rtol, atol=atol):
                    return baselines.run_numbalsoda(solver, dim, geoms, t_end, rtol, atol,
                                                    threads=1, cfunc=cf)

                _, r = time_min(nbl, plan.repeat_fast)
                add(f"numbalsoda {solver} (baseline 3)", rtol, r["wall"],
                    [(baselines.observables_from_y(dim, y), nf, bool(ok))
                     for y, nf, ok in zip(r["y"], r["nfev"], r["ok"], strict=True)])
            for solver in ("dop853", "lsoda") if cf_proto is not None else ():
                def nbp(solver=solver, rtol=rtol, atol=atol):
                    return baselines.run_numbalsoda(solver, dim, geoms, t_end, rtol, atol,
                                                    threads=1, cfunc=cf_proto,
                                                    state="prototype")

                _, r = time_min(nbp, plan.repeat_fast)
                add(f"numbalsoda {solver} + prototype rhs ({PROTOTYPE_GROUP})", rtol, r["wall"],
                    [(baselines.observables_from_prototype(y), nf, bool(ok))
                     for y, nf, ok in zip(r["y"], r["nfev"], r["ok"], strict=True)])

        if rtol in plan.naive_rtols:
            t0 = time.perf_counter()
            outcomes = [baselines.solve_scipy_naive(naive, dim, g, t_end, rtol, atol)
                        for g in geoms]
            add("scipy RK45 + numpy rhs (baseline 1)", rtol, time.perf_counter() - t0,
                outcomes)
    return {"cases": cases, "n": n, "t_end": t_end, "points": points, "early": early,
            "reference": {"seconds": ref_seconds, "nfev": float(sum(ref_nfev)),
                          "check": ref_check, "check_with": check_name}}


def sec_work_precision(plan, naive):
    """Work-precision runs for W2 and W3."""
    return {dim: work_precision(dim, plan, naive) for dim in (2, 3)}


def sec_agreement(plan):
    """Regime and period of the engine at rtol 1e-6 against the engine at rtol 1e-10."""
    import bench_throughput as bt

    out = {}
    for dim, n in plan.agreement_cases.items():
        cases = bt.workload(dim, n, seed=4242)
        wall_lo, lo = bt.measure(dim, cases, 2)
        wall_hi, hi = bt.measure(dim, cases, 2, integration=bt.integration_settings(
            dim, rtol=1e-10, atol=1e-13))
        same = lo["regime"].to_numpy() == hi["regime"].to_numpy()
        periodic = (same & lo["regime"].isin(["tumbling", "trembling"]).to_numpy()
                    & np.isfinite(lo["period"].to_numpy()) & np.isfinite(hi["period"].to_numpy()))
        rel = np.abs(lo["period"].to_numpy()[periodic] / hi["period"].to_numpy()[periodic] - 1.0)
        confusion = pd.crosstab(lo["regime"].rename("rtol 1e-6"),
                                hi["regime"].rename("rtol 1e-10"))
        out[dim] = {"cases": n, "agree": float(same.mean()), "n_periodic": int(periodic.sum()),
                    "period_median": float(np.median(rel)) if rel.size else math.nan,
                    "period_p90": float(np.quantile(rel, 0.9)) if rel.size else math.nan,
                    "period_max": float(rel.max()) if rel.size else math.nan,
                    "wall_lo": wall_lo, "wall_hi": wall_hi, "confusion": confusion}
    return out


def sec_trajectories(plan, naive):
    """bench_core section 3: simulate vs scipy RK45 on the numpy right-hand side."""
    import bench_core as core

    return core.bench_trajectories(plan.core, naive)


STUDY_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from softparticles import simulate
from softparticles.settings import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS
from softparticles.study.evaluate import evaluate_chunk
sys.path.insert(0, {bench_dir!r})
from bench_throughput import workload
t1 = time.perf_counter()
out = {{"import": t1 - t0}}
simulate(0.4, t_end=1.0)
t2 = time.perf_counter()
simulate(0.4, t_end=1.0)
out.update(first=t2 - t1, second=time.perf_counter() - t2)
for dim in (2, 3):
    cases = workload(dim, 4)
    integration = {{**INTEGRATION_DEFAULTS, "t_end": 5.0}}
    ta = time.perf_counter()
    evaluate_chunk(cases, dim, integration, CLASSIFICATION_DEFAULTS, 2)
    tb = time.perf_counter()
    evaluate_chunk(cases, dim, integration, CLASSIFICATION_DEFAULTS, 2)
    out[f"batch{{dim}}_first"] = tb - ta
    out[f"batch{{dim}}_second"] = time.perf_counter() - tb
out["total"] = time.perf_counter() - t0
from _common import peak_rss_mb
out["maxrss_mb"] = peak_rss_mb()
print(json.dumps(out))
"""


def sec_compile(plan):
    """Fresh processes on an empty numba cache (cold) and on the cache it left (cached)."""
    import bench_core as core

    return core.bench_compile(child=STUDY_CHILD.format(bench_dir=str(BENCH_DIR)),
                              labels=("cold (empty NUMBA_CACHE_DIR)",
                                      "cached (same NUMBA_CACHE_DIR)"))


# --------------------------------------------------------------------------------------------
# Plots
# --------------------------------------------------------------------------------------------

MARKERS = "osD^v<>px*"


def _pyplot():
    """Matplotlib's pyplot on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_work_precision(dim, wp, path):
    """Error vs wall time per method, log-log; the rtol 1e-6 points are filled."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    methods = list(dict.fromkeys(p["method"] for p in wp["points"]))
    for k, method in enumerate(methods):
        pts = [p for p in wp["points"] if p["method"] == method and math.isfinite(p["err_max"])]
        if not pts:
            continue
        t = [p["time"] for p in pts]
        e = [p["err_max"] for p in pts]
        line, = ax.plot(t, e, marker=MARKERS[k % len(MARKERS)], mfc="none", label=method)
        for p in pts:
            if p["rtol"] == RTOL_STUDY:
                ax.plot(p["time"], p["err_max"], MARKERS[k % len(MARKERS)],
                        color=line.get_color())
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"wall time for all {wp['n']} cases, one thread (s)")
    ax.set_ylabel("max over cases of the relative error at t_end")
    rtols = sorted({p["rtol"] for p in wp["points"]})
    ax.set_title(f"W{dim} work-precision, t_end {wp['t_end']:g}, rtol {rtols[-1]:.0e} ... "
                 f"{rtols[0]:.0e} (filled: {RTOL_STUDY:.0e})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scaling(scaling, path):
    """Cases/s (2 threads) against the number of cases."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for dim in (2, 3):
        runs = [r for r in scaling["runs"] if r["dim"] == dim]
        if runs:
            ax.plot([r["cases"] for r in runs], [r["rate"] for r in runs], "o-",
                    label=f"W{dim}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("cases in one evaluate_chunk call")
    ax.set_ylabel("cases / s (2 threads, early termination)")
    ax.set_title("Throughput against the number of cases")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_rhs_vs_g(scaling, path):
    """RHS evaluations per case against G (largest runs) and wall time per case by decade."""
    plt = _pyplot()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    rng = np.random.default_rng(0)
    for dim, res in scaling["largest"].items():
        pick = rng.permutation(len(res))[:4000]
        ax.scatter(res["G"].to_numpy()[pick], res["n_rhs"].to_numpy()[pick], s=3, alpha=0.3,
                   label=f"W{dim} ({len(res)} cases, {len(pick)} shown)")
        edges = np.logspace(-2, 1, 13)
        idx = np.digitize(res["G"].to_numpy(), edges) - 1
        med = [np.median(res["n_rhs"].to_numpy()[idx == i]) if np.any(idx == i) else np.nan
               for i in range(12)]
        ax.plot(np.sqrt(edges[:-1] * edges[1:]), med, "k-" if dim == 2 else "k--", lw=1.5,
                label=f"W{dim} median")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("G")
    ax.set_ylabel("RHS evaluations per case")
    ax.set_title("RHS per case against G (early termination on)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    for dim in (2, 3):
        rows = [d for d in scaling["decades"] if d["dim"] == dim and not d["method"]]
        if rows:
            mids = [math.sqrt(d["decade"][0] * d["decade"][1]) for d in rows]
            ax2.plot(mids, [d["core_ms_per_case"] for d in rows], "o-", label=f"W{dim}")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("G (decade midpoint)")
    ax2.set_ylabel("core-ms per case (wall x 2 threads / cases)")
    ax2.set_title("Cost per case by G decade")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def _version(name):
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:  # any failure means "unknown" here
        return "not installed"


def time_at_error(points, target):
    """Wall time a method needs for error ``target``, by log-log interpolation of its points.

    Returns
    -------
    seconds : float or None
    how : str
        ``"interpolated"``, ``"extrapolated"`` (outside the measured errors, from the two
        nearest points) or ``"n/a"``.
    """
    pts = sorted((p["err_max"], p["time"]) for p in points
                 if math.isfinite(p["err_max"]) and p["err_max"] > 0 and p["failed"] == 0)
    if len(pts) < 2 or not (target > 0 and math.isfinite(target)):
        return None, "n/a"
    le = np.log([e for e, _ in pts])
    lt = np.log([t for _, t in pts])
    x = math.log(target)
    if le[0] <= x <= le[-1]:
        return float(np.exp(np.interp(x, le, lt))), "interpolated"
    i, j = (0, 1) if x < le[0] else (-2, -1)
    if le[j] == le[i]:
        return None, "n/a"
    slope = (lt[j] - lt[i]) / (le[j] - le[i])
    return float(np.exp(lt[i] + slope * (x - le[i]))), "extrapolated"


def equal_accuracy(wp, group):
    """Ratio of a baseline's time to the engine's at the engine's rtol 1e-6 error.

    Parameters
    ----------
    wp : dict
        One workload's work-precision result.
    group : str
        ``"baseline 1"``, ``"baseline 2"`` or ``"baseline 3"``: the fastest method of the group
        at that error is taken.

    Returns
    -------
    dict or None
        ``method``, ``target_err``, ``engine_time``, ``method_time``, ``ratio`` and ``how``
        (interpolated, extrapolated, or "equal rtol" when the method has one point only).
    """
    eng = [p for p in wp["points"] if p["method"] == ENGINE and p["rtol"] == RTOL_STUDY]
    if not eng:
        return None
    target = eng[0]["err_max"]
    best = None
    for method in dict.fromkeys(p["method"] for p in wp["points"]):
        if f"({group})" not in method:
            continue
        pts = [p for p in wp["points"] if p["method"] == method]
        seconds, how = time_at_error(pts, target)
        if seconds is None:
            same = [p for p in pts if p["rtol"] == RTOL_STUDY and p["failed"] == 0]
            if not same:
                continue
            seconds = same[0]["time"]
            how = (f"equal rtol, not equal accuracy: one point only, error "
                   f"{same[0]['err_max']:.1e}")
        if best is None or seconds < best["method_time"]:
            best = {"method": method, "method_time": seconds, "how": how}
    if best is None:
        return None
    return {**best, "target_err": target, "engine_time": eng[0]["time"],
            "ratio": best["method_time"] / eng[0]["time"]}


def render_header(plan, load_start, load_end, elapsed, warnings):
    """Machine, versions, work tree and engine settings."""
    from softparticles.settings import INTEGRATION_DEFAULTS

    cpu = cpu_info()
    flag = " --quick" if plan.name == "quick" else ""
    lines = [
        f"# softparticles benchmark report ({plan.name})",
        "",
        machine_line(load_start, load_end),
        "",
        f"- Work tree: {git_state() or 'unknown'}; numbalsoda {_version('numbalsoda')}, "
        f"pandas {pd.__version__}, numba threading layer "
        f"{numba.config.THREADING_LAYER}, usable cores {cpu['cores']}.",
        f"- Command: `.venv/bin/python benchmarks/run_all.py{flag}`; this run took "
        f"{elapsed / 60:.1f} min.",
        f"- Engine integration defaults: `{INTEGRATION_DEFAULTS}`; the workloads use "
        "rtol 1e-6, atol 1e-9, t_end 200 (W2) / 100 (W3, W3x).",
        "- Every ratio below is between numbers measured in this run, on the same cases. "
        "Timings of the kernels are median [min, max] over repetitions; other timings are "
        "single runs unless stated.",
        "",
    ]
    lines += [f"**Warning**: {w}" for w in warnings] + ([""] if warnings else [])
    return "\n".join(lines)


def render_flops(sections, plan):
    """Flops per RHS, achieved GFLOP/s and the core's peak."""
    name = "flops"
    failed = sections.failed(name)
    lines = ["## 2. Flops per right-hand side and achieved GFLOP/s", ""]
    if failed:
        return "\n".join([*lines, failed])
    fl = sections.results[name]
    max_diff = max(fl["3"]["max_diff_vs_compiled"], fl["2"]["max_diff_vs_compiled"])
    cpu = cpu_info()
    ghz = cpu["mhz"] / 1e3
    simd = next((name for flag, name in (("avx512f", "AVX-512"), ("avx2", "AVX2"))
                 if flag in cpu["flags"]), "SSE2")
    # AMD family 25 (Zen 3/4): Zen 4 runs 512-bit FMAs on its two 256-bit FMA units.
    zen4 = (", which AMD's Zen 4 (family 25) executes on its two 256-bit FMA units, so "
            "512-bit vectors do not raise the peak" if simd == "AVX-512"
            and cpu["family"] == "25" else "")
    peak_scalar = ghz * 4.0
    peak_simd = ghz * 16.0
    kern = sections.results.get("kernels")
    ns_kernel = {}
    if kern:
        for label, t in kern["rhs_out"][0]:
            if label.startswith("rhs_3d, closed"):
                ns_kernel[3] = float(np.median(t))
            elif label == "rhs_2d":
                ns_kernel[2] = float(np.median(t))
    thr = sections.results.get("throughput")
    ns_engine = {}
    if thr:
        for r in thr["rows"]:
            if r["threads"] == 1:
                ns_engine[r["dim"]] = r["ns_per_rhs"]
    rows = []
    for dim in (3, 2):
        d = fl[str(dim)]
        ops = d["ops_mean"]
        calls = ", ".join(f"{k[5:]} {v:.2g}" for k, v in ops.items() if k.startswith("call:"))
        mix = ", ".join(f"{k} {ops.get(k, 0):.0f}" for k in ("add", "sub", "mul", "div", "sqrt"))
        ns = ns_kernel.get(dim)
        gf = d["flops_mean"] / ns if ns else math.nan
        ne = ns_engine.get(dim)
        gf_e = d["flops_mean"] / ne if ne else math.nan
        rows.append((f"rhs_{dim}d", f"{d['flops_mean']:.0f} [{d['flops_min']:.0f}, "
                     f"{d['flops_max']:.0f}]", mix, calls or "none",
                     _sig(ns) if ns else "n/a", _sig(gf),
                     f"{100 * gf / peak_scalar:.0f} % / {100 * gf / peak_simd:.0f} %",
                     _sig(ne) if ne else "n/a", _sig(gf_e)))
    lines += [
        f"Counted on {fl['3']['n_states']} random states per dimension (the kind of bench_core "
        "section 2) by running the kernels' Python source on counting floats "
        "(`research/flop_count.py`; this machine has no hardware flop counter). "
        "`+ - * /` and sqrt count 1 flop each; calls of exp, tanh, acos, ... are listed "
        "apart and not counted as flops. The interpreted derivatives differ from the compiled "
        f"kernel's by at most {max_diff:.1e} "
        "(relative), so the count follows the compiled code path.",
        "",
        f"Peak of one core at the reported {cpu['mhz']:.0f} MHz (assumptions: 2 FMA pipes x 2 "
        f"flops per cycle; the turbo clock of the host is unknown): scalar {peak_scalar:.1f} "
        f"GFLOP/s; SIMD with 4 doubles per vector {peak_simd:.1f} GFLOP/s. The CPU reports "
        f"{simd}{zen4}. The kernels are compiled without fastmath, so LLVM "
        "cannot fuse a*b+c into an FMA: even perfect scalar code would reach half the scalar "
        "peak.",
        "",
        table(("kernel", "flops / RHS mean [min, max]", "mix (mean)", "libm calls / RHS",
               "ns / RHS (compiled loop)", "GFLOP/s", "of scalar / SIMD peak",
               "ns / RHS in the engine (1 thread)", "GFLOP/s in the engine"), rows),
        "",
        "\"In the engine\" divides by the engine's wall time per RHS evaluation on W2/W3 "
        "(section 3, 1 thread), which also pays for the stepper, tracking and online analysis.",
        "",
        "Where rhs_3d's flops are (mean per RHS, by the function rhs_3d calls):",
        "",
        table(("part", "flops", "libm calls"),
              [(k, f"{v:.0f}", f"{fl['3']['parts_calls_mean'].get(k, 0):.2g}")
               for k, v in sorted(fl["3"]["parts_flops_mean"].items(), key=lambda kv: -kv[1])]),
        "",
    ]
    return "\n".join(lines)


def render_throughput(sections, plan):
    """Engine throughput, thread scaling, baseline 3 on the same cases."""
    import bench_throughput as bt

    lines = ["## 3. Engine throughput and thread scaling (W2, W3)", ""]
    failed = sections.failed("throughput")
    if failed:
        lines.append(failed)
    else:
        thr = sections.results["throughput"]
        lines += [
            "Random W2/W3 cases (`bench_throughput.workload`), one `evaluate_chunk` call each, "
            "after a 2-case warm-up; early termination on. ns/RHS = wall x threads / RHS "
            "evaluations, so it includes the stepper, label tracking and online analysis.",
            "",
            bt.render_scaling(thr["rows"]),
            "",
            "Same cases without early termination (2 threads), to t_end:",
            "",
            table(("workload", "cases/s", "RHS/case", "ns/RHS"),
                  [(f"W{d}", f"{v['rate']:.0f}", f"{v['rhs_per_case']:.0f}",
                    f"{v['ns_per_rhs']:.0f}") for d, v in thr["no_stop"].items()]),
            "",
        ]
        for dim, res in thr["results"].items():
            lines += [bt.render_cost_by_g(dim, res), ""]
    lines += ["### Baseline 3: numbalsoda in a numba prange, same cases, 2 threads", ""]
    failed = sections.failed("numbalsoda")
    nb = sections.results.get("numbalsoda")
    if failed:
        lines.append(failed)
    elif nb is None or "error" in nb:
        lines += [f"Not run: {nb['error'] if nb else 'unknown'}. See benchmarks/README.md "
                  "for the install steps.", ""]
    else:
        thr = sections.results.get("throughput")
        eng = {}
        if thr:
            for r in thr["rows"]:
                if r["threads"] == 2:
                    eng[r["dim"]] = r
        rows = []
        for r in nb["runs"]:
            rate = r["cases"] / r["wall"]
            e = eng.get(r["dim"])
            ns = thr["no_stop"].get(r["dim"]) if thr else None
            rhs_note = " + prototype rhs" if r.get("rhs") == "prototype" else ""
            rows.append((f"W{r['dim']}", f"numbalsoda {r['solver']}{rhs_note}", r["cases"],
                         f"{r['wall']:.2f}", f"{rate:.0f}", f"{r['nfev'] / r['cases']:.0f}",
                         f"{r['wall'] * 2 / r['nfev'] * 1e9:.0f}", r["failed"],
                         f"{e['rate'] / rate:.2f}x" if e else "n/a",
                         f"{ns['rate'] / rate:.2f}x" if ns else "n/a"))
        lines += [
            f"numbalsoda {nb['version']}: `dop853` / `lsoda` called per case inside a "
            "`numba.prange` (one case at a time per thread), rtol 1e-6, atol 1e-9, to t_end "
            "(no events, so no early termination). The right-hand side is a numba `cfunc` "
            "calling the package's `rhs` kernel with G and L0 passed through the data "
            "pointer; RHS evaluations are counted in the cfunc. '+ prototype rhs': the same "
            "with the straightforward numba right-hand side of `benchmarks/prototype.py` "
            "(state A, tau; Jacobi eigen-solver, Carlson R_D, 3x3 algebra with small arrays "
            "allocated in every call), the kind of prototype issue 7 quotes numbalsoda's "
            "speed on (about 1.6 us per RHS there; "
            + (f"{np.median(nb['prototype']):.0f} ns here" if nb.get("prototype") is not None
               else "not timed here") + ", through the cfunc).",
            "",
            table(("workload", "method", "cases", "wall s", "cases/s", "RHS/case", "ns/RHS",
                   "failed", "engine speed-up (early stop)", "engine speed-up (no early stop)"),
                  rows),
            "",
            "Right-hand side through the cfunc (called by address from a compiled loop, as "
            "numbalsoda calls it) against the bare kernel, same states (ns per call):",
            "",
            table(("kernel", "bare rhs", "cfunc, workspace = views of the data array",
                   "cfunc, new_workspace() per call"),
                  [(f"rhs_{o['dim']}d", spread(o["bare"]), spread(o["views"]),
                    spread(o["alloc"])) for o in nb["overhead"]]),
            "",
            "The benchmark uses the first variant (no allocation per call).",
            "",
        ]
    return "\n".join(lines)


def render_w3x(sections, plan):
    """W3x: mixed flows."""
    lines = ["## 4. W3x: 3-D mixed flows", ""]
    failed = sections.failed("w3x")
    if failed:
        return "\n".join([*lines, failed])
    w = sections.results["w3x"]
    res = w["result"]
    n_lam, n_g = plan.w3x_grid
    lines += [
        f"L0 = [[0, 1, 0], [lam, 0, 0], [0, 0, 0]], lam in {n_lam} values over [-1, 1] x "
        f"{n_g} values of G log-spaced over [1e-2, 10] x 2 initial shapes (sphere; ellipsoid "
        "b/a 0.5, c/a 0.25 at theta 30, phi 15 degrees); t_end 100, rtol 1e-6, 2 threads, "
        f"early termination on: {w['cases']} cases in {w['wall']:.2f} s = "
        f"{w['cases'] / w['wall']:.0f} cases/s, {res['n_rhs'].mean():.0f} RHS per case.",
        "",
    ]
    bucket = pd.cut(res["lam"], [-1.01, -0.5, -1e-9, 1e-9, 0.5, 1.0],
                    labels=["[-1, -0.5]", "(-0.5, 0)", "0 (shear)", "(0, 0.5]", "(0.5, 1]"])
    rows = []
    for (shape, b), grp in res.groupby([res["shape"], bucket], observed=True):
        regimes = ", ".join(f"{k} {v}" for k, v in grp["regime"].value_counts().items())
        rows.append((shape, b, len(grp), f"{grp['n_rhs'].mean():.0f}",
                     f"{grp['n_rhs'].sum() / res['n_rhs'].sum():.0%}", regimes))
    lines += [table(("initial shape", "lam", "cases", "RHS/case", "share of cost", "regimes"),
                    rows), ""]
    if w["baselines"]:
        lines += [f"Baseline 3 on the same cases (2 threads; the {w['n_stretching']} cases "
                  "the engine stopped as stretching are integrated to the engine's stop "
                  "time, the others to t_end):", "",
                  table(("method", "wall s", "cases/s", "RHS/case", "failed",
                         "engine speed-up"),
                        [(f"numbalsoda {b['solver']}", f"{b['wall']:.2f}",
                          f"{w['cases'] / b['wall']:.0f}", f"{b['nfev'] / w['cases']:.0f}",
                          b["failed"], f"{b['wall'] / w['wall']:.2f}x")
                         for b in w["baselines"]]), ""]
    return "\n".join(lines)


def render_scaling(sections, plan):
    """Cost against the number of cases and by G decade."""
    lines = ["## 5. Cost against the number of cases and against G", ""]
    failed = sections.failed("scaling")
    if failed:
        return "\n".join([*lines, failed])
    sc = sections.results["scaling"]
    lines += [
        "Random W2/W3 cases, one `evaluate_chunk` call per size (2 threads, early termination "
        "on; a new random draw per size). Peak RSS is the process's high-water mark after the "
        "call (it never goes down).",
        "",
        table(("workload", "cases", "wall s", "cases/s", "RHS/case", "ns/RHS",
               "peak RSS before / after (MiB)"),
              [(f"W{r['dim']}", f"{r['cases']:,}", f"{r['wall']:.1f}", f"{r['rate']:.0f}",
                f"{r['rhs_per_case']:.0f}", f"{r['ns_per_rhs']:.0f}",
                f"{r['rss_before']:.0f} / {r['rss_after']:.0f}") for r in sc["runs"]]),
        "",
        "![cases/s against the number of cases](scaling.png)",
        "",
        "Cost by G decade (separate runs with G log-uniform in the decade, other inputs as in "
        "the workload; 2 threads; in the stiff decade also each of the engine's steppers "
        "alone, on the same cases). For a Rosenbrock stepper the RHS count includes the "
        "finite-difference Jacobians, while its linear algebra is in the time only:",
        "",
        table(("workload", "G", "integration", "cases", "wall s",
               "core-ms per case (wall x 2 / cases)", "RHS/case", "ns/RHS"),
              [(f"W{d['dim']}", f"[{d['decade'][0]:g}, {d['decade'][1]:g}]",
                d["method"] or "defaults", d["cases"],
                f"{d['wall']:.2f}", f"{d['core_ms_per_case']:.2f}", f"{d['rhs_per_case']:.0f}",
                f"{d['ns_per_rhs']:.0f}") for d in sc["decades"]]),
        "",
    ]
    import bench_throughput as bt

    for dim, res in sc["largest"].items():
        lines += [bt.render_cost_by_g(dim, res, note=f"{len(res):,} cases, 2 threads"), ""]
    lines += ["![RHS per case against G](rhs_vs_G.png)", ""]
    return "\n".join(lines)


def render_work_precision(sections, plan):
    """Work-precision tables, the same-cases table at rtol 1e-6, equal-accuracy ratios."""
    lines = ["## 6. Baselines on the same cases, and work-precision", ""]
    failed = sections.failed("work_precision")
    if failed:
        return "\n".join([*lines, failed])
    wps = sections.results["work_precision"]
    lines += [
        f"A fixed sample of {plan.wp_cases} cases per workload, G log-spaced over [1e-2, 10] "
        "(bin midpoints), the other inputs drawn from the workload's ranges. Every method "
        "integrates every case from t = 0 to t_end without early termination at rtol = "
        f"{', '.join(f'{r:.0e}' for r in plan.wp_rtols)} with atol = rtol x 1e-3, one "
        "thread. Error of a case: max(|A - A_ref| / |A_ref|, |tau - tau_ref| / max(|tau_ref|, "
        "1)) at t_end (Frobenius norms, lab frame; A the shape tensor, tau the extra stress); "
        "the plots and the 'max err' column show the maximum over the cases. Reference: scipy "
        "DOP853 on the njit right-hand side at rtol 1e-13, atol 1e-16. The compiled methods' "
        f"times are the minimum of {plan.repeat_fast} runs, the scipy ones single runs; the "
        f"engine's is one call on the sample repeated {plan.engine_repeat} times, divided by "
        f"{plan.engine_repeat} (its fixed cost per call, about 10 ms, is spread over thousands "
        "of cases in a study).",
        "",
        "Methods: **softparticles engine** = `evaluate_chunk` with its default integration "
        "settings (`method=auto`: DOP853, and RODAS4 below `stiff_below_G`) and early "
        "termination off (the study path, one thread; the final state is rebuilt from its "
        "summary columns), and where the engine has a choice of stepper also with each "
        "stepper alone for every case (`method=dop853`: explicit Dormand-Prince 8(5,3), "
        "`method=dopri5`: explicit Dormand-Prince 5(4), `method=rodas4`: the Rosenbrock "
        "method); baseline 1 "
        "= scipy `solve_ivp(RK45)` on `tests/naive.py`'s numpy "
        "right-hand side (state F, in a Python loop; only at "
        f"{', '.join(f'{r:.0e}' for r in plan.naive_rtols)}); baseline 2 = scipy "
        "`solve_ivp` (RK45, LSODA) on the package's njit `rhs` through a thin Python "
        "wrapper; baseline 3 = numbalsoda `dop853` / `lsoda` with the cfunc right-hand side "
        "(here in a serial compiled loop), in 3-D also on the straightforward prototype "
        "right-hand side of `benchmarks/prototype.py` (its own state A, tau; group "
        f"'{PROTOTYPE_GROUP}'). Baseline 4 (JAX diffrax with vmap) is not run: it "
        "needs the right-hand side rewritten in JAX, since JAX cannot trace the numba kernel "
        "and a host callback per evaluation would defeat vmap.",
        "",
    ]
    for dim in (2, 3):
        wp = wps[dim]
        ref = wp["reference"]
        lines += [
            f"### W{dim} (t_end {wp['t_end']:g}, {wp['n']} cases)",
            "",
            f"Reference: {ref['seconds']:.1f} s, {ref['nfev']:.0f} RHS evaluations; it agrees "
            f"with the {ref['check_with']} at rtol 1e-12 (atol 1e-15) to {ref['check']:.1e} "
            "(max over cases), which bounds its own error.",
            "",
        ]
        at = [p for p in wp["points"] if p["rtol"] == RTOL_STUDY]
        eng = next((p for p in at if p["method"] == "softparticles engine"), None)
        rows = []
        for p in at:
            rows.append((p["method"], f"{p['time'] / wp['n'] * 1e3:.2f}",
                         f"{p['nfev'] / wp['n']:.0f}",
                         f"{p['time'] / p['nfev'] * 1e9:.0f}" if p["nfev"] else "n/a",
                         f"{p['err_max']:.1e}", f"{p['err_median']:.1e}", p["failed"],
                         f"{p['time'] / eng['time']:.1f}x" if eng else "n/a"))
        if wp["early"] is not None:
            e = wp["early"]
            rows.insert(1, ("softparticles engine, early termination on (the study setting)",
                            f"{e['time'] / wp['n'] * 1e3:.2f}", f"{e['nfev'] / wp['n']:.0f}",
                            f"{e['time'] / e['nfev'] * 1e9:.0f}", "(stops early)", "", "",
                            f"{e['time'] / eng['time']:.2f}x" if eng else "n/a"))
        lines += [
            f"Same cases at rtol {RTOL_STUDY:.0e} (ms per case, one thread; 'time vs engine' "
            "is the method's time over the engine's without early termination):",
            "",
            table(("method", "ms / case", "RHS / case", "ns / RHS", "max err", "median err",
                   "failed", "time vs engine"), rows),
            "",
        ]
        eq_rows = []
        for group in ("baseline 1", "baseline 2", "baseline 3", PROTOTYPE_GROUP):
            r = equal_accuracy(wp, group)
            if r:
                eq_rows.append((r["method"], f"{r['target_err']:.1e}",
                                f"{r['engine_time']:.3f}", f"{r['method_time']:.3f} "
                                f"({r['how']})", f"{r['ratio']:.1f}x"))
        lines += [
            "Equal accuracy: the time each baseline needs for the error the engine reaches at "
            "rtol 1e-6 (log-log interpolation along its work-precision curve; the fastest "
            "method of each group is shown):",
            "",
            table(("method", "error", "engine s", "method s", "engine speed-up"), eq_rows),
            "",
            f"![W{dim} work-precision](wp_W{dim}.png)",
            "",
            "<details><summary>All work-precision points</summary>",
            "",
            table(("method", "rtol", "time s", "RHS", "max err", "median err", "failed"),
                  [(p["method"], f"{p['rtol']:.0e}", f"{p['time']:.3g}", f"{p['nfev']:.0f}",
                    f"{p['err_max']:.2e}", f"{p['err_median']:.2e}", p["failed"])
                   for p in wp["points"]]),
            "",
            "</details>",
            "",
        ]
    return "\n".join(lines)


def render_agreement(sections, plan):
    """Regime and period agreement between rtol 1e-6 and 1e-10."""
    lines = ["## 7. What the study needs: regime and period at rtol 1e-6 vs 1e-10", ""]
    failed = sections.failed("agreement")
    if failed:
        return "\n".join([*lines, failed])
    ag = sections.results["agreement"]
    rows = [(f"W{d}", a["cases"], f"{100 * a['agree']:.1f} %", a["n_periodic"],
             f"{a['period_median']:.1e}", f"{a['period_p90']:.1e}", f"{a['period_max']:.1e}",
             f"{a['wall_lo']:.2f} / {a['wall_hi']:.2f}") for d, a in ag.items()]
    lines += [
        "Random W2/W3 cases through the engine (early termination on, 2 threads) at rtol "
        "1e-6 / atol 1e-9 and at rtol 1e-10 / atol 1e-13. Period error: |T(1e-6) / T(1e-10) "
        "- 1| over the cases that are tumbling or trembling at both tolerances.",
        "",
        table(("workload", "cases", "same regime", "periodic cases", "period err median",
               "90th pct", "max", "wall s (1e-6 / 1e-10)"), rows),
        "",
    ]
    for d, a in ag.items():
        conf = a["confusion"]
        lines += [f"W{d} regimes (rows rtol 1e-6, columns rtol 1e-10):", "",
                  table(("", *tuple(conf.columns)),
                        [(idx, *tuple(conf.loc[idx])) for idx in conf.index]), ""]
    return "\n".join(lines)


def render_core_parts(sections, plan):
    """bench_core's sections, with this report's numbering."""
    import bench_core as core

    out = {}
    failed = sections.failed("kernels")
    if failed:
        out["kernels"] = "## 1. Kernels\n\n" + failed
    else:
        kern = sections.results["kernels"]
        out["kernels"] = (
            "## 1. Kernels (bench_core sections 1-2)\n\n"
            f"Median [min, max] over {plan.core.repeat} repetitions, each kernel timed inside "
            "a numba loop over pre-generated random inputs.\n\n"
            + core.render_kernels(kern["shape_rows"], kern["rhs_out"], plan.core,
                                  heading="###", number=("1.1", "1.2")))
    failed = sections.failed("trajectories")
    if failed:
        out["trajectories"] = "## 8. Trajectories\n\n" + failed
    else:
        out["trajectories"] = core.render_trajectories(sections.results["trajectories"],
                                                       plan.core, heading="##", number="8.")
    return out


def render_compile(sections, plan):
    """Cold and cached start of the study kernels."""
    lines = ["## 9. Compilation and start-up", ""]
    kern = sections.results.get("kernels")
    if kern:
        f = kern["first"]
        lines += [f"- This process: first simulate call {f['first']:.2f} s (integrate_trajectory "
                  f"cache hits {f['hits']}, misses {f['misses']}), second {1e3 * f['second']:.1f} "
                  "ms.", ""]
    failed = sections.failed("compile")
    if failed:
        return "\n".join([*lines, failed])
    comp = sections.results["compile"]
    lines += [
        "Two fresh processes on one new, empty NUMBA_CACHE_DIR: the first compiles everything "
        "(cold), the second loads what the first cached. Each imports the package, runs a "
        "short `simulate` twice and `evaluate_chunk` on 4 cases twice for 2-D and for 3-D "
        "(2 threads).",
        "",
        table(("fresh process", "wall (incl. interpreter)", "import", "simulate 1st / 2nd",
               "batch 2-D 1st / 2nd", "batch 3-D 1st / 2nd", "peak RSS"),
              [(label, f"{wall:.2f} s", f"{c['import']:.2f} s",
                f"{c['first']:.2f} s / {1e3 * c['second']:.1f} ms",
                f"{c['batch2_first']:.2f} s / {1e3 * c['batch2_second']:.1f} ms",
                f"{c['batch3_first']:.2f} s / {1e3 * c['batch3_second']:.1f} ms",
                f"{c['maxrss_mb']:.0f} MiB") for label, wall, c in comp]),
        "",
    ]
    return "\n".join(lines)


def render_memory(sections):
    """Peak RSS of this process after each section."""
    lines = ["## 10. Memory", "",
             "Peak resident set size (VmHWM, a high-water mark) of the benchmark process "
             "after each section, and of the compile section's fresh processes:", ""]
    rows = [(name, f"{mb:.0f}") for name, mb in sections.rss]
    comp = sections.results.get("compile")
    if comp:
        rows += [(f"fresh process: {label}", f"{c['maxrss_mb']:.0f}") for label, _, c in comp]
    lines += [table(("after section", "peak RSS (MiB)"), rows), ""]
    return "\n".join(lines)


def targets(sections, plan):
    """Rows of the targets table: (target, measured, verdict)."""
    rows = []

    def verdict(ok):
        return "n/a" if ok is None else ("met" if ok else "missed")

    sc = sections.results.get("scaling")
    if sc:
        w3 = [r for r in sc["runs"] if r["dim"] == 3]
        w2 = [r for r in sc["runs"] if r["dim"] == 2]
        if w3:
            r = max(w3, key=lambda r: r["cases"])
            rows.append(("W3 >= 370 cases/s on 2 cores (1e6 cases in 45 min)",
                         f"{r['rate']:.0f} cases/s ({r['cases']:,} cases; 1e6 would take "
                         f"{1e6 / r['rate'] / 60:.0f} min, extrapolated)",
                         verdict(r["rate"] >= 370)))
        if w2:
            r = max(w2, key=lambda r: r["cases"])
            minutes = 1e6 / r["rate"] / 60
            rows.append(("W2: 1e6 cases in <= 5 min (2 cores)",
                         f"{minutes:.1f} min (extrapolated from {r['rate']:.0f} cases/s on "
                         f"{r['cases']:,} cases)", verdict(minutes <= 5.0)))
    wps = sections.results.get("work_precision")
    if wps and 3 in wps:
        wp = wps[3]
        r = equal_accuracy(wp, "baseline 1")
        if r:
            rows.append(("W3 >= 300x faster than baseline 1 at equal accuracy",
                         f"{r['ratio']:.0f}x (engine, no early stop, error {r['target_err']:.1e};"
                         f" baseline time {r['how']}; one thread each)",
                         verdict(r["ratio"] >= 300)))
        else:
            rows.append(("W3 >= 300x faster than baseline 1 at equal accuracy", "not measured",
                         "n/a"))
        r = equal_accuracy(wp, "baseline 3")
        if r:
            rows.append(("W3 >= 2x faster than baseline 3 at equal accuracy",
                         f"{r['ratio']:.2f}x against {r['method']} (engine, no early stop, "
                         f"error {r['target_err']:.1e}; baseline time {r['how']})",
                         verdict(r["ratio"] >= 2.0)))
        else:
            rows.append(("W3 >= 2x faster than baseline 3 at equal accuracy", "not measured",
                         "n/a"))
        early = wp.get("early")
        r = equal_accuracy(wp, "baseline 3")
        if early and r:
            ratio = r["method_time"] / early["time"]
            rows.append(("(same, engine with early termination, its study setting)",
                         f"{ratio:.2f}x", verdict(ratio >= 2.0)))
        r = equal_accuracy(wp, PROTOTYPE_GROUP)
        if r:
            rows.append(("(same, baseline 3 on the prototype right-hand side, as issue 7 "
                         "measured numbalsoda)",
                         f"{r['ratio']:.2f}x against {r['method']} (engine, no early stop; "
                         f"baseline time {r['how']})", verdict(r["ratio"] >= 2.0)))
    thr = sections.results.get("throughput")
    if thr:
        for r in thr["rows"]:
            if r["efficiency"] is not None:
                rows.append((f"W{r['dim']} parallel efficiency >= 85 % at 2 threads",
                             f"{100 * r['efficiency']:.0f} %", verdict(r["efficiency"] >= 0.85)))
    comp = sections.results.get("compile")
    if comp:
        (_, cold, _), (_, cached, _) = comp[0], comp[1]
        rows.append(("cold compile <= 30 s", f"{cold:.1f} s (fresh process to the first "
                     "simulate, 2-D and 3-D batch results)", verdict(cold <= 30.0)))
        firsts = {name: comp[0][2][key] for name, key in (
            ("simulate", "first"), ("2-D batch", "batch2_first"), ("3-D batch", "batch3_first"))}
        slowest = max(firsts, key=firsts.get)
        rows.append(("cold compile <= 30 s, each entry point's first call",
                     f"{firsts[slowest]:.1f} s, the slowest first "
                     f"call ({slowest}; in that process's order: simulate, 2-D, 3-D)",
                     verdict(firsts[slowest] <= 30.0)))
        rows.append(("cached start <= 3 s", f"{cached:.1f} s (same work, cache filled)",
                     verdict(cached <= 3.0)))
    return rows


def render_targets(sections, plan):
    """The targets table."""
    rows = targets(sections, plan)
    return "\n".join([
        "## 11. Targets",
        "",
        "Reported, never asserted. Measured in this run; 'extrapolated' marks a projection "
        "from a smaller run.",
        "",
        table(("target", "measured", "verdict"), rows),
        "",
    ])


def write_plots(sections):
    """Write the PNGs whose data exist; return their names."""
    written = []
    wps = sections.results.get("work_precision")
    if wps:
        for dim, wp in wps.items():
            plot_work_precision(dim, wp, OUTPUT_DIR / f"wp_W{dim}.png")
            written.append(f"wp_W{dim}.png")
    sc = sections.results.get("scaling")
    if sc:
        plot_scaling(sc, OUTPUT_DIR / "scaling.png")
        plot_rhs_vs_g(sc, OUTPUT_DIR / "rhs_vs_G.png")
        written += ["scaling.png", "rhs_vs_G.png"]
    return written


def main(argv=None):
    """Run every section, write the report and the plots."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke run (about 3-4 minutes): fewer cases, sizes, tolerances")
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else FULL
    OUTPUT_DIR.mkdir(parents=True, exist_ok=True)
    load_start = load_average()
    start_time = time.time()
    naive = load_naive()
    sections = Sections()
    sections.run("kernels", sec_kernels, plan, naive)
    sections.run("flops", sec_flops, plan)
    sections.run("throughput", sec_throughput, plan)
    sections.run("numbalsoda", sec_numbalsoda, plan)
    sections.run("w3x", sec_w3x, plan)
    sections.run("scaling", sec_scaling, plan)
    sections.run("work_precision", sec_work_precision, plan, naive)
    sections.run("agreement", sec_agreement, plan)
    sections.run("trajectories", sec_trajectories, plan, naive)
    sections.run("compile", sec_compile, plan)
    load_end = load_average()
    log("plots and report")
    plots = write_plots(sections)
    try:
        import bench_core as core

        warnings = core.consistency_warnings(start_time)
    except Exception as exc:  # the report is still worth writing
        warnings = [f"the source/cache consistency check failed ({exc})"]
    elapsed = time.perf_counter() - START
    core_parts = render_core_parts(sections, plan)
    text = "\n".join([
        render_header(plan, load_start, load_end, elapsed, warnings),
        core_parts["kernels"],
        render_flops(sections, plan),
        render_throughput(sections, plan),
        render_w3x(sections, plan),
        render_scaling(sections, plan),
        render_work_precision(sections, plan),
        render_agreement(sections, plan),
        core_parts["trajectories"],
        render_compile(sections, plan),
        render_memory(sections),
        render_targets(sections, plan),
        "Section run times: " + ", ".join(f"{k} {v:.0f} s" for k, v in sections.seconds.items())
        + f"; plots: {', '.join(plots) or 'none'}.",
        "",
    ])
    REPORT.write_text(text)
    log(f"wrote {REPORT.relative_to(OUTPUT_DIR.parents[1])}"
        + (f"; failed sections: {', '.join(sections.failures)}" if sections.failures else ""))
    return 1 if sections.failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
