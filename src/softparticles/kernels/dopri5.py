"""Explicit adaptive Dormand-Prince 5(4) stepper, inlined with the particle right-hand side.

Coefficients: Dormand & Prince (1980); the error estimate, the PI step controller, the initial
step heuristic and the fourth-order continuous extension follow Hairer, Norsett & Wanner,
*Solving ODEs I*, sec. II.4-II.6 (``DOPRI5``); the dense-output polynomial is the one of
Shampine (1986) used by scipy's ``RK45``. First-same-as-last: the seventh stage of an accepted
step is the first of the next, so a step costs six right-hand-side evaluations.

All work arrays are passed in: a step allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from .model import rhs

STATUS_SUCCESS = 0
STATUS_MAX_STEPS = 1
STATUS_STEP_UNDERFLOW = 2
STATUS_NON_FINITE = 3
STATUS_NAMES = ("success", "max_steps", "step_underflow", "non_finite")
# Steppers the drivers (batch, trajectory) can run: this module's explicit Dormand-Prince 5(4),
# the linearly implicit RODAS4 of .rosenbrock (for the stiff stress relaxation at small G), or
# the explicit Dormand-Prince 8(5,3) of .dop853.
STEPPER_DOPRI5 = 0
STEPPER_RODAS4 = 1
STEPPER_DOP853 = 2
# Outcomes of attempt_step besides the failure statuses above.
STEP_ACCEPTED = -1
STEP_REJECTED = -2

_EPS = 2.220446049250313e-16

N_STAGES = 7

# Butcher tableau.
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = (
    9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
)
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# Fifth- minus fourth-order weights (error estimate).
E1, E3, E4, E5, E6, E7 = (
    -71.0 / 57600.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0, -22.0 / 525.0, 1.0 / 40.0
)

# Dense output: y(t + s h) = y + h sum_i K_i (P_i1 s + P_i2 s^2 + P_i3 s^3 + P_i4 s^4).
DENSE_P = np.array([
    [1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0,
     -12715105075.0 / 11282082432.0],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0,
     87487479700.0 / 32700410799.0],
    [0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0,
     -10690763975.0 / 1880347072.0],
    [0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0,
     701980252875.0 / 199316789632.0],
    [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0, -1453857185.0 / 822651844.0],
    [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0],
])

# PI step-size control (Hairer's DOPRI5 defaults).
SAFETY = 0.9
FAC_MIN = 0.2
FAC_MAX = 10.0
BETA = 0.04
EXPO1 = 0.2 - 0.75 * BETA
ERR_OLD_FLOOR = 1e-4


@jit
def error_norm(y, y_new, err, rtol, atol):
    """RMS norm of ``err`` scaled by ``atol + rtol * max(|y|, |y_new|)``."""
    n = y.shape[0]
    acc = 0.0
    for i in range(n):
        sc = atol + rtol * max(abs(y[i]), abs(y_new[i]))
        r = err[i] / sc
        acc += r * r
    return math.sqrt(acc / n)


@jit(inline="always")
def store_row(v, m, row):
    """``m[row, :] = v`` without creating a view."""
    for i in range(v.shape[0]):
        m[row, i] = v[i]


@jit(inline="always")
def dopri5_step(dim, l0, two_over_g, pr_method, ws, y, h, k, y_new, y_tmp, f_stage, rtol,
                atol):
    """One Dormand-Prince step of size h from y; returns the scaled error norm.

    Parameters
    ----------
    dim, l0, two_over_g, pr_method, ws
        Model arguments, passed on to :func:`softparticles.kernels.model.rhs`.
    y : float64[n]
        State at the start of the step.
    h : float
        Step size.
    k : float64[7, n]
        Stage derivatives; ``k[0]`` must hold f(y) on entry. On return ``k[6]`` is f(y_new).
    y_new, y_tmp : float64[n]
        Output state and scratch (``y_tmp`` is left holding the error estimate).
    f_stage : float64[n]
        Each stage's derivative is evaluated here and copied into its row of ``k`` (chosen
        when the kernels were reference counted and a row view ``k[i]`` cost an
        incref/decref pair per stage; not re-measured since). On return it holds f(y_new).
    rtol, atol : float
        Tolerances of the error norm.
    """
    n = y.shape[0]
    for i in range(n):
        y_tmp[i] = y[i] + h * A21 * k[0, i]
    rhs(dim, y_tmp, f_stage, l0, two_over_g, pr_method, ws)
    store_row(f_stage, k, 1)
    for i in range(n):
        y_tmp[i] = y[i] + h * (A31 * k[0, i] + A32 * k[1, i])
    rhs(dim, y_tmp, f_stage, l0, two_over_g, pr_method, ws)
    store_row(f_stage, k, 2)
    for i in range(n):
        y_tmp[i] = y[i] + h * (A41 * k[0, i] + A42 * k[1, i] + A43 * k[2, i])
    rhs(dim, y_tmp, f_stage, l0, two_over_g, pr_method, ws)
    store_row(f_stage, k, 3)
    for i in range(n):
        y_tmp[i] = y[i] + h * (A51 * k[0, i] + A52 * k[1, i] + A53 * k[2, i] + A54 * k[3, i])
    rhs(dim, y_tmp, f_stage, l0, two_over_g, pr_method, ws)
    store_row(f_stage, k, 4)
    for i in range(n):
        y_tmp[i] = y[i] + h * (
            A61 * k[0, i] + A62 * k[1, i] + A63 * k[2, i] + A64 * k[3, i] + A65 * k[4, i]
        )
    rhs(dim, y_tmp, f_stage, l0, two_over_g, pr_method, ws)
    store_row(f_stage, k, 5)
    for i in range(n):
        y_new[i] = y[i] + h * (
            B1 * k[0, i] + B3 * k[2, i] + B4 * k[3, i] + B5 * k[4, i] + B6 * k[5, i]
        )
    rhs(dim, y_new, f_stage, l0, two_over_g, pr_method, ws)
    store_row(f_stage, k, 6)
    for i in range(n):
        y_tmp[i] = h * (
            E1 * k[0, i] + E3 * k[2, i] + E4 * k[3, i] + E5 * k[4, i] + E6 * k[5, i]
            + E7 * k[6, i]
        )
    return error_norm(y, y_new, y_tmp, rtol, atol)


@jit
def dopri5_dense(k, dense):
    """Continuous-extension coefficients (:mod:`.dense` form) from an accepted step's stages.

    ``dense[m] = sum_j P[j, m] k[j]`` with Shampine's ``P`` (:data:`DENSE_P`);
    float64[N_DENSE, n], rows from 4 on zero.
    """
    n = k.shape[1]
    for m in range(4):
        for i in range(n):
            acc = 0.0
            for j in range(N_STAGES):
                acc += DENSE_P[j, m] * k[j, i]
            dense[m, i] = acc
    for m in range(4, dense.shape[0]):
        for i in range(n):
            dense[m, i] = 0.0


@jit
def all_finite(y):
    """True when every entry of y is finite."""
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return False
    return True


@jit
def initial_step(dim, l0, two_over_g, pr_method, ws, y, f0, span, rtol, atol, y_tmp, f1,
                 order=5):
    """Initial step size by Hairer's heuristic (Solving ODEs I, II.4) for a method of ``order``."""
    n = y.shape[0]
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + rtol * abs(y[i])
        d0 += (y[i] / sc) ** 2
        d1 += (f0[i] / sc) ** 2
    d0 = math.sqrt(d0 / n)
    d1 = math.sqrt(d1 / n)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    h0 = min(h0, span)
    for i in range(n):
        y_tmp[i] = y[i] + h0 * f0[i]
    rhs(dim, y_tmp, f1, l0, two_over_g, pr_method, ws)
    d2 = 0.0
    for i in range(n):
        sc = atol + rtol * abs(y[i])
        d2 += ((f1[i] - f0[i]) / sc) ** 2
    d2 = math.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / order)
    h = min(100.0 * h0, h1, span)
    if not h > 0.0:  # overflowing norms (absurd tolerances) give NaN: fall back
        h = 1e-6 * span
    return h


@jit
def next_step_size(h, err, err_old, rejected_last, expo1=EXPO1, beta=BETA, safety=SAFETY,
                   fac_min=FAC_MIN, fac_max=FAC_MAX):
    """PI controller: the size of the next step after an accepted one (err <= 1).

    Hairer's form, ``h / clip(err^expo1 / err_old^beta / safety, 1/fac_max, 1/fac_min)``; the
    defaults are DOPRI5's, :mod:`.dop853` passes its own.
    """
    fac11 = err ** expo1
    fac = fac11 / err_old ** beta
    fac = min(1.0 / fac_min, max(1.0 / fac_max, fac / safety))
    h_new = h / fac
    if rejected_last:
        h_new = min(h_new, h)
    return h_new


@jit
def retry_step_size(h, err, expo1=EXPO1, safety=SAFETY, fac_min=FAC_MIN):
    """Smaller step after a rejected one (err > 1), or after a non-finite stage (err = inf)."""
    if not math.isfinite(err):
        return h * fac_min
    return h / min(1.0 / fac_min, err ** expo1 / safety)


@jit
def clip_step(t, t_end, h, h_max):
    """Cap a proposed step by ``h_max`` and stretch it onto ``t_end`` when within rounding.

    Returns ``(h, last)``; ``last`` is True when the step ends exactly at ``t_end``.
    """
    h = min(h, h_max)
    if t + h >= t_end - 64.0 * _EPS * max(abs(t_end), 1.0):
        return t_end - t, True
    return h, False


@jit
def step_underflows(t, h):
    """True when ``t + h`` cannot be told from ``t`` (or h is NaN): the step size collapsed."""
    return not h > 16.0 * _EPS * max(abs(t), 1.0)


@jit(inline="always")
def attempt_step(dim, l0, two_over_g, pr_method, ws, y, k, y_new, y_tmp, f_stage, dense, t,
                 t_end, h, h_max, h_fixed, rtol, atol, control, counts):
    """Try one step of proposed size h from (t, y), with step-size control.

    Parameters
    ----------
    dim, l0, two_over_g, pr_method, ws
        Model arguments.
    y, k, y_new, y_tmp, f_stage
        As in :func:`dopri5_step` (``k[0]`` = f(y) on entry).
    dense : float64[N_DENSE, n]
        Filled with the accepted step's continuous extension (:func:`dopri5_dense`), as the
        RODAS4 step fills its own: the drivers treat both steppers alike.
    t, t_end : float
        Current and final time; a step that would end within rounding of ``t_end`` is
        stretched to land on it.
    h, h_max : float
        Proposed and largest step.
    h_fixed : float
        If positive, fixed steps of this size without error control.
    rtol, atol : float
    control : float64[3]
        ``(err_old, rejected_last, non_finite_last)`` of the PI controller, updated.
    counts : int64[3]
        ``(accepted, rejected, RHS evaluations)``, updated.

    Returns
    -------
    code : int
        ``STEP_ACCEPTED``, ``STEP_REJECTED``, or a failure ``STATUS_*``.
    h_used, h_next : float
        The size of this step and the proposal for the next attempt.
    last : bool
        The step ends at ``t_end``.
    """
    h, last = clip_step(t, t_end, h, h_max)
    if step_underflows(t, h):
        return (STATUS_NON_FINITE if control[2] != 0.0 else STATUS_STEP_UNDERFLOW), h, h, last
    err = dopri5_step(dim, l0, two_over_g, pr_method, ws, y, h, k, y_new, y_tmp, f_stage, rtol,
                      atol)
    counts[2] += 6
    # A non-finite state is a failure; an overflowing error norm is merely a rejection.
    finite = all_finite(y_new)
    if h_fixed > 0.0:
        if not finite:
            return STATUS_NON_FINITE, h, h, last
        counts[0] += 1
        dopri5_dense(k, dense)
        return STEP_ACCEPTED, h, h_fixed, last
    if not finite or not err <= 1.0:
        counts[1] += 1
        control[1] = 1.0
        control[2] = 0.0 if finite else 1.0
        return STEP_REJECTED, h, retry_step_size(h, err), last
    counts[0] += 1
    h_next = next_step_size(h, err, control[0], control[1] != 0.0)
    control[0] = max(err, ERR_OLD_FLOOR)
    control[1] = 0.0
    control[2] = 0.0
    dopri5_dense(k, dense)
    return STEP_ACCEPTED, h, h_next, last


@jit(allocates=True)
def new_controller():
    """Fresh ``(control, counts)`` arrays for :func:`attempt_step`."""
    control = np.zeros(3)
    control[0] = ERR_OLD_FLOOR
    return control, np.zeros(3, dtype=np.int64)
