"""Bit-identity of two checkouts: study chunks and ``simulate`` trajectories, compared exactly.

Produce the same results with each checkout's sources, then compare them::

    PYTHONPATH=/tmp/main-ref/src .venv/bin/python benchmarks/bit_identity.py produce /tmp/bit/ref
    PYTHONPATH=src .venv/bin/python benchmarks/bit_identity.py produce /tmp/bit/new
    .venv/bin/python benchmarks/bit_identity.py compare /tmp/bit/ref /tmp/bit/new

``produce`` runs W2/W3-like chunks (``bench_throughput.workload``: shear, with random G,
shapes and angles) and a chunk of extension and mixed flows through the study engine's
``evaluate_chunk`` with each ``method`` (auto, dopri5, rodas4, dop853), and a few ``simulate``
trajectories, all with the default particle (so that a checkout without viscous or Gent
particles runs them too; ``--particle`` adds ``viscosity_ratio=0`` and, for ``gent-inf``,
``material="gent", Jm=inf`` to the calls where the checkout has them). ``compare`` checks every
DataFrame with ``pandas.testing.assert_frame_equal(check_exact=True)`` and reports each
difference.
"""

from __future__ import annotations

import argparse
import pickle
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

METHODS = ("auto", "dopri5", "rodas4", "dop853")


def _evaluate_chunk():
    try:
        from softparticles.study.evaluate import evaluate_chunk
    except ImportError:
        from softparticles.engine import evaluate_chunk
    return evaluate_chunk


def _defaults():
    try:
        from softparticles.settings import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS
    except ImportError:
        from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS
    return INTEGRATION_DEFAULTS, CLASSIFICATION_DEFAULTS


def chunks(n2: int, n3: int):
    """``(name, dim, cases, integration)`` of the compared study chunks."""
    from bench_throughput import case_table, workload

    rng = np.random.default_rng(7)
    out = [("W2", 2, workload(2, n2, seed=1), {"t_end": 200.0}),
           ("W3", 3, workload(3, n3, seed=2), {"t_end": 100.0})]
    n = max(n3 // 3, 4)
    for flow in ("planar_extension", "uniaxial_extension"):
        g = 10.0 ** rng.uniform(-2.0, 0.0, n)
        out.append((f"3d_{flow}", 3, case_table(g, rng.uniform(0.3, 1.0, n),
                                                 rng.uniform(0.3, 1.0, n),
                                                 rng.uniform(0, 90, n), rng.uniform(0, 30, n),
                                                 flow=flow), {"t_end": 60.0}))
    g = 10.0 ** rng.uniform(-2.0, 0.5, n)
    out.append(("2d_mixed", 2, case_table(g, rng.uniform(0.2, 1.0, n), np.full(n, np.nan),
                                          rng.uniform(0, 90, n), np.zeros(n), flow="mixed",
                                          lam=rng.uniform(-0.8, 0.8, n)), {"t_end": 100.0}))
    return out


def flow_chunks(n: int):
    """``(name, dim, cases, integration)`` of time-dependent and non-elastic chunks.

    Oscillatory and cessation studies, and steady shear of Kelvin-Voigt and Gent particles, in
    2-D and 3-D (for checkouts with flow protocols and materials: ``--flows``).
    """
    from bench_throughput import case_table

    rng = np.random.default_rng(11)
    out = []
    for dim in (2, 3):
        def base(g, dim=dim):
            return case_table(g, rng.uniform(0.3, 1.0, n),
                              rng.uniform(0.3, 1.0, n) if dim == 3 else np.full(n, np.nan),
                              rng.uniform(0, 90, n), rng.uniform(0, 30, n) if dim == 3
                              else np.zeros(n))
        materials = dict(viscosity_ratio=rng.choice([0.0, 0.5, 2.0], n),
                         material="gent" if dim == 3 else "neo_hookean",
                         Jm=rng.uniform(5.0, 50.0, n) if dim == 3 else np.inf)
        cases = base(10.0 ** rng.uniform(-1.5, 0.5, n)).assign(**materials)
        out.append((f"{dim}d_materials", dim, cases, {"t_end": 80.0}))
        omega = 10.0 ** rng.uniform(-1.0, 1.0, n)
        cases = base(10.0 ** rng.uniform(-1.5, 0.5, n)).assign(
            protocol="oscillatory", omega=omega, strain_amplitude=1.0 / omega,
            viscosity_ratio=materials["viscosity_ratio"])
        cases["De"] = cases["omega"] * cases["G"]
        out.append((f"{dim}d_oscillatory", dim, cases, {"t_end": 60.0}))
        cases = base(10.0 ** rng.uniform(-1.5, 0.5, n)).assign(
            protocol="cessation", t_off=rng.uniform(2.0, 10.0, n), **materials)
        out.append((f"{dim}d_cessation", dim, cases, {"t_end": 40.0}))
    return out


FLOW_TRAJECTORIES = (
    dict(G=0.3, dim=2, protocol="oscillatory", omega=0.5, t_end=30.0, n_out=61),
    dict(G=0.2, dim=3, protocol="oscillatory", omega=2.0, t_end=20.0, n_out=41,
         viscosity_ratio=1.0),
    dict(G=0.3, dim=2, protocol="cessation", t_off=5.0, t_end=20.0, n_out=41,
         material="gent", Jm=20.0),
    dict(G=0.1, dim=3, axes=(2.0, 1.0, 0.5), protocol="cessation", t_off=8.0, t_end=20.0,
         n_out=41, viscosity_ratio=0.5, method="rodas4"),
)

TRAJECTORIES = (
    dict(G=0.3, dim=2, t_end=30.0, n_out=61),
    dict(G=0.05, dim=2, axes=(2.0, 1.0), t_end=40.0, n_out=81, method="dopri5"),
    dict(G=0.002, dim=2, axes=(1.5, 1.0), t_end=20.0, n_out=21),
    dict(G=0.4, dim=3, t_end=30.0, n_out=61),
    dict(G=0.1, dim=3, axes=(2.0, 1.0, 0.5), orientation_deg=(30.0, 10.0, 0.0), t_end=40.0,
         n_out=81),
    dict(G=0.2, dim=3, axes=(3.0, 1.0, 1.0), t_end=40.0, n_out=41, method="rodas4"),
    dict(G=0.3, dim=3, flow="planar_extension", t_end=12.0, n_out=13, method="dopri5"),
    dict(G=0.2, dim=3, flow="uniaxial_extension", t_end=20.0, n_out=21),
    dict(G=0.5, dim=3, tau0=[[0.2, 0.05, 0.0], [0.05, -0.1, 0.0], [0.0, 0.0, -0.1]],
         t_end=20.0, n_out=21),
)


def produce(out: Path, n2: int, n3: int, particle: str, flows: bool = False) -> None:
    from softparticles import simulate

    evaluate_chunk = _evaluate_chunk()
    integration_defaults, classification = _defaults()
    extra = {}
    if particle != "default":
        extra["viscosity_ratio"] = 0.0
    if particle == "gent-inf":
        extra.update(material="gent", Jm=np.inf)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for name, dim, cases, settings in [*chunks(n2, n3),
                                       *(flow_chunks(max(n3 // 3, 8)) if flows else [])]:
        if particle != "default":
            cases = cases.assign(viscosity_ratio=0.0)
        for method in METHODS:
            integration = {**integration_defaults, **settings, "method": method}
            frame = evaluate_chunk(cases, dim, integration, dict(classification), threads=2)
            results[f"chunk {name} {method}"] = frame
            print(f"chunk {name} {method}: {len(frame)} cases", flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k, kwargs in enumerate(TRAJECTORIES + (FLOW_TRAJECTORIES if flows else ())):
            df = simulate(**kwargs, **extra)
            results[f"simulate {k} {kwargs}"] = df
            print(f"simulate {k}: {len(df)} rows, {df.attrs['status']}", flush=True)
    with open(out / "results.pkl", "wb") as fh:
        pickle.dump(results, fh)


def compare(ref: Path, new: Path) -> int:
    with open(ref / "results.pkl", "rb") as fh:
        a = pickle.load(fh)
    with open(new / "results.pkl", "rb") as fh:
        b = pickle.load(fh)
    failures = 0
    for key in a:
        left, right = a[key], b.get(key)
        if right is None:
            print(f"MISSING {key}")
            failures += 1
            continue
        common = [c for c in left.columns if c in right.columns]
        extra = [c for c in right.columns if c not in left.columns]
        try:
            pd.testing.assert_frame_equal(left[common], right[common], check_exact=True)
            for name in ("status", "n_steps", "n_rejected", "n_rhs", "method"):
                if left.attrs.get(name) != right.attrs.get(name):
                    raise AssertionError(f"attrs[{name!r}]: {left.attrs.get(name)} != "
                                         f"{right.attrs.get(name)}")
        except AssertionError as exc:
            failures += 1
            print(f"DIFFERENT {key}: {str(exc).splitlines()[0:3]}")
            continue
        note = f" (columns only in the new one: {extra})" if extra else ""
        print(f"identical {key}: {left.shape[0]} rows x {len(common)} columns{note}")
    print(f"{len(a) - failures} of {len(a)} identical")
    return 1 if failures else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("produce")
    p.add_argument("out", type=Path)
    p.add_argument("--cases-2d", type=int, default=200)
    p.add_argument("--cases-3d", type=int, default=150)
    p.add_argument("--particle", choices=("default", "kappa0", "gent-inf"), default="default")
    p.add_argument("--flows", action="store_true",
                   help="add oscillatory, cessation, Kelvin-Voigt and Gent chunks and "
                        "trajectories (checkouts that have them)")
    c = sub.add_parser("compare")
    c.add_argument("ref", type=Path)
    c.add_argument("new", type=Path)
    args = parser.parse_args()
    if args.command == "produce":
        produce(args.out, args.cases_2d, args.cases_3d, args.particle, args.flows)
        return 0
    return compare(args.ref, args.new)


if __name__ == "__main__":
    raise SystemExit(main())
