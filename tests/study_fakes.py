"""A fast stand-in for ``engine.evaluate_chunk``: deterministic summary rows, no numba."""

import numpy as np
import pandas as pd

from softparticles.engine import SUMMARY_COLUMNS

CALLS = []  # (first case_id, number of cases) of every call, for tests that count calls


def fake_regime(g, aspect_b):
    """A simple rule with several regimes across a G x b/a grid."""
    return np.where(g < 0.1, np.where(aspect_b < 0.5, "tumbling", "trembling"),
                    np.where(g > 3.0, "stretching", "steady"))


def fake_evaluate(cases, dim, integration, classification, threads=None):
    assert dim in (2, 3) and "t_end" in integration and "transient" in classification
    CALLS.append((int(cases["case_id"].iloc[0]) if len(cases) else -1, len(cases)))
    n = len(cases)
    g = cases["G"].to_numpy(float)
    ids = cases["case_id"].to_numpy()
    out = {col: cases[col].to_numpy() for col in cases.columns}
    regime = fake_regime(g, cases["aspect_b"].to_numpy(float))
    for name, dtype, _, _ in SUMMARY_COLUMNS:
        if name == "regime":
            out[name] = regime
        elif name == "status":
            out[name] = np.full(n, "ok", dtype=object)
        elif dtype == "bool":
            out[name] = ids % 2 == 0
        elif dtype == "int64":
            out[name] = ids * 3 + 1
        else:
            out[name] = g * (1.0 + 0.001 * ids)
    # Undefined values are NaN, as in the real kernel (no period unless periodic).
    out["period"] = np.where(regime == "tumbling", 2 * np.pi * (1 + g), np.nan)
    df = pd.DataFrame(out)
    for col in ("status", "regime", "flow"):
        df[col] = df[col].astype("string")
    return df


class InterruptOnCall:
    """Like fake_evaluate, but raise KeyboardInterrupt on call number ``k`` (0-based)."""

    def __init__(self, k):
        self.k = k
        self.calls = 0

    def __call__(self, cases, *args, **kwargs):
        self.calls += 1
        if self.calls - 1 == self.k:
            raise KeyboardInterrupt
        return fake_evaluate(cases, *args, **kwargs)
