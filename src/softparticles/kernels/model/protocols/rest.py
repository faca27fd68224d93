"""No flow: ``g = 0``. A particle with an initial stress relaxes towards its rest shape.

It is also the second phase of the cessation protocol.
"""

from __future__ import annotations

import math

from ...._jit import jit

TIME_DEPENDENT = False
PHASES = ()


@jit(inline="always")
def rate(t, params):
    """``g(t) = 0``."""
    return 0.0


@jit(inline="always")
def rate_derivative(t, params):
    """``dg/dt = 0``."""
    return 0.0


@jit(inline="always")
def strain(t, params):
    """``gamma(t) = 0``."""
    return 0.0


@jit(inline="always")
def breakpoint(k, params):
    """None."""
    return math.inf


@jit(inline="always")
def max_step(params):
    """No limit."""
    return math.inf
