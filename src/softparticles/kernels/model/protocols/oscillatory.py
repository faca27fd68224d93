"""Oscillatory flow: ``g(t) = cos(omega t)``, from rest at t = 0.

The rate amplitude is the unit, so G keeps its meaning (the rate amplitude's); the strain of
``L_hat``'s shear is ``gamma(t) = sin(omega t) / omega``, of amplitude ``gamma_0 = 1/omega``.
A rheologist's Deborah number is ``De = omega G``, frequency times the particle's relaxation
time ``mu_f / eta_s``. The ends of the cycles, ``t = k 2 pi / omega``, are breakpoints: every
cycle is integrated on its own (the observers sample its phases from the dense output), and
no step is longer than :data:`MAX_STEP_FRACTION` of a period.
"""

from __future__ import annotations

import math

from ...._jit import jit
from ..params import P_OMEGA

TIME_DEPENDENT = True
PHASES = ()
#: The largest step as a fraction of the period, so that the forcing is resolved whatever
#: the tolerances.
MAX_STEP_FRACTION = 0.125


@jit(inline="always")
def period(params):
    """``2 pi / omega``."""
    return 2.0 * math.pi / params[P_OMEGA]


@jit(inline="always")
def rate(t, params):
    """``g(t) = cos(omega t)``."""
    return math.cos(params[P_OMEGA] * t)


@jit(inline="always")
def rate_derivative(t, params):
    """``dg/dt = -omega sin(omega t)``."""
    omega = params[P_OMEGA]
    return -omega * math.sin(omega * t)


@jit(inline="always")
def strain(t, params):
    """``gamma(t) = sin(omega t) / omega``."""
    omega = params[P_OMEGA]
    return math.sin(omega * t) / omega


@jit(inline="always")
def breakpoint(k, params):
    """The end of the k-th cycle, ``k 2 pi / omega``."""
    return k * period(params)


@jit(inline="always")
def max_step(params):
    """:data:`MAX_STEP_FRACTION` of a period."""
    return MAX_STEP_FRACTION * period(params)
