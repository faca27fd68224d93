"""The initial state of a particle: its shape, orientation and stress at t = 0.

:func:`initial_state` is the one place where ``(Psi, tau)`` is built, for ``simulate`` (axes,
frame and an optional initial stress given by the user) and for the studies' cases (a
stress-free ellipsoid of unit volume from its aspect ratios and angles, :func:`case_shape` and
:func:`frame_from_angles`).
"""

from __future__ import annotations

import math

from ..._jit import jit
from .layout import pack_state


@jit
def frame_from_angles(theta, phi, psi, e):
    """The labelled frame ``e = Rz(theta) Ry(-phi) Rx(psi)``: its columns are axes a, b, c.

    theta is the azimuth of a in the x1-x2 plane, phi its elevation towards x3, psi the roll of
    b and c about a (radians).
    """
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(phi), math.sin(phi)
    cs, ss = math.cos(psi), math.sin(psi)
    e[0, 0] = ct * cp
    e[1, 0] = st * cp
    e[2, 0] = sp
    e[0, 1] = -ct * sp * ss - st * cs
    e[1, 1] = -st * sp * ss + ct * cs
    e[2, 1] = cp * ss
    e[0, 2] = -ct * sp * cs + st * ss
    e[1, 2] = -st * sp * cs - ct * ss
    e[2, 2] = cp * cs


@jit
def case_shape(dim, aspect_b, aspect_c, mu):
    """Log squared semi-axes of the unit-volume (unit-area in 2-D) ellipsoid of given ratios.

    Semi-axes ``a = (aspect_b aspect_c)^(-1/3)``, ``b = aspect_b a``, ``c = aspect_c a`` in 3-D
    (``a = aspect_b^(-1/2)`` and ``mu[2] = 0`` in 2-D).
    """
    if dim == 2:
        la = -0.5 * math.log(aspect_b)
        mu[0] = 2.0 * la
        mu[1] = 2.0 * (la + math.log(aspect_b))
        mu[2] = 0.0
    else:
        la = -math.log(aspect_b * aspect_c) / 3.0
        mu[0] = 2.0 * la
        mu[1] = 2.0 * (la + math.log(aspect_b))
        mu[2] = 2.0 * (la + math.log(aspect_c))


@jit
def initial_state(dim, e, mu, tau, psi, y):
    """The state of a particle with axes along the columns of ``e``, log squared axes ``mu``.

    ``Psi = E diag(mu) E^T`` (into the scratch ``psi``) and the lab-frame stress ``tau``
    (3x3; zeros for a stress-free shape) are packed into ``y`` (:mod:`.layout`).
    """
    for r in range(3):
        for c in range(3):
            psi[r, c] = 0.0
    n = 2 if dim == 2 else 3
    for c in range(n):
        psi[0, 0] += e[0, c] * e[0, c] * mu[c]
        psi[1, 1] += e[1, c] * e[1, c] * mu[c]
        psi[0, 1] += e[0, c] * e[1, c] * mu[c]
        if dim == 3:
            psi[2, 2] += e[2, c] * e[2, c] * mu[c]
            psi[0, 2] += e[0, c] * e[2, c] * mu[c]
            psi[1, 2] += e[1, c] * e[2, c] * mu[c]
    pack_state(dim, psi, tau, y)
