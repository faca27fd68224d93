"""Roscoe's (1967) steady state of a viscoelastic sphere in simple shear, solid viscosity zero.

R. Roscoe, "On the rheology of a suspension of viscoelastic spheres in a viscous liquid",
J. Fluid Mech. 28 (1967) 273-293. Roscoe found, by a route independent of the polarization
method of Gao, Hu & Ponte Castañeda (2011), that an initially spherical viscoelastic particle in
simple shear can settle into a fixed ellipsoid through which its material tank-treads. The
circles of GHP11 figure 7 are his solution with the solid viscosity ``eta_1`` set to zero, i.e.
a neo-Hookean particle as in :mod:`softparticles.steady`. The equations used here (Roscoe's
numbering) were read from the transcription in the public repository
fabrylab/shear_flow_deformation_cytometer (``includes/RoscoeCoreInclude.py`` and
``includes/form_factors.py``); the code is written afresh.

Roscoe's notation
-----------------
* ``alpha1 >= alpha2`` the semi-axes in the plane of shear, ``alpha3`` the one along the
  vorticity, of the deformed unit sphere: (28) ``alpha1 alpha2 alpha3 = 1``. They are also the
  principal stretches, so the neo-Hookean stress is ``mu1 (alpha_i^2 - 1)`` in these axes.
* (18)-(20) the elliptic integrals, with ``Delta(l) = sqrt((alpha1^2+l)(alpha2^2+l)(alpha3^2+l))``:
  ``g''_i = int_0^inf l dl / ((alpha_j^2 + l)(alpha_k^2 + l) Delta)`` ({i, j, k} = {1, 2, 3})
  and ``g'_3 = int_0^inf dl / ((alpha1^2 + l)(alpha2^2 + l) Delta)``.
* (39), (40) ``I, J = (2/5) (g''_1 +- g''_2) / (g''_2 g''_3 + g''_3 g''_1 + g''_1 g''_2)``;
  (43) ``K = (alpha1^2 + alpha2^2) / (5 g'_3 alpha1^2 alpha2^2)``.
* (62) ``sigma = 5 eta0 / (2 mu1)``, ``tau = (3 eta0 + 2 eta1) / (2 mu1)`` with ``eta0`` the
  liquid's viscosity, ``mu1`` the particle's shear modulus, ``eta1`` its viscosity (here 0).
* (78) ``(alpha1^2 + alpha2^2 - 2 / (alpha1^2 alpha2^2)) / (alpha1^2 - alpha2^2) = J / I``: the
  shape, a one-parameter family whatever the material.
* (80) ``cos 2 theta = r (1 + s B^2) / (1 + s C^2)`` with ``r = (alpha1^2 - alpha2^2) /
  (alpha1^2 + alpha2^2)``, ``B = (alpha1^2 + alpha2^2) / (2 alpha1 alpha2)``,
  ``C = (alpha1^2 - alpha2^2) / (2 alpha1 alpha2)``, ``s = (tau - sigma) / (K sigma)``: the
  angle between the long axis and the flow.
* (79) ``kappa = (alpha1^2 - alpha2^2) / (2 I sigma sin 2 theta)``: the shear rate.
* (41) the tank-treading frequency ``nu = (kappa / 2) B (1 - r cos 2 theta)`` (the
  transcription writes Roscoe's (41) with the opposite sign, his sense of rotation).

Mapping to the model's G
------------------------
GHP11 (2.13): ``G = mu_f * rate / eta_s`` with the fluid viscosity ``mu_f = eta0``, the shear
rate ``rate = kappa`` and the neo-Hookean modulus ``eta_s = mu1``. Hence
``sigma kappa = 5 G / 2`` and (79) reads ``G = (alpha1^2 - alpha2^2) / (5 I sin 2 theta)``;
with ``eta1 = 0``, ``(tau - sigma) / sigma = -2/5`` and ``s = -2 / (5 K)``, so theta depends on
the shape alone. Stresses are made dimensionless by ``eta0 kappa``: ``tau_ii = (alpha_i^2 - 1)
/ G``. The aspect ratios are ``omega1 = alpha2 / alpha1``, ``omega2 = alpha3 / alpha1``.

Roscoe's steady state is parameterised by ``alpha1``; :func:`roscoe_steady_state` inverts
``G(alpha1)`` by bracketing root-finding.

Rheology
--------
Roscoe's own viscosity formulas are not part of the transcription, so the rheology returned is
GHP11 (4.18) evaluated on Roscoe's state: in the particle's axes the tank-treading material has
``D_12 = nu C`` and ``W_12 = nu B`` (all other components of ``D^p`` zero), ``Xi = tau - 2 D^p``
is rotated back by theta, and ``mu' = Xi_12 / (2 D0_12)``, ``N1``, ``N2`` as in (5.6), (5.7).

Conditioning
------------
At large deformation (80) cancels: ``1 + s B^2`` and ``1 + s C^2`` tend to zero together and
``cos 2 theta`` to 1, so ``theta = acos(...)/2`` loses digits. Against a 40-digit evaluation of
the same equations, this float implementation is good to ~1e-12 at G = 3 and ~3e-10 (on
``omega1``) at G = 5; below G = 2 it agrees with :func:`softparticles.steady.steady_state` to
~1e-13.

Quadrature
----------
The integrals (18)-(20) are computed with the trapezoidal rule in ``u = log l`` on
``[-45, 45]`` with step 0.2 (451 nodes, summed with ``math.fsum``). The integrands are
analytic in the strip ``|Im u| < pi`` (the singularities sit at ``l = -alpha_i^2``) and decay
exponentially at both ends, so the rule converges geometrically, with an error of order
``exp(-2 pi^2 / 0.2) ~ 1e-43``: the result is correct to rounding. It shares no code with the
shape tensors of :mod:`softparticles.tensors`.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from . import checks

__all__ = ["RoscoeState", "roscoe_curve", "roscoe_from_alpha1", "roscoe_integrals",
           "roscoe_steady_state"]

_H = 0.2
_U = np.arange(-225, 226) * _H  # u = log(l) in [-45, 45]
_LAM = np.exp(_U)

#: Largest alpha1 searched when inverting G(alpha1).
ALPHA1_MAX = 1e3


@dataclasses.dataclass(frozen=True)
class RoscoeState:
    """Roscoe's steady state (zero solid viscosity), in the model's dimensionless terms.

    Attributes
    ----------
    G : float
        ``mu_f rate / eta_s`` from (79).
    alpha1, alpha2, alpha3 : float
        Roscoe's semi-axes (28), (78); equal to the model's a, b, c.
    omega1, omega2, theta : float
        ``alpha2/alpha1``, ``alpha3/alpha1`` and the angle (80) of the long axis from the flow.
    D : float
        Deformation number ``(alpha1 - alpha2) / (alpha1 + alpha2)``.
    tau_aa, tau_bb, tau_cc : float
        Principal stresses ``(alpha_i^2 - 1) / G``.
    nu : float
        Tank-treading frequency (41), in units of the shear rate.
    D12, W12 : float
        ``nu C`` and ``nu B``, the particle's strain rate and vorticity in its axes.
    mu_int, N1, N2 : float
        Rheology from GHP11 (4.18) on this state (see the module docstring).
    I, J, K : float
        Roscoe's shape factors (39), (40), (43).
    """

    G: float
    alpha1: float
    alpha2: float
    alpha3: float
    omega1: float
    omega2: float
    theta: float
    D: float
    tau_aa: float
    tau_bb: float
    tau_cc: float
    nu: float
    D12: float
    W12: float
    mu_int: float
    N1: float
    N2: float
    I: float  # noqa: E741 (Roscoe's symbol)
    J: float
    K: float

    def as_dict(self) -> dict:
        """All fields as a dict."""
        return dataclasses.asdict(self)


def _trapezoid(values: np.ndarray) -> float:
    # The end values are below 1e-29 of the peak: the plain sum is the trapezoidal rule.
    return _H * math.fsum(values)


def roscoe_integrals(alpha1: float, alpha2: float, alpha3: float):
    """Roscoe's elliptic integrals (18)-(20).

    Parameters
    ----------
    alpha1, alpha2, alpha3 : float
        Semi-axes.

    Returns
    -------
    g1pp, g2pp, g3pp, g3p : float
        ``g''_1``, ``g''_2``, ``g''_3`` and ``g'_3``.
    """
    lam = _LAM
    s1, s2, s3 = alpha1**2 + lam, alpha2**2 + lam, alpha3**2 + lam
    delta = np.sqrt(s1 * s2 * s3)
    # dl = l du: every integrand carries an extra factor l.
    weight = lam / delta
    g1pp = _trapezoid(weight * lam / (s2 * s3))
    g2pp = _trapezoid(weight * lam / (s1 * s3))
    g3pp = _trapezoid(weight * lam / (s1 * s2))
    g3p = _trapezoid(weight / (s1 * s2))
    return g1pp, g2pp, g3pp, g3p


def _shape_factors(alpha1, alpha2, alpha3):
    """I (39), J (40), K (43)."""
    g1, g2, g3, g3p = roscoe_integrals(alpha1, alpha2, alpha3)
    den = g2 * g3 + g3 * g1 + g1 * g2
    i_factor = 0.4 * (g1 + g2) / den
    j_factor = 0.4 * (g1 - g2) / den
    k_factor = (alpha1**2 + alpha2**2) / (5.0 * g3p * alpha1**2 * alpha2**2)
    return i_factor, j_factor, k_factor


def _eq78(alpha1: float, alpha2: float) -> float:
    """Residual of (78) with alpha3 from (28)."""
    alpha3 = 1.0 / (alpha1 * alpha2)
    i_factor, j_factor, _ = _shape_factors(alpha1, alpha2, alpha3)
    lhs = (alpha1**2 + alpha2**2 - 2.0 * alpha3**2) / (alpha1**2 - alpha2**2)
    return lhs - j_factor / i_factor


@functools.lru_cache(maxsize=4096)
def _alpha2_of(alpha1: float) -> float:
    """alpha2 < 1 from (78) by bracketing (Brent)."""
    f_hi = _eq78(alpha1, 1.0 - 1e-12)
    lo = 1.0 / alpha1**2  # alpha2 = 1/alpha1^2 is the cylinder-like limit alpha3 = alpha1
    f_lo = _eq78(alpha1, lo * (1.0 + 1e-12))
    if f_lo * f_hi > 0.0:
        raise RuntimeError(f"roscoe: no root of (78) bracketed for alpha1 = {alpha1:g}")
    return brentq(lambda x: _eq78(alpha1, x), lo * (1.0 + 1e-12), 1.0 - 1e-12,
                  xtol=1e-16, rtol=1e-15, maxiter=200)


def roscoe_from_alpha1(alpha1: float) -> RoscoeState:
    """Roscoe's steady state for a given long semi-axis ``alpha1 > 1`` (zero solid viscosity).

    Parameters
    ----------
    alpha1 : float
        Long in-plane semi-axis of the deformed unit sphere, > 1.

    Returns
    -------
    RoscoeState
        With ``G`` from (79).
    """
    alpha1 = checks.finite_float(alpha1, "alpha1")
    if not alpha1 > 1.0:
        raise ValueError(f"alpha1: must be > 1 (the long axis of a deformed sphere), got {alpha1}")
    alpha2 = _alpha2_of(alpha1)
    alpha3 = 1.0 / (alpha1 * alpha2)
    i_factor, j_factor, k_factor = _shape_factors(alpha1, alpha2, alpha3)
    p, m = alpha1**2 + alpha2**2, alpha1**2 - alpha2**2
    r = m / p
    big_b = p / (2.0 * alpha1 * alpha2)
    big_c = m / (2.0 * alpha1 * alpha2)
    s = -2.0 / (5.0 * k_factor)  # (tau - sigma) / (K sigma) with eta1 = 0, from (62)
    cos2t = r * (1.0 + s * big_b**2) / (1.0 + s * big_c**2)  # (80)
    if not -1.0 <= cos2t <= 1.0:
        raise RuntimeError(f"roscoe: (80) gives |cos 2 theta| > 1 for alpha1 = {alpha1:g}")
    theta = 0.5 * math.acos(cos2t)
    sin2t = math.sin(2.0 * theta)
    G = m / (5.0 * i_factor * sin2t)  # (79) with sigma kappa = 5 G / 2
    nu = 0.5 * big_b * (1.0 - r * cos2t)  # (41), per unit shear rate
    d12, w12 = nu * big_c, nu * big_b
    tau = (np.array([alpha1, alpha2, alpha3]) ** 2 - 1.0) / G
    xi = np.diag(tau)
    xi[0, 1] = xi[1, 0] = -2.0 * d12
    q = np.array([[math.cos(theta), -math.sin(theta), 0.0],
                  [math.sin(theta), math.cos(theta), 0.0], [0.0, 0.0, 1.0]])
    xi_lab = q @ xi @ q.T
    return RoscoeState(
        G=G, alpha1=alpha1, alpha2=alpha2, alpha3=alpha3, omega1=alpha2 / alpha1,
        omega2=alpha3 / alpha1, theta=theta, D=(alpha1 - alpha2) / (alpha1 + alpha2),
        tau_aa=float(tau[0]), tau_bb=float(tau[1]), tau_cc=float(tau[2]), nu=nu, D12=d12,
        W12=w12, mu_int=float(xi_lab[0, 1]),  # D0_12 = 1/2 in unit shear
        N1=float(xi_lab[0, 0] - xi_lab[1, 1]), N2=float(xi_lab[1, 1] - xi_lab[2, 2]),
        I=i_factor, J=j_factor, K=k_factor,
    )


def _G_of(alpha1: float) -> float:
    return roscoe_from_alpha1(alpha1).G


def roscoe_steady_state(G: float) -> RoscoeState:
    """Roscoe's steady state (zero solid viscosity) at a given G, in simple shear.

    Inverts ``G(alpha1)`` of (78)-(80) by Brent's method on ``log(alpha1 - 1)``, after
    bracketing from the small-deformation estimate ``alpha1 ~ 1 + 1.25 G``.

    Parameters
    ----------
    G : float
        ``mu_f rate / eta_s`` (2.13), > 0.

    Returns
    -------
    RoscoeState
    """
    G = checks.positive_float(G, "G")

    def f(log_e):
        return _G_of(1.0 + math.exp(log_e)) - G

    lo = math.log(min(1.25 * G, 0.5))
    f_lo = f(lo)
    while f_lo > 0.0:
        lo -= 1.0
        if lo < math.log(1e-8):
            raise RuntimeError(f"roscoe: G = {G:g} is below the reach of the solution")
        f_lo = f(lo)
    if f_lo == 0.0:
        return roscoe_from_alpha1(1.0 + math.exp(lo))
    hi = lo
    while f(hi) < 0.0:
        lo = hi
        hi += 0.5
        if hi > math.log(ALPHA1_MAX - 1.0):
            raise RuntimeError(f"roscoe: no steady state found for G = {G:g}")
    log_e = brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
    return roscoe_from_alpha1(1.0 + math.exp(log_e))


def roscoe_curve(G_values) -> pd.DataFrame:
    """Roscoe's steady states for several G, one row each (columns: :class:`RoscoeState`)."""
    values = np.asarray(G_values, dtype=float).reshape(-1)
    return pd.DataFrame([roscoe_steady_state(float(g)).as_dict() for g in values])
