"""Continuous extension of an accepted step, in one polynomial form shared by all steppers.

Every stepper describes the solution inside its last accepted step ``[t, t + h]`` by

    y(t + s h) = y + h * sum_{m=0}^{N_DENSE-1} dense[m] * s**(m + 1),    0 <= s <= 1,

so label tracking (:mod:`.tracking`) and event location (:mod:`.events`) work on any stepper
without knowing its stages: Dormand-Prince 5(4) fills ``dense`` from its seven stages
(:func:`.dopri5.dopri5_dense`), DOP853 from its extended stages (:func:`.dop853.dop853_dense`), the
Rosenbrock stepper from its own interpolant.
"""

from __future__ import annotations

from ..._jit import jit

# Coefficients of s, ..., s^7: DOP853's extension has degree 7, DOPRI5's 4, RODAS4's 3 (their
# higher rows are zero).
N_DENSE = 7


@jit
def dense_eval(s, h, y, dense, out):
    """State at fraction ``s`` of the step: ``out = y + h sum_m dense[m] s^(m+1)``.

    The degree is taken from ``dense.shape[0]`` (any number of rows; the drivers use N_DENSE).
    """
    rows = dense.shape[0]
    for i in range(y.shape[0]):
        acc = dense[rows - 1, i]
        for m in range(rows - 2, -1, -1):
            acc = acc * s + dense[m, i]
        out[i] = y[i] + h * s * acc


@jit
def dense_rate(s, dense, out):
    """Time derivative at fraction ``s``: ``out = sum_m (m+1) dense[m] s^m`` (d/dt = d/ds / h)."""
    rows = dense.shape[0]
    for i in range(out.shape[0]):
        acc = rows * dense[rows - 1, i]
        for m in range(rows - 2, -1, -1):
            acc = acc * s + (m + 1) * dense[m, i]
        out[i] = acc
