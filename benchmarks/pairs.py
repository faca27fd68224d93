"""Two checkouts side by side: cold compile time and single-thread CPU time per case.

On a 2-core machine shared with other jobs, numbers from different moments do not compare.
This runs the same measurement for two checkouts at the same time, one per core
(``taskset -c 0`` / ``-c 1``), then again with the cores swapped, so that whatever else runs
hits both alike; each checkout is imported from its own ``src`` folder::

    .venv/bin/python benchmarks/pairs.py cold /path/to/baseline /path/to/candidate
    .venv/bin/python benchmarks/pairs.py cpu /path/to/baseline /path/to/candidate --cases 1500 300

``cold``: a fresh process on an empty ``NUMBA_CACHE_DIR`` runs a first 2-D ``simulate`` and then
a first 2-D study chunk (8 W2 cases through ``evaluate_chunk``, one stepper: ``--method``,
DOP853 by default), and reports the seconds of each first call. ``cpu``: CPU seconds
(``time.process_time``) per case of ``evaluate_chunk`` with one thread on W2 and W3 cases of
``bench_throughput.workload``, the minimum over ``--repeats``, after a warm-up chunk that
compiles or loads the kernels (so each checkout's own numba cache is used). Each checkout's
own ``benchmarks/bench_throughput.py`` builds the cases. Prints one JSON line per run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

# Runs in the measured checkout's interpreter; must work with older checkouts too.
_PRELUDE = r"""
import json, sys, time
sys.path.insert(0, BENCHMARKS)
t0 = time.perf_counter()
from softparticles import simulate
try:
    from softparticles.study.evaluate import evaluate_chunk
    from softparticles.settings import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS
except ImportError:
    from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS, evaluate_chunk
from bench_throughput import workload
t_import = time.perf_counter() - t0
"""

_COLD = _PRELUDE + r"""
t0 = time.perf_counter()
simulate(0.4, dim=2, t_end=1.0)
t1 = time.perf_counter()
integration = {**INTEGRATION_DEFAULTS, "t_end": 20.0, "method": METHOD}
evaluate_chunk(workload(2, 8, seed=1), 2, integration, dict(CLASSIFICATION_DEFAULTS), threads=1)
t2 = time.perf_counter()
print(json.dumps({"import": t_import, "simulate": t1 - t0, "chunk": t2 - t1,
                  "total": t2 - t0}))
"""

_CPU = _PRELUDE + r"""
out = {}
for dim, n, t_end in ((2, N2, 200.0), (3, N3, 100.0)):
    cases = workload(dim, n, seed=dim)
    integration = {**INTEGRATION_DEFAULTS, "t_end": t_end, "rtol": 1e-6}
    evaluate_chunk(cases.iloc[:4], dim, integration, dict(CLASSIFICATION_DEFAULTS), threads=1)
    runs = []
    for _ in range(REPEATS):
        c0 = time.process_time()
        evaluate_chunk(cases, dim, integration, dict(CLASSIFICATION_DEFAULTS), threads=1)
        runs.append((time.process_time() - c0) / n * 1e6)
    out[f"W{dim}_us_per_case"] = min(runs)
print(json.dumps(out))
"""


def _child(checkout: Path, source: str, core: int, env: dict) -> subprocess.Popen:
    code = source.replace("BENCHMARKS", repr(str(checkout / "benchmarks")))
    env = {**env, "PYTHONPATH": str(checkout / "src")}
    return subprocess.Popen(["taskset", "-c", str(core), sys.executable, "-c", code], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run_pairs(a: Path, b: Path, source: str, fresh_cache: bool) -> list[dict]:
    """Run ``source`` for ``a`` and ``b`` at once on cores 0/1, then on 1/0."""
    results = []
    for cores in ((0, 1), (1, 0)):
        with contextlib.ExitStack() as stack:
            procs = []
            for checkout, core in ((a, cores[0]), (b, cores[1])):
                env = dict(os.environ)
                if fresh_cache:
                    env["NUMBA_CACHE_DIR"] = stack.enter_context(tempfile.TemporaryDirectory())
                procs.append((checkout, core, _child(checkout, source, core, env)))
            for checkout, core, proc in procs:
                out, err = proc.communicate()
                if proc.returncode:
                    raise SystemExit(f"{checkout} failed:\n{err[-3000:]}")
                row = {"checkout": str(checkout), "core": core, "load": os.getloadavg()[0],
                       **json.loads(out.strip().splitlines()[-1])}
                results.append(row)
                print(json.dumps({k: round(v, 2) if isinstance(v, float) else v
                                  for k, v in row.items()}), flush=True)
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    cold = sub.add_parser("cold", help="cold compile: first simulate, then a first 2-D chunk")
    cold.add_argument("--method", default="dop853")
    cpu = sub.add_parser("cpu", help="single-thread CPU microseconds per W2 and W3 case")
    cpu.add_argument("--cases", type=int, nargs=2, default=(1500, 300), metavar=("W2", "W3"))
    cpu.add_argument("--repeats", type=int, default=5)
    for p in (cold, cpu):
        p.add_argument("a", type=Path, help="baseline checkout (its src/ is imported)")
        p.add_argument("b", type=Path, help="candidate checkout")
    args = parser.parse_args(argv)
    if args.command == "cold":
        source = _COLD.replace("METHOD", repr(args.method))
        run_pairs(args.a.resolve(), args.b.resolve(), source, fresh_cache=True)
    else:
        source = (_CPU.replace("N2", str(args.cases[0])).replace("N3", str(args.cases[1]))
                  .replace("REPEATS", str(args.repeats)))
        run_pairs(args.a.resolve(), args.b.resolve(), source, fresh_cache=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
