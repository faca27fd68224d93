"""What a state shows a rheologist: the stress polarization, the dilute rheology, the shape.

One place for both ``simulate``'s trajectories and the studies' online analysis:

* :func:`polarization_lab`: ``Xi = tau_e + 2 (kappa - 1) D^p`` in the lab frame (the seed's
  (3.18) ``tau - 2 D^p`` at kappa = 0 for the neo-Hookean particle), from a state and the
  principal axes and ``D^p`` its right-hand side left in the workspace;
* :func:`rheology`: the intrinsic viscosity ``mu' = Xi_12 / (2 D0_12)`` (4.18), (5.6), NaN
  without shear rate, and the normal stress differences ``N1 = Xi_11 - Xi_22``,
  ``N2 = Xi_22 - Xi_33`` (5.7), NaN in 2-D (the particle's contributions per volume fraction);
* :func:`shape_ratios`: ``omega1 = b/a``, ``omega2 = c/a`` (4.1) of labelled log squared axes, and
  ``ln(a_max / a_min)``;
* :func:`frame_elevation_roll`: the angles phi and psi of a labelled frame (the azimuth theta is
  tracked continuously, :mod:`..analysis.tracking`).
"""

from __future__ import annotations

import math

from ..._jit import jit
from ..math.linalg import sym_from_frame3
from .flow import rate_factor, velocity_gradient
from .layout import unpack_stress
from .materials import elastic_stress_3d
from .params import P_VISCOUS_CONTRAST


@jit
def polarization_lab(dim, material, params, q, d_p, y, tau, xi):
    """``xi = tau_e + 2 (kappa - 1) D^p`` in the lab frame (``tau`` is left holding ``tau_e``).

    ``q`` and ``d_p`` are the principal axes and ``D^p`` of the right-hand side evaluated at
    ``y`` (``ws[WS_AXES]``, ``ws[WS_STRAIN_RATE]`` right after it).
    """
    sym_from_frame3(q, d_p, xi)  # D^p in the lab frame
    unpack_stress(dim, y, tau)
    elastic_stress_3d(material, params, tau, tau)
    contrast = params[P_VISCOUS_CONTRAST]  # 2 (kappa - 1): exactly -2 at kappa = 0
    for r in range(3):
        for c in range(3):
            xi[r, c] = tau[r, c] + contrast * xi[r, c]  # (3.18), Kelvin-Voigt


@jit
def far_shear_rate(protocol, t, params):
    """``D0_12 = (L0_12 + L0_21) / 2`` at time t."""
    g = rate_factor(protocol, t, params)
    return 0.5 * (velocity_gradient(params, g, 0, 1) + velocity_gradient(params, g, 1, 0))


@jit
def rheology(dim, xi, d0_12):
    """``(mu_int, N1, N2)`` of a lab-frame ``Xi`` under a far-field shear rate ``d0_12``."""
    mu_int = xi[0, 1] / (2.0 * d0_12) if d0_12 != 0.0 else math.nan
    n2 = xi[1, 1] - xi[2, 2] if dim == 3 else math.nan
    return mu_int, xi[0, 0] - xi[1, 1], n2


@jit
def shape_ratios(dim, mu_lab):
    """``(b/a, c/a, ln(a_max/a_min))`` of labelled log squared semi-axes (c/a NaN in 2-D)."""
    omega1 = math.exp(0.5 * (mu_lab[1] - mu_lab[0]))
    omega2 = math.exp(0.5 * (mu_lab[2] - mu_lab[0])) if dim == 3 else math.nan
    hi = max(mu_lab[0], mu_lab[1])
    lo = min(mu_lab[0], mu_lab[1])
    if dim == 3:
        hi = max(hi, mu_lab[2])
        lo = min(lo, mu_lab[2])
    return omega1, omega2, 0.5 * (hi - lo)


@jit
def frame_elevation_roll(dim, e):
    """``(phi, psi)`` of a labelled frame ``e = Rz(theta) Ry(-phi) Rx(psi)`` (NaN in 2-D)."""
    if dim == 2:
        return math.nan, math.nan
    return math.asin(max(-1.0, min(1.0, e[2, 0]))), math.atan2(e[2, 1], e[2, 2])
