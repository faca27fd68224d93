"""Continuous extension of an accepted step, in one polynomial form shared by all steppers.

Every stepper describes the solution inside its last accepted step ``[t, t + h]`` by

    y(t + s h) = y + h * sum_{m=0}^{N_DENSE-1} dense[m] * s**(m + 1),    0 <= s <= 1,

so label tracking (:mod:`.tracking`) and event location (:mod:`.events`) work on any stepper
without knowing its stages: Dormand-Prince fills ``dense`` from its seven stages
(:func:`.dopri5.dopri5_dense`), the Rosenbrock stepper from its own interpolant.
"""

from __future__ import annotations

from .._jit import jit

# Coefficients of s, s^2, s^3, s^4 (DOPRI5's extension is quartic, RODAS4's cubic).
N_DENSE = 4


@jit
def dense_eval(s, h, y, dense, out):
    """State at fraction ``s`` of the step: ``out = y + h sum_m dense[m] s^(m+1)``."""
    for i in range(y.shape[0]):
        acc = dense[N_DENSE - 1, i]
        for m in range(N_DENSE - 2, -1, -1):
            acc = acc * s + dense[m, i]
        out[i] = y[i] + h * s * acc


@jit
def dense_rate(s, dense, out):
    """Time derivative at fraction ``s``: ``out = sum_m (m+1) dense[m] s^m`` (d/dt = d/ds / h)."""
    for i in range(out.shape[0]):
        acc = N_DENSE * dense[N_DENSE - 1, i]
        for m in range(N_DENSE - 2, -1, -1):
            acc = acc * s + (m + 1) * dense[m, i]
        out[i] = acc
