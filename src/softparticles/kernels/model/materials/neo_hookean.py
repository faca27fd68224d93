"""The incompressible neo-Hookean solid of the seed paper: ``tau_e = (B - I) / G = tau``.

The strain energy ``W = (eta_s / 2)(I1 - 3)`` gives, up to pressure, the extra stress
``eta_s (B - I)``; in units of the fluid's viscous stress it is the state's ``tau`` itself, the
stress evolved by (4.4).
"""

from __future__ import annotations

import math

from ...._jit import jit


@jit(inline="always")
def stress_3d(params, tau, out):
    """``out = tau``."""
    for r in range(3):
        for c in range(3):
            out[r, c] = tau[r, c]


@jit(inline="always")
def stress_2d(params, t11, t22, t12):
    """The in-plane stress, unchanged."""
    return t11, t22, t12


@jit(inline="always")
def limit_margin(params, trace_tau):
    """No extensibility limit: the margin is infinite."""
    return math.inf
