"""Steady flow: ``g = 1`` from t = 0 (start-up from rest), the seed paper's protocol."""

from __future__ import annotations

import math

from ...._jit import jit

TIME_DEPENDENT = False
PHASES = ()


@jit(inline="always")
def rate(t, params):
    """``g(t) = 1``: the velocity gradient is switched on at t = 0 and kept."""
    return 1.0


@jit(inline="always")
def rate_derivative(t, params):
    """``dg/dt = 0``."""
    return 0.0


@jit(inline="always")
def strain(t, params):
    """``gamma(t) = t``."""
    return t


@jit(inline="always")
def breakpoint(k, params):
    """None."""
    return math.inf


@jit(inline="always")
def max_step(params):
    """No limit: a constant far field."""
    return math.inf
