"""The studies' observer of a cessation: how the particle recovers once the flow stops.

The far field is on until ``t_off`` and off from then on (:mod:`..model.protocols.cessation`);
a step ends exactly on ``t_off``. The particle's deformation from its rest shape is measured by
the left Cauchy-Green tensor ``B = I + G tau`` (:mod:`..model.layout`: the state's ``tau`` is
``(B - I) / G`` for every material), as the Taylor deformation of its principal stretches
``lambda_i = sqrt(b_i)``,

    ``strain = (lambda_max - lambda_min) / (lambda_max + lambda_min)``

(in-plane in 2-D), which vanishes exactly when the particle is back to its reference shape
(in any orientation). For an initially round particle it is the shape's deformation
``D = (a_max - a_min) / (a_max + a_min)`` itself (then ``B = A``).

* At ``t_off``: the shape's D, the strain, and the azimuth theta of the longest axis in the
  x1-x2 plane.
* The recovery time: from ``t_off`` to the first time the strain falls to ``1/e`` of its
  value at ``t_off``, located on the step's continuous extension (raised to the method's full
  order first, for DOP853) by bisection.
* At the end: the residual D, strain and theta, and a_max/a_min.

Regime: ``recovered`` when the strain at the end is at most ``rest_tol`` (early termination
once it is), ``stretching`` beyond ``max_aspect``, ``failed``, or ``undetermined``.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ...codes import (
    REGIME_FAILED,
    REGIME_RECOVERED,
    REGIME_STRETCHING,
    REGIME_UNDETERMINED,
    STATUS_OK,
)
from ..math.linalg import eigh3_fast
from ..model.layout import WS_AXES, WS_LOG_AXES, eig_log_shape, unpack_sym3
from ..model.params import P_G, P_T_OFF
from ..ode.dense import dense_eval
from ..ode.registry import extend_dense
from .observer import CONTINUE, STOP
from .oscillatory import _shape
from .tracking import DEGENERATE

FLOAT_FIELDS = ("t_stop", "D_off", "strain_off", "theta_off", "recovery_time", "D_final",
                "strain_final", "theta_final", "aspect_final", "aspect_max")
INT_FIELDS = ("status", "regime", "early_stop", "n_steps", "n_rejected", "n_rhs", "stepper")
(F_T_STOP, F_D_OFF, F_STRAIN_OFF, F_THETA_OFF, F_RECOVERY, F_D_FINAL, F_STRAIN_FINAL,
 F_THETA_FINAL, F_ASPECT_FINAL, F_ASPECT_MAX) = range(len(FLOAT_FIELDS))
I_STATUS, I_REGIME, I_EARLY, I_STEPS, I_STEPPER = 0, 1, 2, 3, 6

#: The observer's settings vector, in this order.
SETTINGS = ("rest_tol", "max_aspect", "early_stop")
A_REST_TOL, A_MAX_ASPECT, A_EARLY_STOP = range(len(SETTINGS))
#: Bisection steps locating the recovery time inside a step (to rounding of the step).
BISECTIONS = 60

S_OFF_SEEN, S_FOUND, S_STOP_EARLY, S_STRETCHED = range(4)
N_INT_STATE = 4
S_LEVEL, S_LNASP_MAX, S_RECOVERY = range(3)
N_FLOAT_STATE = 3

#: Slots of the initial frame and log squared axes in the state (written by the batch driver).
STATE_FRAME = 4
STATE_LOG_AXES = 5


@jit(allocates=True)
def new_state(n):
    """Fresh observer state for an n-dimensional model state (all scratch or set before use)."""
    return (
        np.empty(n), np.empty((3, 3)), np.empty((3, 3)), np.empty(3),  # y_s, m3, q3, w3
        np.empty((3, 3)), np.empty(3),  # initial frame and log squared axes (unused here)
        np.zeros(N_INT_STATE, dtype=np.int64), np.zeros(N_FLOAT_STATE),
    )


@jit
def recovery_strain(dim, params, y, m, q, w):
    """The Taylor deformation of the stretches of ``B = I + G tau`` (see the module docstring)."""
    g = params[P_G]
    if dim == 2:
        b11 = 1.0 + g * y[3]
        b22 = 1.0 + g * y[4]
        b12 = g * y[5]
        mid = 0.5 * (b11 + b22)
        radius = math.sqrt(0.25 * (b11 - b22) ** 2 + b12 * b12)
        b_max = mid + radius
        b_min = mid - radius
    else:
        unpack_sym3(y, 6, m)
        for i in range(3):
            for j in range(3):
                m[i, j] *= g
            m[i, i] += 1.0
        eigh3_fast(m, w, q)
        b_max = max(w[0], max(w[1], w[2]))
        b_min = min(w[0], min(w[1], w[2]))
    hi = math.sqrt(b_max)
    lo = math.sqrt(max(b_min, 0.0))
    return (hi - lo) / (hi + lo)


@jit
def _settings(settings):
    return settings[A_REST_TOL], settings[A_MAX_ASPECT], settings[A_EARLY_STOP] != 0.0


@jit
def start(dim, material, protocol, params, ws, settings, t_end, y, f, obs):
    """Begin a case: nothing to record before ``t_off`` but the largest aspect ratio."""
    state, fout, _ = obs
    m3, q3, w3, ints, floats = state[1], state[2], state[3], state[6], state[7]
    ints.fill(0)
    floats.fill(0.0)
    floats[S_RECOVERY] = math.nan
    _, _, spread = _shape(dim, ws[WS_AXES], ws[WS_LOG_AXES, 0])
    floats[S_LNASP_MAX] = spread
    fout[F_D_OFF] = math.nan
    fout[F_STRAIN_OFF] = math.nan
    fout[F_THETA_OFF] = math.nan
    fout[F_STRAIN_FINAL] = recovery_strain(dim, params, y, m3, q3, w3)


@jit
def step(dim, material, protocol, model, stepper, params, ws, sws, settings, t, t_new, h, last,
         y, y_new, f_new, dense, counts, obs):
    """Record the state at ``t_off``; locate the recovery time; stop once recovered.

    ``ws`` holds the decomposition of ``y_new`` (the step's last right-hand side).
    """
    state, fout, _ = obs
    y_s, m3, q3, w3, ints, floats = state[0], state[1], state[2], state[3], state[6], state[7]
    rest_tol, max_aspect, early = _settings(settings)
    d, theta, spread = _shape(dim, ws[WS_AXES], ws[WS_LOG_AXES, 0])
    floats[S_LNASP_MAX] = max(floats[S_LNASP_MAX], spread)
    if floats[S_LNASP_MAX] > math.log(max_aspect):
        ints[S_STRETCHED] = 1
        return STOP
    strain = recovery_strain(dim, params, y_new, m3, q3, w3)
    fout[F_STRAIN_FINAL] = strain
    t_off = params[P_T_OFF]
    if t_new < t_off:
        return CONTINUE
    if ints[S_OFF_SEEN] == 0:
        # The step that ends on t_off (a breakpoint of the protocol).
        ints[S_OFF_SEEN] = 1
        fout[F_D_OFF] = d
        fout[F_STRAIN_OFF] = strain
        fout[F_THETA_OFF] = theta if spread > DEGENERATE else math.nan
        floats[S_LEVEL] = strain / math.e
        if strain == 0.0:
            ints[S_FOUND] = 1  # nothing to recover from
        return CONTINUE
    if ints[S_FOUND] == 0 and strain <= floats[S_LEVEL]:
        ints[S_FOUND] = 1
        extend_dense(stepper, model, params, ws, sws, t, y, y_new, h, dense, counts)
        lo = 0.0  # above the level (the end of the previous step)
        hi = 1.0  # at or below it
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            dense_eval(mid, h, y, dense, y_s)
            if recovery_strain(dim, params, y_s, m3, q3, w3) > floats[S_LEVEL]:
                lo = mid
            else:
                hi = mid
        floats[S_RECOVERY] = t + hi * h - t_off
    if early and strain <= rest_tol:
        ints[S_STOP_EARLY] = 0 if last else 1
        return STOP
    return CONTINUE


@jit
def finish(dim, material, protocol, stepper, status, t, y, settings, counts, obs):
    """Write the case's row: the state at t_off, the recovery time, the residual state."""
    state, fout, iout = obs
    m3, q3, w3, ints, floats = state[1], state[2], state[3], state[6], state[7]
    rest_tol, _, _ = _settings(settings)
    eig_log_shape(dim, y, m3, q3, w3)
    d, theta, spread = _shape(dim, q3, w3)
    fout[F_T_STOP] = t
    fout[F_RECOVERY] = floats[S_RECOVERY]
    fout[F_D_FINAL] = d
    fout[F_THETA_FINAL] = theta if spread > DEGENERATE else math.nan
    fout[F_ASPECT_FINAL] = math.exp(spread)
    fout[F_ASPECT_MAX] = math.exp(floats[S_LNASP_MAX])
    strain = fout[F_STRAIN_FINAL]  # of the last accepted state, written by step
    if status != STATUS_OK:
        regime = REGIME_FAILED
    elif ints[S_STRETCHED] != 0:
        regime = REGIME_STRETCHING
    elif ints[S_OFF_SEEN] != 0 and strain <= rest_tol:
        regime = REGIME_RECOVERED
    else:
        regime = REGIME_UNDETERMINED
    iout[I_STATUS] = status
    iout[I_REGIME] = regime
    iout[I_EARLY] = ints[S_STOP_EARLY]
    for j in range(3):
        iout[I_STEPS + j] = counts[j]  # n_steps, n_rejected, n_rhs
    iout[I_STEPPER] = stepper
