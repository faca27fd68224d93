"""One chunk of a parameter study through the batch kernel: cases in, summary rows out.

This is the seam between the study engine (spec, sampling, sinks, backends), which only ever
calls :func:`evaluate_chunk`, and the compiled kernels. A backend calls it (or a stand-in
with the same signature) through :func:`call_evaluate`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..settings import INTEGRATION_DEFAULTS, STEPPER_LABELS, stepper_codes, stiff_threshold
from .schema import REGIME_LABELS, STATUS_LABELS, SUMMARY_COLUMNS

#: Raised whenever the engine's results for an unchanged study spec change (2: DOP853 as the
#: explicit stepper of "auto", Simpson window means, turn-limited steps; 3: the 3-D right-hand
#: side's frame changes reordered, 3-D results differ in rounding; 4: a process that loaded
#: kernels other processes had compiled could run a case through another dimension's or
#: stepper's kernel, so datasets of revision 3 may hold such rows). Stored in a study's
#: manifest: a dataset of another revision is not resumed, so no dataset mixes two engines.
ENGINE_REVISION = 4


def evaluate_chunk(cases: pd.DataFrame, dim: int, integration: dict, classification: dict,
                   threads: int | None = None) -> pd.DataFrame:
    """Integrate and classify every case of a chunk.

    Parameters
    ----------
    cases : pandas.DataFrame
        One row per case with the columns of :data:`CASE_COLUMNS` (already validated).
    dim : int
        2 or 3 (the whole study has one dimension).
    integration, classification : dict
        Settings with the keys of :data:`INTEGRATION_DEFAULTS` / :data:`CLASSIFICATION_DEFAULTS`.
    threads : int, optional
        numba thread count for this call (results do not depend on it).

    Returns
    -------
    pandas.DataFrame
        ``cases`` followed by the columns of :data:`SUMMARY_COLUMNS`, same row order.
    """
    from ..codes import model_code
    from ..kernels.drivers.batch import run_batch
    from ..kernels.model.params import pack_params

    n = len(cases)
    g = cases["G"].to_numpy(np.float64)
    shapes = np.empty((n, 5))
    shapes[:, 0] = cases["aspect_b"].to_numpy(np.float64)
    shapes[:, 1] = cases["aspect_c"].to_numpy(np.float64) if dim == 3 else 1.0
    shapes[:, 2:] = np.radians(cases[["theta0_deg", "phi0_deg", "psi0_deg"]].to_numpy(np.float64))
    l0 = np.empty((n, 3, 3))
    for i in range(3):
        for j in range(3):
            l0[:, i, j] = cases[f"L0_{i + 1}{j + 1}"].to_numpy(np.float64)
    steppers = stepper_codes(integration.get("method", "auto"), g,
                             stiff_threshold(integration.get("stiff_below_G"), dim))
    floats, ints = run_batch(model_code(dim), shapes, pack_params(g, l0),
                             settings_vector(integration, classification, dim), steppers,
                             threads)
    return summary_frame(cases, floats, ints)


def settings_vector(integration: dict, classification: dict, dim: int) -> np.ndarray:
    """The batch kernel's settings vector (``kernels.drivers.batch.SETTING_NAMES``).

    ``dim`` is not part of it (the stepper choice of "auto" is made before, per case).
    """
    from ..kernels.drivers.batch import settings_vector as pack

    return pack({**INTEGRATION_DEFAULTS, **integration, **classification})


def summary_frame(cases: pd.DataFrame, floats: np.ndarray, ints: np.ndarray) -> pd.DataFrame:
    """Attach the kernel's summary arrays to the case table as typed columns."""
    from ..kernels.analysis.online import FLOAT_FIELDS, INT_FIELDS

    out = {col: cases[col].to_numpy() for col in cases.columns}
    out["status"] = np.asarray(STATUS_LABELS, dtype=object)[ints[:, INT_FIELDS.index("status")]]
    out["regime"] = np.asarray(REGIME_LABELS, dtype=object)[ints[:, INT_FIELDS.index("regime")]]
    out["stepper"] = np.asarray(STEPPER_LABELS, dtype=object)[
        ints[:, INT_FIELDS.index("stepper")]]
    for name, dtype, _, _ in SUMMARY_COLUMNS:
        if name in ("status", "regime", "stepper"):
            continue
        if name in FLOAT_FIELDS:
            out[name] = floats[:, FLOAT_FIELDS.index(name)]
        elif dtype == "bool":
            out[name] = ints[:, INT_FIELDS.index(name)].astype(bool)
        else:
            out[name] = ints[:, INT_FIELDS.index(name)].astype(np.int64)
    df = pd.DataFrame(out)
    df["status"] = df["status"].astype("string")
    df["regime"] = df["regime"].astype("string")
    df["stepper"] = df["stepper"].astype("string")
    df["flow"] = df["flow"].astype("string")
    return df


def call_evaluate(evaluate, spec: dict, cases: pd.DataFrame, threads: int | None = None):
    """``evaluate(cases, dim, integration, classification, threads)`` with a spec's settings.

    ``evaluate`` is :func:`evaluate_chunk` or a stand-in with its signature; it gets copies of
    the spec's settings, so it cannot change the spec.
    """
    return evaluate(cases, spec["study"]["dim"], dict(spec["integration"]),
                    dict(spec["classification"]), threads)


_KERNEL_EVALUATE = evaluate_chunk


def runs_kernels(evaluate) -> bool:
    """Whether ``evaluate`` is :func:`evaluate_chunk` itself, not a stand-in (a test's).

    Only the real one compiles the batch kernels on first use.
    """
    return evaluate is _KERNEL_EVALUATE


def validate_threads(threads) -> int | None:
    """``None``, or an integer from 1 to ``numba.config.NUMBA_NUM_THREADS``."""
    if threads is None:
        return None
    import numba

    limit = numba.config.NUMBA_NUM_THREADS
    if (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
            or not 1 <= threads <= limit):
        raise ValueError(f"threads: must be an integer from 1 to {limit} "
                         f"(numba.config.NUMBA_NUM_THREADS), got {threads!r}")
    return int(threads)
