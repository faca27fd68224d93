"""Roscoe's (1967) steady state of a viscoelastic (Kelvin-Voigt) sphere in simple shear.

R. Roscoe, "On the rheology of a suspension of viscoelastic spheres in a viscous liquid",
J. Fluid Mech. 28 (1967) 273-293. Roscoe found, by a route independent of the polarization
method of Gao, Hu & Ponte Castañeda (2011), that an initially spherical viscoelastic particle in
simple shear can settle into a fixed ellipsoid through which its material tank-treads. His
particle is a neo-Hookean solid of modulus ``mu1`` with a solid viscosity ``eta1`` (the stress
``-p I + 2 eta1 D + mu1 (B - I)``), the Kelvin-Voigt particle of
:func:`softparticles.steady.steady_state` with the viscosity ratio ``kappa = eta1 / eta0``. The
circles of GHP11 figure 7 are his solution with ``eta1 = 0``. The equations used here (Roscoe's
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
  liquid's viscosity, ``mu1`` the particle's shear modulus, ``eta1`` its viscosity.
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
``sigma kappa = 5 G / 2`` and (79) reads ``G = (alpha1^2 - alpha2^2) / (5 I sin 2 theta)``.
With the viscosity ratio ``eta1 / eta0`` (called ``viscosity_ratio`` here, kappa elsewhere in
the package; not Roscoe's shear rate), ``(tau - sigma) / sigma = 2 (eta1 / eta0 - 1) / 5`` and
``s = 2 (eta1 / eta0 - 1) / (5 K)``, so theta depends on the shape and the viscosity ratio
alone. Stresses are made dimensionless by ``eta0 kappa``: ``tau_ii = (alpha_i^2 - 1) / G``.
The aspect ratios are ``omega1 = alpha2 / alpha1``, ``omega2 = alpha3 / alpha1``.

Roscoe's steady state is parameterised by ``alpha1``; :func:`roscoe_steady_state` inverts
``G(alpha1)`` by bracketing root-finding.

Where the branch ends
---------------------
For a viscosity ratio above about 2.2, (80) gives ``cos 2 theta = 1`` at a finite
``alpha1_max`` (:func:`roscoe_branch_end`) and exceeds 1 beyond it: the particle there lies
along the flow, ``sin 2 theta -> 0`` and (79) sends G to infinity. The deformation then stays
below ``alpha1_max`` at every G, and the steady states of large G crowd against it; beyond it
Roscoe's equations have no steady state.

Rheology
--------
Roscoe's own viscosity formulas are not part of the transcription, so the rheology returned is
GHP11 (4.18) evaluated on Roscoe's state: in the particle's axes the tank-treading material has
``D_12 = nu C`` and ``W_12 = nu B`` (all other components of ``D^p`` zero),
``Xi = tau + 2 (eta1 / eta0 - 1) D^p`` (the particle's stress, elastic and viscous, against the
fluid's ``2 D^p``) is rotated back by theta, and ``mu' = Xi_12 / (2 D0_12)``, ``N1``, ``N2`` as
in (5.6), (5.7).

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

__all__ = ["RoscoeState", "roscoe_branch_end", "roscoe_curve", "roscoe_from_alpha1",
           "roscoe_integrals", "roscoe_steady_state"]

_H = 0.2
_U = np.arange(-225, 226) * _H  # u = log(l) in [-45, 45]
_LAM = np.exp(_U)

#: Largest alpha1 searched when inverting G(alpha1).
ALPHA1_MAX = 1e3


@dataclasses.dataclass(frozen=True)
class RoscoeState:
    """Roscoe's steady state, in the model's dimensionless terms.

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
    viscosity_ratio : float
        ``eta1 / eta0``, the solid's viscosity over the liquid's.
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
    viscosity_ratio: float = 0.0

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


def _cos_2theta(alpha1: float, viscosity_ratio: float):
    """(80): ``cos 2 theta`` at ``alpha1``, with the shape and its factors."""
    alpha2 = _alpha2_of(alpha1)
    alpha3 = 1.0 / (alpha1 * alpha2)
    i_factor, j_factor, k_factor = _shape_factors(alpha1, alpha2, alpha3)
    p, m = alpha1**2 + alpha2**2, alpha1**2 - alpha2**2
    r = m / p
    big_b = p / (2.0 * alpha1 * alpha2)
    big_c = m / (2.0 * alpha1 * alpha2)
    s = 2.0 * (viscosity_ratio - 1.0) / (5.0 * k_factor)  # (tau - sigma) / (K sigma), (62)
    cos2t = r * (1.0 + s * big_b**2) / (1.0 + s * big_c**2)
    return cos2t, (alpha2, alpha3, i_factor, j_factor, k_factor, m, r, big_b, big_c)


def _checked_ratio(viscosity_ratio) -> float:
    return checks.viscosity_ratio(viscosity_ratio)


#: Step in ``log(alpha1 - 1)`` of the scan for the end of the branch.
_END_SCAN_STEP = 0.25


@functools.lru_cache(maxsize=256)
def _branch_end(viscosity_ratio: float) -> float:
    """``alpha1`` where (80) first reaches ``cos 2 theta = 1``, or ``inf`` below ALPHA1_MAX.

    Only a viscosity ratio above 1 can end the branch: with ``s <= 0`` in (80),
    ``cos 2 theta < r < 1``. Above 1, ``cos 2 theta - 1`` is scanned on a grid in
    ``log(alpha1 - 1)``; the first clear crossing (above rounding; for ratios below about 2.05
    ``cos 2 theta`` tends to 1 from below as the particle grows slender, and rounding alone
    can reach 1) is refined by Brent's method. Beyond a crossing it stays above 1.
    """
    if viscosity_ratio <= 1.0:
        return math.inf

    def excess(log_e):
        return _cos_2theta(1.0 + math.exp(log_e), viscosity_ratio)[0] - 1.0

    lo = math.log(1e-8)
    e_lo = excess(lo)
    if e_lo >= 0.0:
        return 1.0
    top = math.log(ALPHA1_MAX - 1.0)
    while lo < top:
        hi = min(lo + _END_SCAN_STEP, top)
        e_hi = excess(hi)
        if e_hi > 64.0 * np.finfo(float).eps:
            return 1.0 + math.exp(brentq(excess, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200))
        lo = hi
    return math.inf


def roscoe_branch_end(viscosity_ratio: float) -> float:
    """The largest ``alpha1`` of Roscoe's steady states at a viscosity ratio (``inf`` if none).

    Where (80) reaches ``cos 2 theta = 1`` (the particle along the flow, G infinite): beyond it
    there is no steady state. ``inf`` when that does not happen below :data:`ALPHA1_MAX`
    (viscosity ratios below about 2.2).
    """
    return _branch_end(_checked_ratio(viscosity_ratio))


def roscoe_from_alpha1(alpha1: float, viscosity_ratio: float = 0.0) -> RoscoeState:
    """Roscoe's steady state for a given long semi-axis ``alpha1 > 1``.

    Parameters
    ----------
    alpha1 : float
        Long in-plane semi-axis of the deformed unit sphere, > 1.
    viscosity_ratio : float
        ``eta1 / eta0`` >= 0, the solid's viscosity over the liquid's (0: elastic).

    Returns
    -------
    RoscoeState
        With ``G`` from (79).

    Raises
    ------
    RuntimeError
        Beyond the end of the branch (:func:`roscoe_branch_end`), where (80) has no solution.
    """
    alpha1 = checks.finite_float(alpha1, "alpha1")
    if not alpha1 > 1.0:
        raise ValueError(f"alpha1: must be > 1 (the long axis of a deformed sphere), got {alpha1}")
    kappa = _checked_ratio(viscosity_ratio)
    cos2t, (alpha2, alpha3, i_factor, j_factor, k_factor, m, r, big_b, big_c) = _cos_2theta(
        alpha1, kappa)
    if not -1.0 <= cos2t < 1.0:  # cos 2 theta = 1: the end of the branch, G infinite
        raise RuntimeError(f"roscoe: (80) gives cos 2 theta >= 1 for alpha1 = {alpha1:g} "
                           f"(at or beyond the end of the steady branch at viscosity ratio "
                           f"{kappa:g})")
    theta = 0.5 * math.acos(cos2t)
    sin2t = math.sin(2.0 * theta)
    G = m / (5.0 * i_factor * sin2t)  # (79) with sigma kappa = 5 G / 2
    nu = 0.5 * big_b * (1.0 - r * cos2t)  # (41), per unit shear rate
    d12, w12 = nu * big_c, nu * big_b
    tau = (np.array([alpha1, alpha2, alpha3]) ** 2 - 1.0) / G
    xi = np.diag(tau)
    xi[0, 1] = xi[1, 0] = 2.0 * (kappa - 1.0) * d12  # Xi = tau + 2 (kappa - 1) D^p
    q = np.array([[math.cos(theta), -math.sin(theta), 0.0],
                  [math.sin(theta), math.cos(theta), 0.0], [0.0, 0.0, 1.0]])
    xi_lab = q @ xi @ q.T
    return RoscoeState(
        G=G, alpha1=alpha1, alpha2=alpha2, alpha3=alpha3, omega1=alpha2 / alpha1,
        omega2=alpha3 / alpha1, theta=theta, D=(alpha1 - alpha2) / (alpha1 + alpha2),
        tau_aa=float(tau[0]), tau_bb=float(tau[1]), tau_cc=float(tau[2]), nu=nu, D12=d12,
        W12=w12, mu_int=float(xi_lab[0, 1]),  # D0_12 = 1/2 in unit shear
        N1=float(xi_lab[0, 0] - xi_lab[1, 1]), N2=float(xi_lab[1, 1] - xi_lab[2, 2]),
        I=i_factor, J=j_factor, K=k_factor, viscosity_ratio=kappa,
    )


def roscoe_steady_state(G: float, viscosity_ratio: float = 0.0) -> RoscoeState:
    """Roscoe's steady state at a given G and viscosity ratio, in simple shear.

    Inverts ``G(alpha1)`` of (78)-(80) by Brent's method on ``log(alpha1 - 1)``, after
    bracketing from the small-deformation estimate ``alpha1 ~ 1 + 1.25 G``; where the branch
    ends at a finite ``alpha1`` (:func:`roscoe_branch_end`), G grows without bound towards it,
    and the bracket is kept below it.

    Parameters
    ----------
    G : float
        ``mu_f rate / eta_s`` (2.13), > 0.
    viscosity_ratio : float
        ``eta1 / eta0`` >= 0, the solid's viscosity over the liquid's (the package's kappa).

    Returns
    -------
    RoscoeState
    """
    G = checks.positive_float(G, "G")
    kappa = _checked_ratio(viscosity_ratio)
    end = _branch_end(kappa)
    log_end = math.log(end - 1.0) if math.isfinite(end) else math.log(ALPHA1_MAX - 1.0)

    def f(log_e):
        return roscoe_from_alpha1(1.0 + math.exp(log_e), kappa).G - G

    lo = min(math.log(min(1.25 * G, 0.5)), log_end - 1.0)
    f_lo = f(lo)
    while f_lo > 0.0:
        lo -= 1.0
        if lo < math.log(1e-8):
            raise RuntimeError(f"roscoe: G = {G:g} is below the reach of the solution")
        f_lo = f(lo)
    if f_lo == 0.0:
        return roscoe_from_alpha1(1.0 + math.exp(lo), kappa)
    hi = lo
    while True:
        step = 0.5
        nxt = hi + step
        if nxt >= log_end:
            # Approach the end of the branch (G -> inf there) in ever smaller steps.
            nxt = hi + 0.5 * (log_end - hi)
            if log_end - nxt < 1e-14 * max(1.0, abs(log_end)):
                raise RuntimeError(f"roscoe: no steady state found for G = {G:g} at viscosity "
                                   f"ratio {kappa:g} (the branch ends at alpha1 = {end:.6g})")
        try:
            f_hi = f(nxt)
        except RuntimeError:  # rounding put (80) just past the end
            log_end = nxt
            continue
        if f_hi >= 0.0:
            hi = nxt
            break
        lo = hi = nxt
        if not math.isfinite(end) and hi > math.log(ALPHA1_MAX - 1.0):
            raise RuntimeError(f"roscoe: no steady state found for G = {G:g}")
    log_e = brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
    return roscoe_from_alpha1(1.0 + math.exp(log_e), kappa)


def roscoe_curve(G_values, viscosity_ratio: float = 0.0) -> pd.DataFrame:
    """Roscoe's steady states for several G, one row each (columns: :class:`RoscoeState`)."""
    values = np.asarray(G_values, dtype=float).reshape(-1)
    kappa = _checked_ratio(viscosity_ratio)
    return pd.DataFrame([roscoe_steady_state(float(g), kappa).as_dict() for g in values])
