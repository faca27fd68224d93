"""The studies' observer of an oscillatory flow: the response cycle by cycle, its harmonics.

The far field is ``L0(t) = cos(omega t) L_hat`` (:mod:`..model.protocols.oscillatory`); each
cycle ``[c T, (c + 1) T]``, ``T = 2 pi / omega``, ends on a step (a breakpoint of the protocol).

* Sampling: in every cycle the response is sampled at the :data:`SAMPLES_PER_CYCLE` phases
  ``omega t = 2 pi k / N`` (k = 0 .. N), each from the step's continuous extension (raised to
  the method's full order first, for DOP853) and its right-hand side: the stress polarization
  ``Xi`` (3.18) and the shape. The samples are the dense output itself, so nothing is
  resampled from the steps: over a whole cycle, the discrete Fourier sums of ``N`` equidistant
  samples are the exact Fourier coefficients of a periodic response up to the aliasing of
  harmonics ``N - m`` and higher (the trapezoidal rule on a periodic function), whatever the
  steps were.
* Rheology of a cycle (the particle's contributions per volume fraction, (4.18)): with the
  rate amplitude ``gamma_dot_0 = L_hat_12 + L_hat_21`` (``2 D0_12``, 1 for unit shear) and
  ``Xi_12 = gamma_dot_0 sum_m (a_m cos(m omega t) + b_m sin(m omega t))``, the intrinsic
  complex viscosity ``eta* = eta' - i eta''`` of the first harmonic: ``eta' = a_1`` (in phase
  with the rate ``cos omega t``) and ``eta'' = b_1`` (in phase with the strain
  ``sin(omega t) / omega``); the moduli ``G' = omega eta''`` and ``G'' = omega eta'``; the
  third-harmonic ratio ``I3/I1 = |(a_3, b_3)| / |(a_1, b_1)|``; the mean of N1 and the
  amplitude of its second harmonic; the mean of N2; the range of the deformation
  ``D = (a_max - a_min) / (a_max + a_min)`` (longest and shortest semi-axes; the in-plane D of
  the paper for an initially round particle) and of the long axis's azimuth theta in the
  x1-x2 plane (unwrapped from sample to sample). Extremes are refined by the parabola through
  the extreme sample and its neighbours.
* Periodicity, cycle to cycle: at the end of cycle c the state is compared with the state a
  period before, ``d_c = max_i |y_i((c+1) T) - y_i(c T)| / (1 + |y_i|)``. A transient decaying
  by a factor ``r`` per cycle leaves ``y`` at a distance of about ``d_c r / (1 - r)`` from the
  periodic response; the test takes ``r = d_c / d_(c-1)``, clipped to ``[0, MAX_CONTRACTION]``,
  and calls the response periodic when ``d_c / (1 - r) <= periodic_tol``, for the cycles after
  ``transient_cycles``. Early termination at the end of the first cycle that passes. The steps
  of a cycle start on its first phase, so once the response repeats, so do the steps, and
  ``d_c`` falls to rounding rather than to the tolerance of the integration.

The outputs (:data:`FLOAT_FIELDS`, :data:`INT_FIELDS`) describe the last complete cycle.
Regime: ``periodic``, ``stretching`` (a_max/a_min beyond ``max_aspect``), ``failed`` or
``undetermined``; the forcing's own period is never mistaken for tumbling or trembling, as
nothing here looks for them.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ...codes import (
    REGIME_FAILED,
    REGIME_PERIODIC,
    REGIME_STRETCHING,
    REGIME_UNDETERMINED,
    STATUS_OK,
)
from ..math.linalg import copy_vector
from ..model.layout import WS_AXES, WS_LOG_AXES, WS_STRAIN_RATE
from ..model.observables import polarization_lab
from ..model.params import P_L0, P_OMEGA
from ..model.protocols.oscillatory import period
from ..model.rhs import rhs
from ..ode.dense import dense_eval
from ..ode.registry import extend_dense
from .observer import CONTINUE, STOP

FLOAT_FIELDS = (
    "t_stop", "settling_time", "periodic_error", "eta_prime", "eta_double_prime", "G_prime",
    "G_double_prime", "I3_I1", "N1_mean", "N1_h2", "N2_mean", "D_min", "D_max", "theta_min",
    "theta_max", "aspect_max",
)
INT_FIELDS = ("status", "regime", "early_stop", "n_cycles", "n_steps", "n_rejected", "n_rhs",
              "stepper")
_F = {name: i for i, name in enumerate(FLOAT_FIELDS)}
_I = {name: i for i, name in enumerate(INT_FIELDS)}
F_T_STOP, F_SETTLING, F_ASPECT_MAX = _F["t_stop"], _F["settling_time"], _F["aspect_max"]
I_STATUS, I_REGIME, I_EARLY, I_CYCLES, I_STEPS, I_STEPPER = (
    _I["status"], _I["regime"], _I["early_stop"], _I["n_cycles"], _I["n_steps"], _I["stepper"])

#: The observer's settings vector, in this order.
SETTINGS = ("transient_cycles", "max_cycles", "periodic_tol", "max_aspect", "early_stop")
A_TRANSIENT, A_MAX_CYCLES, A_TOL, A_MAX_ASPECT, A_EARLY_STOP = range(len(SETTINGS))

#: Phases sampled per cycle (the number of terms of the discrete Fourier sums).
SAMPLES_PER_CYCLE = 32
#: The largest contraction per cycle the periodicity test assumes (see the module docstring):
#: a slower one is taken as this, so that the test cannot wait for ever on rounding noise.
MAX_CONTRACTION = 0.99
#: Harmonics kept of Xi_12 (odd) and N1 (even): up to the third.
N_HARMONICS = 4

# Sampled signals.
SIGNALS = ("Xi_12", "N1", "N2", "D", "theta", "ln_aspect")
N_SIG = len(SIGNALS)
X_XI12, X_N1, X_N2, X_D, X_THETA, X_LNASP = range(N_SIG)

# Results of a cycle: the float fields from periodic_error to aspect_max except aspect_max.
R_FIRST = _F["periodic_error"]
N_RESULTS = _F["theta_max"] - R_FIRST + 1

# Scalar state.
S_SAMPLE, S_CYCLES, S_PERIODIC, S_STOP_EARLY, S_STRETCHED, S_SETTLED = range(6)
N_INT_STATE = 6
S_D_PREV, S_SETTLING, S_LNASP_MAX, S_MAX_LN_ASPECT, S_PERIOD, S_THETA_PREV = range(6)
N_FLOAT_STATE = 6

#: Slots of the initial frame and log squared axes in the state (written by the batch driver).
STATE_FRAME = 9
STATE_LOG_AXES = 10


@jit(allocates=True)
def new_state(n):
    """Fresh observer state for an n-dimensional model state (all scratch or set before use)."""
    return (
        np.empty(n), np.empty(n), np.empty(n),  # y_s, f_s, y_cycle
        np.empty((3, 3)), np.empty((3, 3)),  # tau, xi
        np.empty((N_SIG, SAMPLES_PER_CYCLE + 1)),  # samples of the current cycle
        np.empty(SAMPLES_PER_CYCLE), np.empty(SAMPLES_PER_CYCLE),  # cos, sin of the phases
        np.full(N_RESULTS, np.nan),  # results of the last complete cycle
        np.empty((3, 3)), np.empty(3),  # initial frame and log squared axes (unused here)
        np.zeros(N_INT_STATE, dtype=np.int64), np.zeros(N_FLOAT_STATE),
    )


@jit
def _settings(settings):
    """``(transient_cycles, max_cycles, periodic_tol, max_aspect, early_stop)``."""
    return (int(settings[A_TRANSIENT]), int(settings[A_MAX_CYCLES]), settings[A_TOL],
            settings[A_MAX_ASPECT], settings[A_EARLY_STOP] != 0.0)


@jit
def _shape(dim, q, mu):
    """``(D, theta, ln(a_max/a_min))`` of principal axes ``q`` and log squared axes ``mu``.

    theta is the azimuth of the longest axis in the x1-x2 plane, in (-pi, pi].
    """
    hi = 0
    lo = 1
    if dim == 3:
        for i in range(3):
            if mu[i] > mu[hi]:
                hi = i
        lo = hi
        for i in range(3):
            if mu[i] < mu[lo]:
                lo = i
    elif mu[1] > mu[0]:
        hi, lo = 1, 0
    spread = 0.5 * (mu[hi] - mu[lo])  # ln(a_max / a_min)
    return math.tanh(0.5 * spread), math.atan2(q[1, hi], q[0, hi]), spread


@jit
def _record(dim, material, params, k, y_s, ws, state):
    """Write sample k of the current cycle from the state ``y_s`` (its RHS just evaluated)."""
    samples, floats = state[5], state[12]
    tau, xi = state[3], state[4]
    polarization_lab(dim, material, params, ws[WS_AXES], ws[WS_STRAIN_RATE], y_s, tau, xi)
    samples[X_XI12, k] = xi[0, 1]
    samples[X_N1, k] = xi[0, 0] - xi[1, 1]
    samples[X_N2, k] = xi[1, 1] - xi[2, 2] if dim == 3 else math.nan
    d, theta, spread = _shape(dim, ws[WS_AXES], ws[WS_LOG_AXES, 0])
    # The long axis is a line: take the branch of theta nearest the previous sample's.
    previous = floats[S_THETA_PREV]
    if math.isnan(previous):
        previous = 0.0
    theta = previous + ((theta - previous + 0.5 * math.pi) % math.pi) - 0.5 * math.pi
    floats[S_THETA_PREV] = theta
    samples[X_D, k] = d
    samples[X_THETA, k] = theta
    samples[X_LNASP, k] = spread
    floats[S_LNASP_MAX] = max(floats[S_LNASP_MAX], spread)


@jit
def _refined_extreme(x, i, n_last, sign):
    """The extreme ``sign`` (1: max, -1: min) of samples near index i, by a parabola."""
    if i == 0 or i == n_last:
        return x[i]
    curvature = x[i - 1] - 2.0 * x[i] + x[i + 1]
    if curvature == 0.0:
        return x[i]
    p = 0.5 * (x[i - 1] - x[i + 1]) / curvature
    if abs(p) > 0.5 or sign * curvature > 0.0:
        return x[i]
    return x[i] - 0.25 * (x[i - 1] - x[i + 1]) * p


@jit
def _extremes(samples, row):
    """``(min, max)`` of a sampled signal over the cycle (samples 0 .. N), refined."""
    x = samples[row]
    n_last = SAMPLES_PER_CYCLE
    i_min = 0
    i_max = 0
    for i in range(1, n_last + 1):
        if x[i] < x[i_min]:
            i_min = i
        if x[i] > x[i_max]:
            i_max = i
    return _refined_extreme(x, i_min, n_last, -1.0), _refined_extreme(x, i_max, n_last, 1.0)


@jit
def _harmonic(samples, row, m, cos_k, sin_k):
    """``(a_m, b_m)`` of ``x = sum_m a_m cos(m phi) + b_m sin(m phi)`` (``a_0``: the mean)."""
    n = SAMPLES_PER_CYCLE
    a = 0.0
    b = 0.0
    for k in range(n):
        j = (m * k) % n
        a += samples[row, k] * cos_k[j]
        b += samples[row, k] * sin_k[j]
    if m == 0:
        return a / n, 0.0
    return 2.0 * a / n, 2.0 * b / n


@jit
def _close_cycle(dim, params, settings, t_s, y_s, state):
    """End of a cycle at ``t_s`` (state ``y_s``): its results, the periodicity test.

    Returns True when the response passed the test after the transient.
    """
    (_, _, y_cycle, _, _, samples, cos_k, sin_k, results, _, _, ints, floats) = state
    transient, _, tol, _, _ = _settings(settings)
    rate_amplitude = params[P_L0 + 1] + params[P_L0 + 3]  # L_hat_12 + L_hat_21 = 2 D0_12
    a1, b1 = _harmonic(samples, X_XI12, 1, cos_k, sin_k)
    a3, b3 = _harmonic(samples, X_XI12, 3, cos_k, sin_k)
    n1_mean, _ = _harmonic(samples, X_N1, 0, cos_k, sin_k)
    a2, b2 = _harmonic(samples, X_N1, 2, cos_k, sin_k)
    n2_mean, _ = _harmonic(samples, X_N2, 0, cos_k, sin_k)
    scale = 1.0 / rate_amplitude if rate_amplitude != 0.0 else math.nan
    first = math.sqrt(a1 * a1 + b1 * b1)
    # Periodicity: the state against the one a period before.
    d = 0.0
    for i in range(y_s.shape[0]):
        d = max(d, abs(y_s[i] - y_cycle[i]) / (1.0 + abs(y_s[i])))
    d_prev = floats[S_D_PREV]
    error = math.inf
    if ints[S_CYCLES] >= 1:
        r = d / d_prev if d_prev > 0.0 else MAX_CONTRACTION
        r = min(max(r, 0.0), MAX_CONTRACTION)
        error = d / (1.0 - r)
    floats[S_D_PREV] = d
    copy_vector(y_s, y_cycle)
    ints[S_CYCLES] += 1
    results[0] = error
    results[1] = a1 * scale  # eta'
    results[2] = b1 * scale  # eta''
    omega = params[P_OMEGA]
    results[3] = omega * results[2]  # G'
    results[4] = omega * results[1]  # G''
    results[5] = math.sqrt(a3 * a3 + b3 * b3) / first if first > 0.0 else math.nan
    results[6] = n1_mean
    results[7] = math.sqrt(a2 * a2 + b2 * b2)
    results[8] = n2_mean
    d_lo, d_hi = _extremes(samples, X_D)
    results[9] = max(d_lo, 0.0)  # a parabola through the kink where D vanishes undershoots
    results[10] = d_hi
    results[11], results[12] = _extremes(samples, X_THETA)
    # The sample at t_s opens the next cycle.
    for row in range(N_SIG):
        samples[row, 0] = samples[row, SAMPLES_PER_CYCLE]
    periodic = ints[S_CYCLES] > transient and error <= tol
    ints[S_PERIODIC] = 1 if periodic else 0
    if periodic and ints[S_SETTLED] == 0:
        ints[S_SETTLED] = 1
        floats[S_SETTLING] = t_s
    return periodic


@jit
def start(dim, material, protocol, params, ws, settings, t_end, y, f, obs):
    """Begin a case: the first sample at t = 0 (the RHS just evaluated there)."""
    state = obs[0]
    (y_s, _, y_cycle, _, _, _, cos_k, sin_k, results, _, _, ints, floats) = state
    ints.fill(0)
    floats.fill(0.0)
    results.fill(math.nan)
    for k in range(SAMPLES_PER_CYCLE):
        phase = 2.0 * math.pi * k / SAMPLES_PER_CYCLE
        cos_k[k] = math.cos(phase)
        sin_k[k] = math.sin(phase)
    floats[S_PERIOD] = period(params)
    floats[S_THETA_PREV] = math.nan
    floats[S_SETTLING] = math.nan
    floats[S_LNASP_MAX] = 0.0
    floats[S_MAX_LN_ASPECT] = math.log(_settings(settings)[3])
    copy_vector(y, y_cycle)
    copy_vector(y, y_s)
    _record(dim, material, params, 0, y_s, ws, state)
    ints[S_SAMPLE] = 1


@jit
def step(dim, material, protocol, model, stepper, params, ws, sws, settings, t, t_new, h, last,
         y, y_new, f_new, dense, counts, obs):
    """Sample the phases in ``(t, t_new]``; close the cycle that ends at ``t_new``.

    Returns ``STOP`` once the response is periodic (early termination), after ``max_cycles``
    cycles or beyond ``max_aspect``, else ``CONTINUE``.
    """
    state = obs[0]
    y_s, f_s, ints, floats = state[0], state[1], state[11], state[12]
    _, max_cycles, _, _, early = _settings(settings)
    period_t = floats[S_PERIOD]
    dt = period_t / SAMPLES_PER_CYCLE
    refined = False
    action = CONTINUE
    while True:
        c = ints[S_CYCLES]
        k = ints[S_SAMPLE]
        # The end of a cycle is the protocol's breakpoint, computed as the step loop does.
        t_s = (c + 1) * period_t if k == SAMPLES_PER_CYCLE else c * period_t + k * dt
        if t_s > t_new:
            break
        if t_s == t_new:
            copy_vector(y_new, y_s)
        else:
            if not refined:
                refined = extend_dense(stepper, model, params, ws, sws, t, y, y_new, h, dense,
                                       counts)
            dense_eval((t_s - t) / h, h, y, dense, y_s)
        rhs(model, t_s, y_s, f_s, params, ws)
        counts[2] += 1
        _record(dim, material, params, k, y_s, ws, state)
        if k < SAMPLES_PER_CYCLE:
            ints[S_SAMPLE] = k + 1
            continue
        periodic = _close_cycle(dim, params, settings, t_s, y_s, state)
        ints[S_SAMPLE] = 1
        if periodic and early:
            ints[S_STOP_EARLY] = 0 if last else 1
            action = STOP
        elif ints[S_CYCLES] >= max_cycles:
            action = STOP
    if floats[S_LNASP_MAX] > floats[S_MAX_LN_ASPECT]:
        ints[S_STRETCHED] = 1
        action = STOP
    return action


@jit
def finish(dim, material, protocol, stepper, status, t, y, settings, counts, obs):
    """Write the case's row: the last complete cycle's results, the regime."""
    state, fout, iout = obs
    results, ints, floats = state[8], state[11], state[12]
    fout[F_T_STOP] = t
    fout[F_SETTLING] = floats[S_SETTLING]
    for j in range(N_RESULTS):
        fout[R_FIRST + j] = results[j]
    fout[F_ASPECT_MAX] = math.exp(floats[S_LNASP_MAX])
    if status != STATUS_OK:
        regime = REGIME_FAILED
    elif ints[S_STRETCHED] != 0:
        regime = REGIME_STRETCHING
    elif ints[S_PERIODIC] != 0:
        regime = REGIME_PERIODIC
    else:
        regime = REGIME_UNDETERMINED
    iout[I_STATUS] = status
    iout[I_REGIME] = regime
    iout[I_EARLY] = ints[S_STOP_EARLY]
    iout[I_CYCLES] = ints[S_CYCLES]
    for j in range(3):
        iout[I_STEPS + j] = counts[j]  # n_steps, n_rejected, n_rhs
    iout[I_STEPPER] = stepper
