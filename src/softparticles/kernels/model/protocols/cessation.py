"""Cessation: ``g = 1`` for ``t < t_off``, then ``g = 0``; the particle recovers its rest shape.

``g`` is right-continuous: at ``t_off`` itself the flow is off. The step loop integrates the
two phases as the autonomous protocols ``steady`` and ``rest`` (:data:`PHASES`) with a step
ending exactly at ``t_off`` (the one breakpoint), so neither phase sees the jump.
"""

from __future__ import annotations

import math

from ...._jit import jit
from ..params import P_T_OFF

TIME_DEPENDENT = False
PHASES = ("steady", "rest")


@jit(inline="always")
def rate(t, params):
    """``g(t) = 1`` before ``t_off``, 0 from ``t_off`` on."""
    return 1.0 if t < params[P_T_OFF] else 0.0


@jit(inline="always")
def rate_derivative(t, params):
    """``dg/dt = 0`` inside each phase."""
    return 0.0


@jit(inline="always")
def strain(t, params):
    """``gamma(t) = min(t, t_off)``."""
    return min(t, params[P_T_OFF])


@jit(inline="always")
def breakpoint(k, params):
    """``t_off`` (k = 1), then none."""
    return params[P_T_OFF] if k == 1 else math.inf


@jit(inline="always")
def max_step(params):
    """No limit: g is constant in each phase."""
    return math.inf
