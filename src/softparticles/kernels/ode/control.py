"""What every stepper shares: step outcomes, error norms, step-size rules, the initial step.

The initial step heuristic and the PI controller follow Hairer, Norsett & Wanner, *Solving ODEs
I*, sec. II.4; each method passes its own controller constants.

Outcome of a step attempt (``attempt`` of a stepper, :mod:`.registry`): ``STEP_ACCEPTED``,
``STEP_REJECTED``, or a failure status ``codes.STATUS_*`` (``STATUS_STEP_UNDERFLOW``,
``STATUS_NON_FINITE``), which ends the integration.
"""

from __future__ import annotations

import math

from ..._jit import jit
from ..math.linalg import EPS
from ..model.rhs import rhs

STEP_ACCEPTED = -1
STEP_REJECTED = -2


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


@jit
def all_finite(y):
    """True when every entry of y is finite."""
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return False
    return True


@jit
def initial_step(model, params, ws, t, y, f0, span, rtol, atol, y_tmp, f1, order):
    """Initial step size by Hairer's heuristic (Solving ODEs I, II.4) for a method of ``order``.

    Evaluates the right-hand side once, at ``(t + h0, y + h0 f0)``.
    """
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
    rhs(model, t + h0, y_tmp, f1, params, ws)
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
def next_step_size(h, err, err_old, rejected_last, expo1, beta, safety, fac_min, fac_max):
    """PI controller: the size of the next step after an accepted one (err <= 1).

    Hairer's form, ``h / clip(err^expo1 / err_old^beta / safety, 1/fac_max, 1/fac_min)``, with
    the method's constants (``beta = 0``: the plain I controller).
    """
    fac11 = err ** expo1
    fac = fac11 / err_old ** beta
    fac = min(1.0 / fac_min, max(1.0 / fac_max, fac / safety))
    h_new = h / fac
    if rejected_last:
        h_new = min(h_new, h)
    return h_new


@jit
def retry_step_size(h, err, expo1, safety, fac_min):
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
    if t + h >= t_end - 64.0 * EPS * max(abs(t_end), 1.0):
        return t_end - t, True
    return h, False


@jit
def step_underflows(t, h):
    """True when ``t + h`` cannot be told from ``t`` (or h is NaN): the step size collapsed."""
    return not h > 16.0 * EPS * max(abs(t), 1.0)
