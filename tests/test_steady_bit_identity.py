"""A steady flow gives the results of the engine before the flow protocols, bit for bit.

The reference frames in ``tests/data/steady_reference/`` were written by the engine of main at
commit 42dc8cb (engine revision 5, with the viscous and Gent particles; before the protocols
existed), with this file run as a script::

    PYTHONPATH=<checkout of 42dc8cb>/src:tests python tests/test_steady_bit_identity.py DIR

They are study chunks of 2-D and 3-D cases (shear, planar extension, mixed flows, stiff and
soft particles) through each stepper, and ``simulate`` trajectories. Columns a newer engine
adds (the trajectory's ``rate`` and ``strain``) are not compared. A deliberate change of the
steady results (a new ``ENGINE_REVISION``) rewrites the references the same way.
"""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

DATA = Path(__file__).resolve().parent / "data" / "steady_reference"


def _rows(dim, seed):
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(10 if dim == 2 else 6):
        flow, lam = [("shear", None), ("planar_extension", None),
                     ("mixed", float(rng.uniform(-0.8, 0.8)))][k % 3]
        rows.append((float(10 ** rng.uniform(-3.0, 0.7)), float(rng.uniform(0.3, 1.0)),
                     float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.0, 90.0)), flow, lam))
    return rows


def frames() -> dict:
    """The compared frames, by name."""
    from softparticles import simulate
    from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS, evaluate_chunk
    from test_batch import make_cases

    out = {}
    for dim, methods in ((2, ("auto", "dopri5", "rodas4")), (3, ("dop853", "rodas4"))):
        cases = make_cases(_rows(dim, 100 + dim), dim)
        for method in methods:
            integration = {**INTEGRATION_DEFAULTS, "t_end": 40.0, "method": method}
            out[f"chunk_{dim}d_{method}"] = evaluate_chunk(cases, dim, integration,
                                                          dict(CLASSIFICATION_DEFAULTS), 2)
    out["simulate_3d"] = simulate(0.2, axes=(1.6, 1.0, 0.7), orientation_deg=(20.0, 10.0, 5.0),
                                  t_end=15.0, n_out=31)
    out["simulate_2d_rodas4"] = simulate(0.004, dim=2, axes=(1.5, 1 / 1.5), method="rodas4",
                                         t_end=10.0, n_out=21)
    return out


@pytest.mark.slow
def test_steady_results_are_those_of_the_engine_before_the_protocols():
    references = sorted(DATA.glob("*.parquet"))
    assert len(references) == 7
    computed = frames()
    for path in references:
        expected = _plain_strings(pd.read_parquet(path))
        got = _plain_strings(computed[path.stem][list(expected.columns)])
        pd.testing.assert_frame_equal(got, expected, check_exact=True)


def _plain_strings(frame: pd.DataFrame) -> pd.DataFrame:
    """String columns as object columns (Parquet may bring them back as another string type)."""
    frame = frame.copy()
    for column in frame.columns:
        if isinstance(frame[column].dtype, pd.StringDtype):
            frame[column] = frame[column].astype(object)
    return frame


if __name__ == "__main__":
    DATA_OUT = Path(sys.argv[1])
    DATA_OUT.mkdir(parents=True, exist_ok=True)
    for name, frame in frames().items():
        frame.to_parquet(DATA_OUT / f"{name}.parquet")
        print(f"wrote {DATA_OUT / name}.parquet ({len(frame)} rows)")
