"""Gent's finitely extensible solid: ``tau_e = f(I1) (B - I) / G``, ``f = Jm / (Jm - (I1 - 3))``.

The strain energy ``W = -(eta_s Jm / 2) ln(1 - (I1 - 3) / Jm)``, ``I1 = tr B``, gives, up to
pressure, the extra stress ``eta_s f(I1) (B - I)``; in units of the fluid's viscous stress it is
``f`` times the state's ``tau = (B - I) / G`` (the seed's neo-Hookean stress, still evolved by
(4.4): ``../shared/notes/extensions.md``). ``I1 - 3 = G tr tau``, also in plane strain, where the
out-of-plane stretch is 1, so with ``G_over_Jm = G / Jm`` (:mod:`..params`)

    f = 1 / (1 - G_over_Jm tr tau).

``Jm -> inf`` is the neo-Hookean solid (``G_over_Jm = 0``, ``f = 1`` exactly). At the
extensibility limit ``I1 - 3 = Jm`` the stress diverges; at and beyond it the law returns NaN,
so that a step reaching it fails (the step loop then reports ``codes.STATUS_EXTENSIBILITY_LIMIT``,
:mod:`..limits`) instead of continuing with the negative stiffness of the formula.
"""

from __future__ import annotations

import math

from ...._jit import jit
from ..params import P_G_OVER_JM


@jit(inline="always")
def stiffening(params, trace_tau):
    """``f = 1 / (1 - (G / Jm) tr tau)`` of a state of trace ``trace_tau``; NaN at the limit."""
    margin = 1.0 - params[P_G_OVER_JM] * trace_tau
    if margin > 0.0:
        return 1.0 / margin
    return math.nan


@jit(inline="always")
def limit_margin(params, trace_tau):
    """``1 - (I1 - 3) / Jm``: 1 unstretched, 0 at the extensibility limit."""
    return 1.0 - params[P_G_OVER_JM] * trace_tau


@jit(inline="always")
def stress_3d(params, tau, out):
    """``out = f tau`` (``out`` may be ``tau``)."""
    f = stiffening(params, tau[0, 0] + tau[1, 1] + tau[2, 2])
    for r in range(3):
        for c in range(3):
            out[r, c] = f * tau[r, c]


@jit(inline="always")
def stress_2d(params, t11, t22, t12):
    """The in-plane ``f tau`` of a plane-strain state (``tau_33 = 0``)."""
    f = stiffening(params, t11 + t22)
    return f * t11, f * t22, f * t12
