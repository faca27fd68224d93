"""The far-field velocity gradient seen by the particle: ``L0(t) = g(t) L_hat``.

``L_hat`` is the case's velocity gradient at unit rate (``params[P_L0:]``); the flow protocol
gives the factor ``g(t)``. Every kernel reaches ``L0`` through :func:`rate_factor` and
:func:`velocity_gradient`, so a time-dependent flow is a new ``g(t)`` here and nothing else.
For the steady protocol ``g`` is the constant 1, which the compiler folds away.
"""

from __future__ import annotations

from ..._jit import forwarding, jit, specialise_on_literal
from ...codes import PROTOCOL_LABELS
from .params import P_L0


@jit(inline="always")
def steady_rate(t, params):
    """``g(t) = 1``: the velocity gradient is switched on at t = 0 and kept."""
    return 1.0


#: g(t) of each protocol, in the order of ``codes.PROTOCOL``.
RATE_OF = {"steady": steady_rate}


def rate_factor(protocol, t, params):
    """``g(t)`` of the flow protocol ``protocol`` (a compile-time ``codes.PROTOCOL_*``)."""
    return RATE_OF[PROTOCOL_LABELS[protocol]](t, params)


specialise_on_literal(
    rate_factor, lambda protocol: forwarding(rate_factor, RATE_OF[PROTOCOL_LABELS[protocol]]),
    inline="always")


@jit(inline="always")
def velocity_gradient(params, g, i, j):
    """``L0[i, j] = g L_hat[i, j]``."""
    return g * params[P_L0 + 3 * i + j]


@jit(inline="always")
def velocity_gradient_in_frame(q, params, g, out):
    """``out = Q^T L0 Q`` (the far field in the principal frame) as two products (90 flops)."""
    for j in range(3):
        # Column j of L0 Q, then Q^T times it.
        t0 = (velocity_gradient(params, g, 0, 0) * q[0, j]
              + velocity_gradient(params, g, 0, 1) * q[1, j]
              + velocity_gradient(params, g, 0, 2) * q[2, j])
        t1 = (velocity_gradient(params, g, 1, 0) * q[0, j]
              + velocity_gradient(params, g, 1, 1) * q[1, j]
              + velocity_gradient(params, g, 1, 2) * q[2, j])
        t2 = (velocity_gradient(params, g, 2, 0) * q[0, j]
              + velocity_gradient(params, g, 2, 1) * q[1, j]
              + velocity_gradient(params, g, 2, 2) * q[2, j])
        for i in range(3):
            out[i, j] = q[0, i] * t0 + q[1, i] * t1 + q[2, i] * t2
