"""Explicit adaptive Dormand-Prince 5(4) stepper.

Coefficients: Dormand & Prince (1980); the error estimate, the PI step controller, the initial
step heuristic and the fourth-order continuous extension follow Hairer, Norsett & Wanner,
*Solving ODEs I*, sec. II.4-II.6 (``DOPRI5``); the dense-output polynomial is the one of
Shampine (1986) used by scipy's ``RK45``. First-same-as-last: the seventh stage of an accepted
step is the first of the next, so a step costs six right-hand-side evaluations.

The stepper interface (:mod:`.registry`): :func:`new_workspace`, :func:`attempt`,
:func:`extend_dense` and the constants ``ORDER``, ``INITIAL_STEP_ORDER``, ``RHS_PER_STEP``,
``DENSE_ORDER``, ``RHS_PER_DENSE``. All work arrays are passed in: a step allocates nothing.
"""

from __future__ import annotations

import numpy as np

from ..._jit import jit
from ...codes import STATUS_NON_FINITE, STATUS_STEP_UNDERFLOW
from ..model.rhs import rhs
from .control import (
    STEP_ACCEPTED,
    STEP_REJECTED,
    all_finite,
    clip_step,
    error_norm,
    next_step_size,
    retry_step_size,
    step_underflows,
    store_row,
)

ORDER = 5
INITIAL_STEP_ORDER = 5
RHS_PER_STEP = 6  # first same as last


def rhs_per_step(n: int) -> int:
    """Right-hand sides of an accepted step (any state size: first same as last)."""
    return RHS_PER_STEP

DENSE_ORDER = 4  # the continuous extension every accepted step fills
RHS_PER_DENSE = 0  # extend_dense has nothing to add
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


@jit(inline="always")
def dopri5_step(model, params, ws, t, y, h, k, y_new, y_tmp, f_stage, rtol, atol):
    """One Dormand-Prince step of size h from (t, y); returns the scaled error norm.

    Parameters
    ----------
    model, params, ws
        Model variant, parameters and workspace, passed on to :func:`..model.rhs.rhs`.
    t : float
        Time at the start of the step.
    y : float64[n]
        State at the start of the step.
    h : float
        Step size.
    k : float64[7, n]
        Stage derivatives; ``k[0]`` must hold f(y) on entry. On return ``k[6]`` is f(y_new).
    y_new, y_tmp : float64[n]
        Output state and scratch (``y_tmp`` is left holding the error estimate).
    f_stage : float64[n]
        Each stage's derivative is evaluated here and copied into its row of ``k``. On return
        it holds f(y_new).
    rtol, atol : float
        Tolerances of the error norm.
    """
    n = y.shape[0]
    for i in range(n):
        y_tmp[i] = y[i] + h * A21 * k[0, i]
    rhs(model, t + C2 * h, y_tmp, f_stage, params, ws)
    store_row(f_stage, k, 1)
    for i in range(n):
        y_tmp[i] = y[i] + h * (A31 * k[0, i] + A32 * k[1, i])
    rhs(model, t + C3 * h, y_tmp, f_stage, params, ws)
    store_row(f_stage, k, 2)
    for i in range(n):
        y_tmp[i] = y[i] + h * (A41 * k[0, i] + A42 * k[1, i] + A43 * k[2, i])
    rhs(model, t + C4 * h, y_tmp, f_stage, params, ws)
    store_row(f_stage, k, 3)
    for i in range(n):
        y_tmp[i] = y[i] + h * (A51 * k[0, i] + A52 * k[1, i] + A53 * k[2, i] + A54 * k[3, i])
    rhs(model, t + C5 * h, y_tmp, f_stage, params, ws)
    store_row(f_stage, k, 4)
    for i in range(n):
        y_tmp[i] = y[i] + h * (
            A61 * k[0, i] + A62 * k[1, i] + A63 * k[2, i] + A64 * k[3, i] + A65 * k[4, i]
        )
    rhs(model, t + h, y_tmp, f_stage, params, ws)
    store_row(f_stage, k, 5)
    for i in range(n):
        y_new[i] = y[i] + h * (
            B1 * k[0, i] + B3 * k[2, i] + B4 * k[3, i] + B5 * k[4, i] + B6 * k[5, i]
        )
    rhs(model, t + h, y_new, f_stage, params, ws)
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


@jit(allocates=True)
def new_workspace(n):
    """The stepper's workspace for an n-dimensional state: ``(k, y_tmp, control)``.

    ``k`` float64[7, n] holds the stages, ``y_tmp`` float64[n] is scratch, ``control``
    float64[3] the PI controller's ``(err_old, rejected_last, non_finite_last)``.
    """
    control = np.zeros(3)
    control[0] = ERR_OLD_FLOOR
    return np.empty((N_STAGES, n)), np.empty(n), control


@jit(inline="always")
def attempt(model, params, ws, sws, t, y, f, y_new, f_new, dense, t_end, h, h_max, h_fixed,
            rtol, atol, counts):
    """Try one step of proposed size h from (t, y), with step-size control.

    Parameters
    ----------
    model, params, ws
        Model variant, parameters and workspace (:func:`..model.rhs.rhs`).
    sws : tuple
        This stepper's workspace (:func:`new_workspace`), updated.
    t : float
        Current time.
    y, f : float64[n]
        State and ``f(t, y)``.
    y_new, f_new : float64[n]
        Output: the state at the end of the step and its derivative (first same as last).
    dense : float64[N_DENSE, n]
        Output: the accepted step's continuous extension (:mod:`.dense`).
    t_end : float
        Final time; a step that would end within rounding of it is stretched to land on it.
    h, h_max : float
        Proposed and largest step.
    h_fixed : float
        If positive, fixed steps of this size without error control.
    rtol, atol : float
    counts : int64[3]
        ``(accepted, rejected, RHS evaluations)``, updated.

    Returns
    -------
    code : int
        ``STEP_ACCEPTED``, ``STEP_REJECTED``, or a failure ``codes.STATUS_*``.
    h_used, h_next : float
        The size of this step and the proposal for the next attempt.
    last : bool
        The step ends at ``t_end``.
    """
    k, y_tmp, control = sws
    h, last = clip_step(t, t_end, h, h_max)
    if step_underflows(t, h):
        return (STATUS_NON_FINITE if control[2] != 0.0 else STATUS_STEP_UNDERFLOW), h, h, last
    store_row(f, k, 0)
    err = dopri5_step(model, params, ws, t, y, h, k, y_new, y_tmp, f_new, rtol, atol)
    counts[2] += RHS_PER_STEP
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
        return STEP_REJECTED, h, retry_step_size(h, err, EXPO1, SAFETY, FAC_MIN), last
    counts[0] += 1
    h_next = next_step_size(h, err, control[0], control[1] != 0.0, EXPO1, BETA, SAFETY, FAC_MIN,
                            FAC_MAX)
    control[0] = max(err, ERR_OLD_FLOOR)
    control[1] = 0.0
    control[2] = 0.0
    dopri5_dense(k, dense)
    return STEP_ACCEPTED, h, h_next, last


@jit(inline="always")
def extend_dense(model, params, ws, sws, t, y, y_new, h, dense, counts):
    """Nothing to do: every accepted step already fills its fourth-order extension."""
    return False
