"""One chunk of a parameter study through the batch kernel: cases in, summary rows out.

This is the seam between the study engine (spec, sampling, sinks, backends), which only ever
calls :func:`evaluate_chunk`, and the compiled kernels.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .codes import (  # the labels of the codes the kernels write, and the stepper policy
    AUTO_EXPLICIT,
    METHODS,
    REGIME_LABELS,
    STATUS_LABELS,
    STEPPER_LABELS,
    STIFF_BELOW_G,
    stiff_threshold,
)

__all__ = ["AUTO_EXPLICIT", "CASE_COLUMNS", "CLASSIFICATION_DEFAULTS", "ENGINE_REVISION",
           "INTEGRATION_DEFAULTS", "METHODS", "PROTOCOL_CASE_COLUMNS",
           "PROTOCOL_CLASSIFICATION_DEFAULTS", "PROTOCOL_SUMMARY_COLUMNS", "REGIME_LABELS",
           "STATUS_LABELS", "STEPPER_LABELS", "STIFF_BELOW_G", "STUDY_PROTOCOLS",
           "SUMMARY_COLUMNS", "evaluate_chunk", "stiff_threshold", "summary_frame"]

#: Input columns a case table must have (one row per case), with units.
CASE_COLUMNS = (
    ("case_id", "int64", "", "stable index of the case in the study"),
    ("G", "float64", "1", "viscous/elastic stress ratio mu_f rate / eta_s, eq. (2.13)"),
    ("aspect_b", "float64", "1", "initial b/a (stress-free reference shape)"),
    ("aspect_c", "float64", "1", "initial c/a (NaN in 2-D)"),
    ("theta0_deg", "float64", "deg", "initial azimuth of axis a in the x1-x2 plane"),
    ("phi0_deg", "float64", "deg", "initial elevation of axis a towards x3 (3-D)"),
    ("psi0_deg", "float64", "deg", "initial roll of b, c about a (3-D)"),
    ("flow", "string", "", "flow name, or 'matrix' for an explicit velocity gradient"),
    ("lam", "float64", "1", "flow-type parameter of 'mixed' (NaN otherwise)"),
    *((f"L0_{i}{j}", "float64", "1/time", f"velocity gradient du_{i}/dx_{j}")
      for i in (1, 2, 3) for j in (1, 2, 3)),
)

#: Summary columns added by :func:`evaluate_chunk`, with units and meaning.
SUMMARY_COLUMNS = (
    ("status", "string", "", "solver status: ok, max_steps, step_underflow, non_finite"),
    ("regime", "string", "", "steady, trembling, tumbling, stretching, undetermined, failed"),
    ("t_stop", "float64", "1/rate", "time the integration stopped (early or at t_end)"),
    ("early_stop", "bool", "", "stopped before t_end because the regime was settled"),
    ("settling_time", "float64", "1/rate",
     "steady: time from which the state stayed steady; periodic: time of the first counted "
     "event; NaN otherwise"),
    ("period", "float64", "1/rate",
     "tumbling: full turn (2 x half_period, comparable with Jeffery's 2 pi (r + 1/r)); "
     "trembling: oscillation period of theta; NaN otherwise"),
    ("half_period", "float64", "1/rate", "tumbling: mean time between half-turn events"),
    ("n_half_turns", "int64", "", "half-turn events (theta crossing -pi/2 - k pi) after transient"),
    ("n_oscillations", "int64", "", "maxima of theta counted after the transient"),
    ("theta_mean", "float64", "rad", "mean of unwrapped theta over the analysis window"),
    ("theta_amp", "float64", "rad", "half the peak-to-peak range of theta over the window"),
    ("omega1_mean", "float64", "1", "mean b/a over the window"),
    ("omega1_amp", "float64", "1", "half peak-to-peak of b/a over the window"),
    ("omega2_mean", "float64", "1", "mean c/a over the window (NaN in 2-D)"),
    ("omega2_amp", "float64", "1", "half peak-to-peak of c/a over the window (NaN in 2-D)"),
    ("mu_int_mean", "float64", "1", "window average of the intrinsic viscosity, (4.18)/(5.6)"),
    ("N1_mean", "float64", "1", "window average of the first normal stress difference (5.7)"),
    ("N2_mean", "float64", "1", "window average of the second normal stress difference (5.7)"),
    ("window_start", "float64", "1/rate", "start of the analysis window"),
    ("theta_rate", "float64", "rad/time", "mean d theta/dt over the window (< 0: tumbling)"),
    ("log_aspect_rate", "float64", "1/time", "mean d ln(a_max/a_min)/dt over the window"),
    ("aspect_max", "float64", "1", "largest a_max/a_min reached"),
    ("steady_residual", "float64", "1", "final max |dy/dt| / (1 + |y|) of the state"),
    ("amp_ratio", "float64", "1", "last/previous theta oscillation amplitude (damping test)"),
    ("mu_int_final", "float64", "1", "intrinsic viscosity at t_stop"),
    ("N1_final", "float64", "1", "N1 at t_stop"),
    ("N2_final", "float64", "1", "N2 at t_stop (NaN in 2-D)"),
    ("omega1_final", "float64", "1", "b/a at t_stop"),
    ("omega2_final", "float64", "1", "c/a at t_stop"),
    ("theta_final", "float64", "rad", "azimuth of axis a at t_stop (unwrapped)"),
    ("phi_final", "float64", "rad", "elevation of axis a at t_stop"),
    ("psi_final", "float64", "rad", "roll of b, c about a at t_stop"),
    ("tau_aa_final", "float64", "1", "extra stress tau_aa in the particle axes at t_stop"),
    ("tau_bb_final", "float64", "1", "tau_bb in the particle axes at t_stop"),
    ("tau_cc_final", "float64", "1", "tau_cc in the particle axes at t_stop (NaN in 2-D)"),
    ("tau_ab_final", "float64", "1", "tau_ab in the particle axes at t_stop"),
    ("tau_ac_final", "float64", "1", "tau_ac in the particle axes at t_stop (NaN in 2-D)"),
    ("tau_bc_final", "float64", "1", "tau_bc in the particle axes at t_stop (NaN in 2-D)"),
    ("n_steps", "int64", "", "accepted steps"),
    ("n_rejected", "int64", "", "rejected steps"),
    ("n_rhs", "int64", "", "right-hand-side evaluations"),
    ("stepper", "string", "", "dop853, dopri5 or rodas4 (integration.method, stiff_below_G)"),
)

#: Integration settings and their defaults.
INTEGRATION_DEFAULTS = {"t_end": 200.0, "rtol": 1e-6, "atol": 1e-9, "max_steps": 500_000,
                        "h_max": float("inf"), "method": "auto", "stiff_below_G": None}
#: Raised whenever the engine's results for an unchanged study spec change (2: DOP853 as the
#: explicit stepper of "auto", Simpson window means, turn-limited steps; 3: the 3-D right-hand
#: side's frame changes reordered, 3-D results differ in rounding; 4: a process that loaded
#: kernels other processes had compiled could run a case through another dimension's or
#: stepper's kernel, so datasets of revision 3 may hold such rows). Stored in a study's
#: manifest: a dataset of another revision is not resumed, so no dataset mixes two engines.
ENGINE_REVISION = 4
#: Classification settings and their defaults (documented in the README).
CLASSIFICATION_DEFAULTS = {
    "transient": 20.0,
    "periods": 3,
    "steady_tol": 1e-6,
    "steady_hold": 10.0,
    "max_aspect": 1e4,
    "min_amplitude": 1e-5,
    "early_stop": True,
}


#: The flow protocols a study can run (``codes.PROTOCOL``; "rest" has nothing to study).
STUDY_PROTOCOLS = ("steady", "oscillatory", "cessation")
#: The case columns of each protocol beyond :data:`CASE_COLUMNS` (the flow's time dependence
#: ``L0(t) = g(t) L_hat``, ``L_hat`` in the ``L0_ij`` columns), with units.
PROTOCOL_CASE_COLUMNS = {
    "steady": (),
    "oscillatory": (
        ("omega", "float64", "rate",
         "angular frequency of g = cos(omega t), in units of the rate amplitude"),
        ("strain_amplitude", "float64", "1", "strain amplitude gamma_0 = 1/omega"),
        ("De", "float64", "1", "Deborah number omega G (frequency x relaxation time)"),
    ),
    "cessation": (
        ("t_off", "float64", "1/rate", "time the flow stops (g = 1 before, 0 from then on)"),
    ),
}
#: Summary columns of the oscillatory protocol (:mod:`.kernels.analysis.oscillatory`): the
#: last complete cycle of the response; intrinsic quantities are per volume fraction.
OSCILLATORY_SUMMARY_COLUMNS = (
    ("status", "string", "", "solver status: ok, max_steps, step_underflow, non_finite"),
    ("regime", "string", "", "periodic, stretching, undetermined, failed"),
    ("t_stop", "float64", "1/rate", "time the integration stopped (early or at t_end)"),
    ("early_stop", "bool", "", "stopped because the response was periodic"),
    ("settling_time", "float64", "1/rate",
     "end of the first cycle that passed the periodicity test after the transient; NaN if none"),
    ("n_cycles", "int64", "", "complete cycles integrated"),
    ("periodic_error", "float64", "1",
     "estimated distance of the state from the periodic response at the end of the last cycle "
     "(scaled max norm, d_c / (1 - r) from the last two cycle-to-cycle differences)"),
    ("eta_prime", "float64", "1",
     "intrinsic dynamic viscosity eta': first harmonic of Xi_12 in phase with the rate, over "
     "the rate amplitude"),
    ("eta_double_prime", "float64", "1",
     "intrinsic eta'': first harmonic of Xi_12 in phase with the strain, over the rate amplitude"),
    ("G_prime", "float64", "1", "intrinsic storage modulus G' = omega eta''"),
    ("G_double_prime", "float64", "1", "intrinsic loss modulus G'' = omega eta'"),
    ("I3_I1", "float64", "1", "third over first harmonic amplitude of Xi_12"),
    ("N1_mean", "float64", "1", "cycle mean of the first normal stress difference"),
    ("N1_h2", "float64", "1", "amplitude of the second harmonic of N1"),
    ("N2_mean", "float64", "1", "cycle mean of N2 (NaN in 2-D)"),
    ("D_min", "float64", "1",
     "smallest deformation (a_max - a_min)/(a_max + a_min) over the cycle"),
    ("D_max", "float64", "1", "largest deformation over the cycle"),
    ("theta_min", "float64", "rad",
     "smallest azimuth of the longest axis in the x1-x2 plane over the cycle (unwrapped)"),
    ("theta_max", "float64", "rad", "largest azimuth of the longest axis over the cycle"),
    ("aspect_max", "float64", "1", "largest a_max/a_min reached"),
    ("n_steps", "int64", "", "accepted steps"),
    ("n_rejected", "int64", "", "rejected steps"),
    ("n_rhs", "int64", "", "right-hand-side evaluations"),
    ("stepper", "string", "", "dop853, dopri5 or rodas4 (integration.method, stiff_below_G)"),
)
#: Summary columns of the cessation protocol (:mod:`.kernels.analysis.recovery`). The strain
#: is the Taylor deformation of the principal stretches of B = I + G tau (the deformation from
#: the rest shape, in any orientation; D itself for an initially round particle).
CESSATION_SUMMARY_COLUMNS = (
    ("status", "string", "", "solver status: ok, max_steps, step_underflow, non_finite"),
    ("regime", "string", "", "recovered, stretching, undetermined, failed"),
    ("t_stop", "float64", "1/rate", "time the integration stopped (early or at t_end)"),
    ("early_stop", "bool", "", "stopped because the particle had recovered (rest_tol)"),
    ("D_off", "float64", "1", "deformation (a_max - a_min)/(a_max + a_min) at t_off"),
    ("strain_off", "float64", "1", "deformation from the rest shape at t_off"),
    ("theta_off", "float64", "rad",
     "azimuth of the longest axis in the x1-x2 plane at t_off (NaN for a round shape)"),
    ("recovery_time", "float64", "1/rate",
     "time after t_off at which the strain fell to 1/e of its value at t_off"),
    ("D_final", "float64", "1", "residual deformation of the shape at t_stop"),
    ("strain_final", "float64", "1", "residual deformation from the rest shape at t_stop"),
    ("theta_final", "float64", "rad", "azimuth of the longest axis at t_stop (NaN if round)"),
    ("aspect_final", "float64", "1", "a_max/a_min at t_stop"),
    ("aspect_max", "float64", "1", "largest a_max/a_min reached"),
    ("n_steps", "int64", "", "accepted steps"),
    ("n_rejected", "int64", "", "rejected steps"),
    ("n_rhs", "int64", "", "right-hand-side evaluations"),
    ("stepper", "string", "", "dop853, dopri5 or rodas4 (integration.method, stiff_below_G)"),
)
#: Summary columns by protocol.
PROTOCOL_SUMMARY_COLUMNS = {"steady": SUMMARY_COLUMNS,
                            "oscillatory": OSCILLATORY_SUMMARY_COLUMNS,
                            "cessation": CESSATION_SUMMARY_COLUMNS}
#: Classification settings and their defaults by protocol (the steady ones:
#: :data:`CLASSIFICATION_DEFAULTS`).
PROTOCOL_CLASSIFICATION_DEFAULTS = {
    "steady": CLASSIFICATION_DEFAULTS,
    "oscillatory": {
        "transient_cycles": 3,  # cycles before the periodicity test
        "max_cycles": 500,  # the integration ends after this many cycles
        "periodic_tol": 1e-5,  # estimated distance from the periodic response
        "max_aspect": 1e4,
        "early_stop": True,
    },
    "cessation": {
        "rest_tol": 1e-4,  # the strain below which the particle has recovered
        "max_aspect": 1e4,
        "early_stop": True,
    },
}


def evaluate_chunk(cases: pd.DataFrame, dim: int, integration: dict, classification: dict,
                   threads: int | None = None) -> pd.DataFrame:
    """Integrate and classify every case of a chunk.

    Parameters
    ----------
    cases : pandas.DataFrame
        One row per case with the columns of :data:`CASE_COLUMNS` (already validated). An
        optional ``protocol`` column (one value for the whole chunk, from
        :data:`STUDY_PROTOCOLS`; steady when absent) selects the flow protocol, whose case
        columns (:data:`PROTOCOL_CASE_COLUMNS`: ``omega`` for oscillatory, ``t_off`` for
        cessation) the table then also has.
    dim : int
        2 or 3 (the whole study has one dimension).
    integration, classification : dict
        Settings with the keys of :data:`INTEGRATION_DEFAULTS` and of the protocol's
        :data:`PROTOCOL_CLASSIFICATION_DEFAULTS` (defaults where missing).
    threads : int, optional
        numba thread count for this call (results do not depend on it).

    Returns
    -------
    pandas.DataFrame
        ``cases`` followed by the protocol's :data:`PROTOCOL_SUMMARY_COLUMNS`, same row order.
    """
    from .codes import PROTOCOL_LABELS, model_code
    from .kernels.drivers.batch import run_batch, settings_vector
    from .kernels.model.params import pack_params
    from .kernels.ode.registry import stepper_codes

    protocol = chunk_protocol(cases)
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
    settings = settings_vector({**INTEGRATION_DEFAULTS,
                                **PROTOCOL_CLASSIFICATION_DEFAULTS[protocol], **integration,
                                **classification}, protocol)
    steppers = stepper_codes(integration.get("method", "auto"), g,
                             stiff_threshold(integration.get("stiff_below_G"), dim))
    protocol_params = {}
    if protocol == "oscillatory":
        protocol_params["omega"] = cases["omega"].to_numpy(np.float64)
    elif protocol == "cessation":
        protocol_params["t_off"] = cases["t_off"].to_numpy(np.float64)
    model = model_code(dim, protocol=PROTOCOL_LABELS.index(protocol))
    floats, ints = run_batch(model, shapes, pack_params(g, l0, **protocol_params), settings,
                             steppers, threads)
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


def summary_frame(cases: pd.DataFrame, floats: np.ndarray, ints: np.ndarray,
                  protocol: str = "steady") -> pd.DataFrame:
    """Attach the kernel's summary arrays to the case table as typed columns."""
    from .kernels.drivers.batch import study_observer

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
    return df
