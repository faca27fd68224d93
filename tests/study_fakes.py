"""A fast stand-in for ``study.evaluate.evaluate_chunk``: deterministic summary rows, no numba."""

import copy

import numpy as np
import pandas as pd

from softparticles.settings import stiff_threshold
from softparticles.study.schema import SUMMARY_COLUMNS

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
        elif name == "stepper":
            threshold = stiff_threshold(integration["stiff_below_G"], dim)
            out[name] = np.where(g < threshold, "rodas4", "dopri5")
        elif dtype == "bool":
            out[name] = ids % 2 == 0
        elif dtype == "int64":
            out[name] = ids * 3 + 1
        else:
            out[name] = g * (1.0 + 0.001 * ids)
    # Undefined values are NaN, as in the real kernel (no period unless periodic).
    out["period"] = np.where(regime == "tumbling", 2 * np.pi * (1 + g), np.nan)
    df = pd.DataFrame(out)
    for col in ("status", "regime", "stepper", "flow"):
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


#: A tiny 2-D study: 48 cases in 5 chunks, the last one of 8.
TINY_STUDY = {
    "study": {"name": "tiny", "dim": 2},
    "parameters": {"G": {"log": [0.01, 10.0], "n": 6}, "aspect_b": {"linear": [0.2, 1.0], "n": 4},
                   "theta0_deg": [0.0, 45.0]},
    "integration": {"t_end": 50.0},
    "output": {"chunk_size": 10},
}


def with_changes(changes, base):
    """Copy of ``base`` with ``{"section.key": value}`` set (value None deletes the key)."""
    raw = copy.deepcopy(base)
    for dotted, value in changes.items():
        *path, key = dotted.split(".")
        table = raw
        for part in path:
            table = table.setdefault(part, {})
        if value is None:
            table.pop(key, None)
        else:
            table[key] = value
    return raw
