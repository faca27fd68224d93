"""What the processes of test_cache_across_processes.py run, each in its own interpreter.

``python cache_processes.py ACTION ... OUT.pkl``: ``compile-batch DIM STEPPER`` runs the cases of
one (dimension, stepper) and nothing else, so that this process compiles (or loads) that one
batch kernel; ``load-batch`` runs every chunk of :data:`LOAD_ORDER` in one process;
``compile-simulate STEPPER`` and ``load-simulate`` do the same for ``simulate``;
``study OUT_DIR`` runs :data:`DASK_STUDY` here, ``dask-study OUT_DIR`` on a local two-worker
cluster, ``interrupted-study OUT_DIR K`` here with a Ctrl-C after K chunks. Results are pickled
to OUT.pkl.
"""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

STEPPERS = ("dop853", "rodas4", "dopri5")
#: Cases below this G go to RODAS4 under method "auto", the others to DOP853.
STIFF_BELOW_G = 0.05
#: Stiff and non-stiff values alternate, so that the chunks of DASK_STUDY (G varies slowest)
#: alternate between the two steppers and every worker runs RODAS4 cases after DOP853 ones.
G_VALUES = (0.02, 1.0, 0.03, 3.0, 0.04, 0.3)
ASPECT_B = (0.5, 0.8)
THETA0_DEG = (0.0, 30.0)
ASPECT_C = 0.7
SETTINGS = {"t_end": 30.0, "stiff_below_G": STIFF_BELOW_G}
CLASSIFICATION = {"transient": 5.0}
#: The chunks the loading process runs, in an order no compiling process used, each twice.
LOAD_ORDER = (("auto", 3), ("dopri5", 2), ("dopri5", 3), ("auto", 2), ("auto", 3),
              ("dopri5", 2))

DASK_STUDY = {
    "study": {"name": "cache_dask", "dim": 3},
    "parameters": {"G": list(G_VALUES), "aspect_b": list(ASPECT_B), "aspect_c": ASPECT_C,
                   "theta0_deg": list(THETA0_DEG)},
    "integration": {**SETTINGS, "method": "auto"},
    "classification": CLASSIFICATION,
    "output": {"chunk_size": 2},
}

SIMULATE_CASES = {  # dim -> keyword arguments of simulate
    2: {"G": 0.3, "axes": (1.6, 0.625), "orientation": (0.4,), "dim": 2},
    3: {"G": 0.3, "axes": (1.5, 1.0, 0.6), "orientation": (0.4, 0.2, 0.1), "dim": 3},
}


def batch_rows(dim: int) -> list[tuple]:
    """Rows of test_batch.make_cases: (G, aspect_b, aspect_c, theta0_deg, flow, lam)."""
    return [(g, b, ASPECT_C, th, "shear", None)
            for g in G_VALUES for b in ASPECT_B for th in THETA0_DEG]


def run_chunk(dim: int, method: str, stepper: str | None = None):
    """The chunk of :func:`batch_rows`, or only the cases ``stepper`` runs under "auto"."""
    from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS, evaluate_chunk
    from test_batch import make_cases

    cases = make_cases(batch_rows(dim), dim)
    if stepper is not None:
        cases = cases[(cases["G"] < STIFF_BELOW_G) == (stepper == "rodas4")]
    integration = {**INTEGRATION_DEFAULTS, **SETTINGS, "method": method}
    classification = {**CLASSIFICATION_DEFAULTS, **CLASSIFICATION}
    return evaluate_chunk(cases.reset_index(drop=True), dim, integration, classification,
                          threads=1)


def compile_batch(dim: int, stepper: str):
    """The cases ``stepper`` runs in LOAD_ORDER's chunks, run by ``stepper`` alone."""
    return run_chunk(dim, stepper, None if stepper == "dopri5" else stepper)


def load_batch():
    """Every chunk of LOAD_ORDER, and whether each batch kernel came from the cache."""
    from softparticles.kernels.drivers.batch import case_kernel

    frames = [(method, dim, run_chunk(dim, method)) for method, dim in LOAD_ORDER]
    loaded = {}
    for dim in (2, 3):
        for code, stepper in enumerate(("dopri5", "rodas4", "dop853")):
            kernel = case_kernel(dim, code)
            stats = kernel.stats
            loaded[dim, stepper] = (sum(stats.cache_hits.values()),
                                    sum(stats.cache_misses.values()))
    return frames, loaded


def simulate_all(steppers, dims=(2, 3)):
    import softparticles as sp

    return {(stepper, dim): sp.simulate(**SIMULATE_CASES[dim], t_end=8.0, n_out=41,
                                        method=stepper)
            for stepper in steppers for dim in dims}


def study(out: str, scheduler: str | None = None, interrupt_after: int | None = None):
    """Run DASK_STUDY into ``out``; with ``interrupt_after``, Ctrl-C after that many chunks."""
    import softparticles as sp
    from softparticles.study import evaluate as engine

    if interrupt_after is not None:
        real, calls = engine.evaluate_chunk, []

        def evaluate_then_interrupt(*args, **kwargs):
            if len(calls) == interrupt_after:
                raise KeyboardInterrupt
            calls.append(1)
            return real(*args, **kwargs)

        engine.evaluate_chunk = evaluate_then_interrupt  # looked up at call time
        try:
            sp.run_study(DASK_STUDY, out=out, progress=False)
        except KeyboardInterrupt:
            return None
        raise AssertionError("the study was not interrupted")
    return sp.load(sp.run_study(DASK_STUDY, out=out, scheduler=scheduler, progress=False))


def main(argv: list[str]) -> None:
    action, *args, out = argv
    if action == "compile-batch":
        result = compile_batch(int(args[0]), args[1])
    elif action == "load-batch":
        result = load_batch()
    elif action == "compile-simulate":
        result = simulate_all([args[0]])
    elif action == "load-simulate":
        result = simulate_all(STEPPERS[::-1], dims=(3, 2))
    elif action == "study":
        result = study(args[0])
    elif action == "dask-study":
        result = study(args[0], scheduler="local:2")
    elif action == "interrupted-study":
        result = study(args[0], interrupt_after=int(args[1]))
    else:
        raise SystemExit(f"unknown action {action!r}")
    Path(out).write_bytes(pickle.dumps(result))


if __name__ == "__main__":
    main(sys.argv[1:])
