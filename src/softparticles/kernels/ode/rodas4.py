"""Stiff Rosenbrock stepper RODAS4 (order 4(3), 6 stages, stiffly accurate, L-stable).

Method
------
Hairer & Wanner, *Solving ODEs II*, 2nd ed., sec. IV.7 and VI.4; the code ``rodas.f``
(subroutines ``ROSCOR``/``ROCOE`` with ``METH = 1``). For ``y' = f(t, y)`` with
``J = df/dy (t0, y0)``, ``f_t = df/dt (t0, y0)`` and ``E = I / (gamma h) - J``, the stages
(increments ``k_i``, not slopes) are::

    E k_1 = f(t0, y0) + h d_1 f_t
    E k_i = f(t0 + c_i h, y0 + sum_{j<i} a_ij k_j) + sum_{j<i} (c_ij / h) k_j + h d_i f_t,

for i = 2..6, with ``a_6j = a_5j``, ``a_65 = 1``, ``c_5 = c_6 = 1`` and ``d_5 = d_6 = 0``
(``rodas.f``'s ``C2..C4``, ``D1..D4``, here :data:`STAGE_TIME` and :data:`STAGE_RATE`). Stiff
accuracy: ``y0 + sum_j a_5j k_j + k_5`` is the embedded third-order solution (the argument of
stage 6), and ``y1 = that + k_6``, so ``k_6`` is the local error estimate. One LU factorisation
of ``E`` serves all six solves. The ``f_t`` terms are compiled only for a protocol whose rate
varies inside a phase (``flow.protocol_is_time_dependent``); for the others the stages are the
autonomous method's, bit for bit. ``f_t`` comes from one extra right-hand side
(``rhs.rhs_time_derivative``, exact because f is affine in the rate) each time the Jacobian is
formed.

Coefficients: ``ROCOE``, ``METH = 1`` (Hairer & Wanner's RODAS4 set, ``gamma = 0.25``). They
were read from a KPP adaptation of ``rodas.f`` (``SUBROUTINE ROCOE`` of ``ATMRODAS``) and
checked digit for digit against ``Rodas4Tableau`` in OrdinaryDiffEq.jl
(``src/tableaus/rosenbrock_tableaus.jl``, where ``h2j``, ``h3j`` are ``rodas.f``'s ``D2j``,
``D3j``).

Dense output
------------
``rodas.f`` (``CONTRO``) stores ``g2 = sum_{j<=5} D2j k_j`` and ``g3 = sum_{j<=5} D3j k_j``
and evaluates the third-order continuous extension::

    y(t + s h) = (1 - s) y0 + s (y1 + (1 - s) (g2 + s g3)),    0 <= s <= 1.

Expanded in monomials, ``y(t + s h) = y0 + s (y1 - y0 + g2) + s^2 (g3 - g2) - s^3 g3``, so in
the common convention of this package, ``y(t + s h) = y0 + h sum_m dense[m] s^(m+1)``::

    dense[0] = (y1 - y0 + g2) / h,   dense[1] = (g3 - g2) / h,   dense[2] = -g3 / h,
    dense[3:] = 0.

:func:`.dense.dense_eval` and :func:`.dense.dense_rate` evaluate it.

Cost
----
A step costs ``n + 6`` right-hand-side evaluations (``n`` = 6 in 2-D, 12 in 3-D): ``n`` for the
forward-difference Jacobian, 5 for stages 2-6 (stage 1 uses ``f0``, passed in) and 1 for
``f(y1)``, which the caller needs as the next step's ``f0`` (first same as last) and as the
derivative at the new point; one more (``f_t``) for a time-dependent protocol. After a
rejected step the Jacobian (and ``f_t``) at the same ``y0`` can be reused with
:func:`rodas4_step_with_jacobian` (6 evaluations).

All work arrays are passed in (:func:`new_workspace`): a step allocates nothing, and the
stage array is indexed elementwise (no row views).

Notes for the caller
--------------------
* From ``tau = 0`` the stress relaxes onto its slow manifold within a time ~G. A linearly
  implicit step of size h >> G across that layer is inaccurate (the embedded estimate is then
  ~1e5-1e6, so error control rejects it). Fixed large steps from ``tau = 0`` are therefore
  wrong: the isotropic part ``tr tau`` is a neutral mode (driven by, but not feeding back into,
  the rest), and its O(1) error from the first step is never damped.
* The Jacobian's ``tr Psi`` projection (:func:`jacobian_fd`) assumes a traceless ``l0``, as
  the model does.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ...codes import STATUS_NON_FINITE, STATUS_STEP_UNDERFLOW
from ..math.linalg import EPS, lu_factor_small, lu_solve_small
from ..model.flow import protocol_is_time_dependent
from ..model.rhs import rhs, rhs_time_derivative
from ..model.variant import model_dimension
from .control import (
    STEP_ACCEPTED,
    STEP_REJECTED,
    all_finite,
    clip_step,
    error_norm,
    step_underflows,
)

ORDER = 4
INITIAL_STEP_ORDER = 5  # the explicit steppers' heuristic, as it has always been used here
DENSE_ORDER = 3
RHS_PER_DENSE = 0


def rhs_per_step(n: int) -> int:
    """Right-hand sides of an accepted step without a rejection before it (see "Cost").

    For a protocol whose rate varies inside a phase, one more (``f_t``).
    """
    return n + 6


_SQRT_EPS = math.sqrt(EPS)

N_STAGES = 6

# RODAS4 (rodas.f, ROCOE, METH = 1).
GAMMA = 0.25
A21 = 1.544
A31, A32 = 0.9466785280815826, 0.2557011698983284
A41, A42, A43 = 3.314825187068521, 2.896124015972201, 0.9986419139977817
A51, A52, A53, A54 = (
    1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950
)
C21 = -5.6688
C31, C32 = -2.430093356833875, -0.2063599157091915
C41, C42, C43 = -0.1073529058151375, -9.594562251023355, -20.47028614809616
C51, C52, C53, C54 = (
    7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160
)
C61, C62, C63, C64, C65 = (
    8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
    -6.058818238834054,
)
# The same as tables: row i of A holds the a_ij of the state of stage i + 1, row i of C its c_ij
# (stage 6's state is stage 5's plus k_5: a_6j = a_5j, a_65 = 1).
A = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [A21, 0.0, 0.0, 0.0],
    [A31, A32, 0.0, 0.0],
    [A41, A42, A43, 0.0],
    [A51, A52, A53, A54],
])
C = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [C21, 0.0, 0.0, 0.0, 0.0],
    [C31, C32, 0.0, 0.0, 0.0],
    [C41, C42, C43, 0.0, 0.0],
    [C51, C52, C53, C54, 0.0],
    [C61, C62, C63, C64, C65],
])
# Stage times c_i (rodas.f C2, C3, C4; stages 5 and 6 at t + h) and the weights d_i of f_t
# (rodas.f D1..D4; none in stages 5 and 6).
STAGE_TIME = np.array([0.0, 0.386, 0.21, 0.63, 1.0, 1.0])
STAGE_RATE = np.array([0.25, -0.1043, 0.1035, -0.03620000000000023, 0.0, 0.0])
# Dense output (rodas.f D21..D25, D31..D35).
D21, D22, D23, D24, D25 = (
    10.12623508344586, -7.487995877610167, -34.80091861555747, -7.992771707568823,
    1.025137723295662,
)
D31, D32, D33, D34, D35 = (
    -0.6762803392801253, 6.087714651680015, 16.43084320892478, 24.76722511418386,
    -6.594389125716872,
)

# Step-size control (rodas.f defaults): 0.2 <= h_new / h <= 6, safety factor 0.9.
SAFETY = 0.9
FAC_MIN = 0.2
FAC_MAX = 6.0
ERR_ACC_FLOOR = 1e-2  # rodas.f: ERRACC = MAX(1.0D-2, ERR)


@jit(allocates=True)
def new_workspace(n):
    """The stepper's workspace for an n-dimensional state.

    Returns
    -------
    tuple
        ``(jac, lu, pivots, k, y_stage, f_stage, work, control, f_t)``: ``jac``, ``lu``
        float64[n, n]; ``pivots`` int64[n]; ``k`` float64[6, n] (stage increments);
        ``y_stage``, ``f_stage``, ``work`` float64[n]; ``control`` float64[5], the controller's
        ``(h_acc, err_acc, rejected_last)`` for :func:`rodas_next_step` (``h_acc`` = 0: no
        accepted step yet), then ``non_finite_last`` and ``jacobian_current`` (1 while ``jac``
        holds the Jacobian at the current state, i.e. after a rejection); ``f_t`` float64[n],
        ``df/dt`` at the step's start (time-dependent protocols). After a step, ``jac`` holds
        the Jacobian at the step's start.
    """
    return (
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros(n, dtype=np.int64),
        np.zeros((N_STAGES, n)),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
        np.zeros(5),
        np.zeros(n),
    )


@jit(inline="always")
def jacobian_fd(model, params, ws, t, y, f0, jac, y_tmp, f_tmp):
    """Forward-difference Jacobian ``jac[i, j] = d f_i / d y_j`` at y.

    Column j perturbs ``y_j`` by ``delta_j = sqrt(eps) * max(|y_j|, 1)``. Forward differences
    err by ``~ delta |f''| / 2`` (truncation) plus ``~ eps |f| / delta`` (rounding), minimal at
    ``delta ~ sqrt(eps |f| / |f''|)``. Every state component is dimensionless and O(1) in this
    model (logs of squared semi-axes; stresses in units of viscosity x rate, O(1) also at small
    G since ``P tau ~ D0`` then), so ``|f| / |f''| ~ max(|y_j|, 1)^2`` and the columns are
    accurate to ``~ sqrt(eps) ~ 1e-8`` relative. A smaller floor (e.g. 1e-3 for the stress,
    which starts at 0) would let rounding dominate (``eps / delta ~ 1e-5``). The Jacobian's
    accuracy matters: RODAS4 is not a W-method, so an error E in J adds a local error
    ``O(h^2 E f)``. The increment is rounded to one representable in ``y_j + delta``.

    The rows of the ``Psi`` diagonal (the first ``dim`` components) are then projected onto
    zero column sums, which the exact Jacobian has because ``tr Psi`` is conserved (see the
    comment in the code); this keeps a step conserving ``log det A`` to rounding.

    Parameters
    ----------
    model, params, ws
        Model variant, parameters and workspace (:func:`..model.rhs.rhs`).
    t : float
        Time (the Jacobian is taken in y at fixed t).
    y, f0 : float64[n]
        State and ``f(t, y)``.
    jac : float64[n, n]
        Output.
    y_tmp, f_tmp : float64[n]
        Scratch.

    Returns
    -------
    int
        Right-hand-side evaluations used (n).
    """
    n = y.shape[0]
    dim = model_dimension(model)
    for i in range(n):
        y_tmp[i] = y[i]
    for j in range(n):
        y_j = y[j]
        y_tmp[j] = y_j + _SQRT_EPS * max(abs(y_j), 1.0)
        delta = y_tmp[j] - y_j
        rhs(model, t, y_tmp, f_tmp, params, ws)
        inv_delta = 1.0 / delta
        for i in range(n):
            jac[i, j] = (f_tmp[i] - f0[i]) * inv_delta
        y_tmp[j] = y_j
    # tr Psi (the first `dim` components) has d/dt tr Psi = 2 tr D = 0 for every state (l0 is
    # traceless), so the exact Jacobian has zero column sums over those rows, and then a
    # Rosenbrock step conserves tr Psi = log det A to rounding. The forward differences break
    # this by rounding noise ~ eps |f| / delta ~ 1e-8 |f|, measured as a drift of log det A of
    # ~1e-9 per step at G = 1e-3, h = 0.5 in 3-D. Projecting the noise out restores it.
    for j in range(n):
        col_sum = 0.0
        for i in range(dim):
            col_sum += jac[i, j]
        col_mean = col_sum / dim
        for i in range(dim):
            jac[i, j] -= col_mean
    return n


@jit(inline="always")
def _solve_stage(row, inv_h, lu, pivots, f_stage, k, work):
    """``k[row] = E^-1 (f_stage + sum_j (c_row,j / h) k_j)`` from the factors of E (in ``work``)."""
    n = work.shape[0]
    for i in range(n):
        acc = C[row, 0] * k[0, i]
        for j in range(1, row):
            acc += C[row, j] * k[j, i]
        work[i] = f_stage[i] + inv_h * acc
    lu_solve_small(lu, pivots, work)
    for i in range(n):
        k[row, i] = work[i]


@jit(inline="always")
def rodas4_step_with_jacobian(model, params, ws, t, y, f0, h, rtol, atol, rws,
                              y_new, f_new, dense):
    """One RODAS4 step using the Jacobian already stored in ``rws[0]`` (and ``f_t`` in ``rws[8]``).

    Same as :func:`rodas4_step` without recomputing the Jacobian: after a rejected step from
    the same y, call this with the smaller h (the Jacobian of the rejected attempt is still in
    the workspace). Costs 6 right-hand-side evaluations (0 if the matrix is singular).

    Returns
    -------
    err : float
        Scaled RMS error estimate, ``inf`` on a singular matrix or a non-finite result.
    n_rhs : int
        Right-hand-side evaluations done.
    """
    jac, lu, pivots, k, y_stage, f_stage, work = (rws[0], rws[1], rws[2], rws[3], rws[4], rws[5],
                                                  rws[6])
    f_t = rws[8]
    time_dependent = protocol_is_time_dependent(model)
    n = y.shape[0]
    inv_gamma_h = 1.0 / (GAMMA * h)
    for i in range(n):
        for j in range(n):
            lu[i, j] = -jac[i, j]
        lu[i, i] += inv_gamma_h
    if lu_factor_small(lu, pivots) != 0:
        return math.inf, 0
    inv_h = 1.0 / h

    # Stage 1: E k1 = f(y0) (+ h d_1 f_t).
    for i in range(n):
        work[i] = f0[i]
    if time_dependent:
        for i in range(n):
            work[i] += h * STAGE_RATE[0] * f_t[i]
    lu_solve_small(lu, pivots, work)
    for i in range(n):
        k[0, i] = work[i]

    # Stages 2-5: E k_i = f(t + c_i h, y0 + sum_j a_ij k_j) + sum_j (c_ij / h) k_j
    # (+ h d_i f_t).
    for row in range(1, 5):
        for i in range(n):
            acc = y[i]
            for j in range(row):
                acc += A[row, j] * k[j, i]
            y_stage[i] = acc
        rhs(model, t + STAGE_TIME[row] * h, y_stage, f_stage, params, ws)
        if time_dependent:
            for i in range(n):
                f_stage[i] += h * STAGE_RATE[row] * f_t[i]
        _solve_stage(row, inv_h, lu, pivots, f_stage, k, work)

    # Stage 6 at the embedded (third-order) solution y_stage + k5.
    for i in range(n):
        y_stage[i] += k[4, i]
    rhs(model, t + h, y_stage, f_stage, params, ws)
    _solve_stage(5, inv_h, lu, pivots, f_stage, k, work)
    for i in range(n):
        y_new[i] = y_stage[i] + work[i]

    # work = k6 = y_new - embedded solution: the error estimate.
    err = error_norm(y, y_new, work, rtol, atol)

    for i in range(n):
        g2 = D21 * k[0, i] + D22 * k[1, i] + D23 * k[2, i] + D24 * k[3, i] + D25 * k[4, i]
        g3 = D31 * k[0, i] + D32 * k[1, i] + D33 * k[2, i] + D34 * k[3, i] + D35 * k[4, i]
        dense[0, i] = (y_new[i] - y[i] + g2) * inv_h
        dense[1, i] = (g3 - g2) * inv_h
        dense[2, i] = -g3 * inv_h
        for m in range(3, dense.shape[0]):
            dense[m, i] = 0.0

    rhs(model, t + h, y_new, f_new, params, ws)
    # A finite y_new with a huge scale can still give a finite err: check the state itself.
    if not math.isfinite(err) or not all_finite(y_new) or not all_finite(f_new):
        err = math.inf
    return err, 6


@jit
def rodas4_step(model, params, ws, t, y, f0, h, rtol, atol, rws, y_new, f_new,
                dense):
    """One RODAS4 step of size h from y; returns the scaled error norm and the RHS count.

    Parameters
    ----------
    model, params, ws
        Model variant, parameters and workspace (:func:`..model.rhs.rhs`).
    t : float
        Time at the start of the step (the stages are taken at ``t + c_i h``).
    y : float64[n]
        State at the start of the step (n = 6 in 2-D, 12 in 3-D).
    f0 : float64[n]
        ``f(y)`` (the previous step's ``f_new``).
    h : float
        Step size (> 0).
    rtol, atol : float
        Tolerances of the error norm ``atol + rtol * max(|y|, |y_new|)`` (as DOPRI5's).
    rws : tuple
        :func:`new_workspace` (n); on return ``rws[0]`` holds ``f'(y)`` (and ``rws[8]``
        ``df/dt`` for a time-dependent protocol).
    y_new, f_new : float64[n]
        Output: the fourth-order solution and ``f(y_new)``.
    dense : float64[N_DENSE, n]
        Output: dense-output coefficients, ``y(t + s h) = y + h sum_m dense[m] s^(m+1)``.

    Returns
    -------
    err : float
        Scaled RMS norm of the embedded error estimate ``k_6``; accept the step if
        ``err <= 1``. ``inf`` when ``I / (gamma h) - J`` is singular or a stage, ``y_new`` or
        ``f_new`` is non-finite (outputs are then meaningless); never raises.
    n_rhs : int
        Right-hand-side evaluations done: ``n + 6`` (``n`` if the matrix is singular), one
        more for a time-dependent protocol.
    """
    jac = rws[0]
    y_tmp = rws[4]
    f_tmp = rws[5]
    n_jac = jacobian_fd(model, params, ws, t, y, f0, jac, y_tmp, f_tmp)
    if protocol_is_time_dependent(model):
        rhs_time_derivative(model, t, y, f0, rws[8], params, ws)
        n_jac += 1
    err, n_stage = rodas4_step_with_jacobian(model, params, ws, t, y, f0, h, rtol,
                                             atol, rws, y_new, f_new, dense)
    return err, n_jac + n_stage


@jit
def rodas_next_step(h, err, control):
    """Step-size proposal after a RODAS4 step of size h with error norm err.

    Hairer's ``rodas.f`` controller: the standard proposal for an order-4 error estimate,
    ``h_new = h * clamp(0.9 err^(-1/4), 0.2, 6)``; after an accepted step (err <= 1) also
    Gustafsson's predictive proposal (Hairer & Wanner II, sec. IV.8, eq. 8.21)
    ``h (h / h_acc) 0.9 (err_acc / err^2)^(1/4)`` (same clamp), using the smaller of the two;
    no growth right after a rejection. A non-finite err (singular matrix, non-finite stage)
    gives ``0.2 h``.

    Parameters
    ----------
    h : float
        Size of the step just attempted.
    err : float
        Its error norm (:func:`rodas4_step`).
    control : float64[3]
        ``(h_acc, err_acc, rejected_last)`` of :func:`new_workspace`'s ``control``, updated: the
        last accepted step and its error (floored at 1e-2), and whether the last attempt was
        rejected.

    Returns
    -------
    float
        Proposed size of the next attempt (the caller still caps it by h_max / t_end).
    """
    if not math.isfinite(err):
        control[2] = 1.0
        return h * FAC_MIN
    e = max(err, 1e-10)  # err = 0: just take the largest growth
    fac = min(FAC_MAX, max(FAC_MIN, SAFETY * e ** -0.25))
    if err <= 1.0:
        if control[0] > 0.0:
            fac_pred = (h / control[0]) * SAFETY * (control[1] / (e * e)) ** 0.25
            fac = min(fac, min(FAC_MAX, max(FAC_MIN, fac_pred)))
        if control[2] != 0.0:
            fac = min(fac, 1.0)
        control[0] = h
        control[1] = max(err, ERR_ACC_FLOOR)
        control[2] = 0.0
    else:
        control[2] = 1.0
    return h * fac


@jit(inline="always")
def attempt(model, params, ws, sws, t, y, f, y_new, f_new, dense, t_end, h, h_max, h_fixed,
            rtol, atol, counts):
    """Try one RODAS4 step of proposed size h from (t, y), with step-size control.

    Arguments and results as :func:`.dopri5.attempt`. After a rejection the retry from the
    same state reuses the Jacobian and ``f_t`` (6 instead of n + 6 RHS evaluations, or n + 7
    for a time-dependent protocol).
    """
    control = sws[7]
    h, last = clip_step(t, t_end, h, h_max)
    if step_underflows(t, h):
        return (STATUS_NON_FINITE if control[3] != 0.0 else STATUS_STEP_UNDERFLOW), h, h, last
    if control[4] == 0.0:
        counts[2] += jacobian_fd(model, params, ws, t, y, f, sws[0], sws[4], sws[5])
        if protocol_is_time_dependent(model):
            rhs_time_derivative(model, t, y, f, sws[8], params, ws)
            counts[2] += 1
    err, n_rhs = rodas4_step_with_jacobian(model, params, ws, t, y, f, h, rtol, atol, sws, y_new,
                                           f_new, dense)
    counts[2] += n_rhs
    finite = all_finite(y_new)
    if h_fixed > 0.0:
        control[4] = 0.0
        if not finite or n_rhs == 0:  # n_rhs = 0: a singular matrix left y_new unset
            return STATUS_NON_FINITE, h, h, last
        counts[0] += 1
        return STEP_ACCEPTED, h, h_fixed, last
    h_next = rodas_next_step(h, err, control)
    if not err <= 1.0:
        counts[1] += 1
        # No evaluations after the Jacobian: I/(gamma h) - J was singular or non-finite (the
        # Jacobian of a non-finite state). If the step collapses after that, that is the cause;
        # an overflowing error norm alone is merely a rejection.
        control[3] = 0.0 if finite and n_rhs > 0 else 1.0
        control[4] = 1.0  # same y next attempt: keep the Jacobian
        return STEP_REJECTED, h, h_next, last
    counts[0] += 1
    control[3] = 0.0
    control[4] = 0.0
    return STEP_ACCEPTED, h, h_next, last


@jit(inline="always")
def extend_dense(model, params, ws, sws, t, y, y_new, h, dense, counts):
    """Nothing to do: every accepted step already fills its third-order extension."""
    return False
