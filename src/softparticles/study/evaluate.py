"""One chunk of a parameter study through the batch kernel: cases in, summary rows out.

This is the seam between the study engine (spec, sampling, sinks, backends), which only ever
calls :func:`evaluate_chunk`, and the compiled kernels. A backend calls it (or a stand-in
with the same signature) through :func:`call_evaluate`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..settings import (
    INTEGRATION_DEFAULTS,
    PROTOCOL_CLASSIFICATION_DEFAULTS,
    STEPPER_LABELS,
    STUDY_PROTOCOLS,
    stepper_codes,
    stiff_threshold,
    stiffness_G,
)
from .schema import PROTOCOL_SUMMARY_COLUMNS, REGIME_LABELS, STATUS_LABELS

#: Raised whenever the engine's results for an unchanged study spec change (2: DOP853 as the
#: explicit stepper of "auto", Simpson window means, turn-limited steps; 3: the 3-D right-hand
#: side's frame changes reordered, 3-D results differ in rounding; 4: a process that loaded
#: kernels other processes had compiled could run a case through another dimension's or
#: stepper's kernel, so datasets of revision 3 may hold such rows; 5: the amplitudes, and the
#: theta minima of the trembling test, from extremes located on the dense output). Stored in a
#: study's manifest: a dataset of another revision is not resumed, so no dataset mixes two
#: engines.
ENGINE_REVISION = 5


def evaluate_chunk(cases: pd.DataFrame, dim: int, integration: dict, classification: dict,
                   threads: int | None = None) -> pd.DataFrame:
    """Integrate and classify every case of a chunk.

    Parameters
    ----------
    cases : pandas.DataFrame
        One row per case with the columns of :data:`CASE_COLUMNS` (already validated). Without
        the columns of the particle's constitution (``viscosity_ratio``, ``material``, ``Jm``)
        the cases are the seed paper's elastic neo-Hookean particles. A ``protocol`` column
        (one value for the whole chunk, from ``settings.STUDY_PROTOCOLS``; steady when absent)
        selects the flow protocol, whose case columns (``schema.PROTOCOL_CASE_COLUMNS``:
        ``omega`` for oscillatory, ``t_off`` for cessation) the table then also has; every
        protocol runs with every material and viscosity ratio.
    dim : int
        2 or 3 (the whole study has one dimension).
    integration, classification : dict
        Settings with the keys of :data:`INTEGRATION_DEFAULTS` and of the protocol's
        ``settings.PROTOCOL_CLASSIFICATION_DEFAULTS`` (defaults where missing).
    threads : int, optional
        numba thread count for this call (results do not depend on it).

    Returns
    -------
    pandas.DataFrame
        ``cases`` followed by the protocol's ``schema.PROTOCOL_SUMMARY_COLUMNS``
        (:data:`SUMMARY_COLUMNS` for steady flows), same row order; a steady study's
        ``tau_*_final`` is the elastic stress (the Gent factor applied).
    """
    from ..codes import MATERIAL_LABELS, PROTOCOL_LABELS, model_code
    from ..kernels.drivers.batch import run_batch
    from ..kernels.model.params import pack_params

    protocol = chunk_protocol(cases)
    n = len(cases)
    g = cases["G"].to_numpy(np.float64)
    kappa = _column(cases, "viscosity_ratio", 0.0)
    jm = _column(cases, "Jm", np.inf)
    materials = (cases["material"].to_numpy(dtype=object) if "material" in cases
                 else np.full(n, "neo_hookean", dtype=object))
    shapes = np.empty((n, 5))
    shapes[:, 0] = cases["aspect_b"].to_numpy(np.float64)
    shapes[:, 1] = cases["aspect_c"].to_numpy(np.float64) if dim == 3 else 1.0
    shapes[:, 2:] = np.radians(cases[["theta0_deg", "phi0_deg", "psi0_deg"]].to_numpy(np.float64))
    l0 = np.empty((n, 3, 3))
    for i in range(3):
        for j in range(3):
            l0[:, i, j] = cases[f"L0_{i + 1}{j + 1}"].to_numpy(np.float64)
    steppers = stepper_codes(integration.get("method", "auto"), stiffness_G(g, kappa, dim),
                             stiff_threshold(integration.get("stiff_below_G"), dim))
    protocol_params = {}
    if protocol == "oscillatory":
        protocol_params["omega"] = cases["omega"].to_numpy(np.float64)
    elif protocol == "cessation":
        protocol_params["t_off"] = cases["t_off"].to_numpy(np.float64)
    protocol_code = PROTOCOL_LABELS.index(protocol)
    params = pack_params(g, l0, kappa, jm, **protocol_params)
    settings = settings_vector(integration, classification, dim, protocol)
    labels = list(dict.fromkeys(materials))
    if len(labels) == 1:  # a study has one material: the whole chunk at once
        floats, ints = run_batch(
            model_code(dim, 0, MATERIAL_LABELS.index(labels[0]), protocol_code), shapes,
            params, settings, steppers, threads)
    else:
        floats = ints = None
        for label in labels:
            picked = np.flatnonzero(materials == label)
            f_part, i_part = run_batch(
                model_code(dim, 0, MATERIAL_LABELS.index(label), protocol_code),
                shapes[picked], params[picked], settings, steppers[picked], threads)
            if floats is None:
                floats = np.empty((n, f_part.shape[1]))
                ints = np.empty((n, i_part.shape[1]), dtype=i_part.dtype)
            floats[picked], ints[picked] = f_part, i_part
    if protocol == "steady":
        _elastic_final_stress(floats, g, jm)
    return summary_frame(cases, floats, ints, protocol)


def chunk_protocol(cases: pd.DataFrame) -> str:
    """The flow protocol of a chunk: its ``protocol`` column's one value, or steady."""
    if "protocol" not in cases.columns:
        return "steady"
    values = pd.unique(cases["protocol"])
    if len(values) != 1 or values[0] not in STUDY_PROTOCOLS:
        raise ValueError(f"protocol: a chunk needs one protocol of {', '.join(STUDY_PROTOCOLS)},"
                         f" got {', '.join(map(str, values))}")
    return str(values[0])


def _column(cases: pd.DataFrame, name: str, default: float) -> np.ndarray:
    if name in cases:
        return cases[name].to_numpy(np.float64)
    return np.full(len(cases), default)


def _elastic_final_stress(floats: np.ndarray, g: np.ndarray, jm: np.ndarray) -> None:
    """``tau_*_final`` from the state's ``tau`` to the Gent elastic stress ``f tau``, in place.

    ``f = 1 / (1 - (G / Jm) tr tau)`` (``kernels.model.materials.gent``; the trace is frame
    invariant, NaN ``tau_cc`` in 2-D counts as 0). Rows with ``Jm = inf`` are left as they are.
    """
    from ..kernels.analysis.online import FLOAT_FIELDS

    finite = np.isfinite(jm)
    if not finite.any():
        return
    first = FLOAT_FIELDS.index("tau_aa_final")
    block = floats[finite, first:first + 6]
    trace = np.nansum(block[:, :3], axis=1)
    floats[finite, first:first + 6] = block / (1.0 - g[finite] / jm[finite] * trace)[:, None]


def settings_vector(integration: dict, classification: dict, dim: int,
                    protocol: str = "steady") -> np.ndarray:
    """The batch kernel's settings vector (``kernels.drivers.batch.setting_names(protocol)``).

    ``dim`` is not part of it (the stepper choice of "auto" is made before, per case).
    """
    from ..kernels.drivers.batch import settings_vector as pack

    return pack({**INTEGRATION_DEFAULTS, **PROTOCOL_CLASSIFICATION_DEFAULTS[protocol],
                 **integration, **classification}, protocol)


def summary_frame(cases: pd.DataFrame, floats: np.ndarray, ints: np.ndarray,
                  protocol: str = "steady") -> pd.DataFrame:
    """Attach the kernel's summary arrays to the case table as typed columns."""
    from ..kernels.drivers.batch import study_observer

    observer = study_observer(protocol)
    float_fields, int_fields = observer.FLOAT_FIELDS, observer.INT_FIELDS

    out = {col: cases[col].to_numpy() for col in cases.columns}
    out["status"] = np.asarray(STATUS_LABELS, dtype=object)[ints[:, int_fields.index("status")]]
    out["regime"] = np.asarray(REGIME_LABELS, dtype=object)[ints[:, int_fields.index("regime")]]
    out["stepper"] = np.asarray(STEPPER_LABELS, dtype=object)[
        ints[:, int_fields.index("stepper")]]
    for name, dtype, _, _ in PROTOCOL_SUMMARY_COLUMNS[protocol]:
        if name in ("status", "regime", "stepper"):
            continue
        if name in float_fields:
            out[name] = floats[:, float_fields.index(name)]
        elif dtype == "bool":
            out[name] = ints[:, int_fields.index(name)].astype(bool)
        else:
            out[name] = ints[:, int_fields.index(name)].astype(np.int64)
    df = pd.DataFrame(out)
    df["status"] = df["status"].astype("string")
    df["regime"] = df["regime"].astype("string")
    df["stepper"] = df["stepper"].astype("string")
    df["flow"] = df["flow"].astype("string")
    if "protocol" in df.columns:
        df["protocol"] = df["protocol"].astype("string")
    if "material" in df:
        df["material"] = df["material"].astype("string")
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
