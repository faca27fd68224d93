"""Steady states of an initially round particle, solved directly by Newton's method.

Gao, Hu & Ponte Castañeda (J. Fluid Mech. 687, 2011), section 4.2: at a steady state the
particle is a fixed ellipsoid through which its material tank-treads. For an initially
stress-free sphere (circle) of unit volume the steady state follows from

* (4.5)  ``D_11 = D_22 (= D_33) = 0`` in the particle's principal axes,
* (4.6)  ``W_12 = ((1 + omega1^2) / (1 - omega1^2)) D_12`` (and its 23, 31 analogues, which
  vanish identically for the flows treated here),
* (4.7)  ``tau_12 = tau_13 = tau_23 = 0`` in the principal axes,
* (4.9)  ``G tau_11 = a^2 - 1, G tau_22 = b^2 - 1, G tau_33 = c^2 - 1`` with semi-axes
  ``a = (omega1 omega2)^(-1/3), b = omega1 a, c = omega2 a`` (``abc = 1``); these are the
  paper's ``(omega1 omega2)^(-2/3) - 1``, ``omega1^(4/3) omega2^(-2/3) - 1``,
  ``omega2^(4/3) omega1^(-2/3) - 1``. In 2-D, (4.10): ``G tau_11 = 1/omega - 1 = a^2 - 1``,
  ``G tau_22 = omega - 1 = b^2 - 1`` with ``ab = 1``. (The neo-Hookean stress is
  ``(B - I) / G`` and, starting from the unit sphere, the left Cauchy-Green tensor B equals the
  shape tensor ``A = diag(a^2, b^2, c^2)``; (4.7) makes both diagonal in the same axes.)

with ``D^p`` and ``W^p`` from (3.19), (3.20): ``D^p = (I - 2P)^-1 (D0 - P tau)``,
``W^p = W0 - R (tau - 2 D^p)``, P and R the shape tensors (3.17) of the ellipsoid in its
principal axes (:func:`softparticles.shape_tensors`).

Viscous and finitely extensible particles (``../shared/notes/extensions.md``): the kinematic
conditions (4.5)-(4.7) and the state (4.9)/(4.10) are the same, since the state's
``tau = (B - I) / G`` still evolves by (4.4); only the polarization changes. A Kelvin-Voigt
particle of viscosity ratio kappa has ``Xi = tau_e + 2 (kappa - 1) D^p``, so
``(I + 2 (kappa - 1) P) D^p = D0 - P tau_e`` and ``W^p = W0 - R Xi``; the elastic stress
``tau_e`` is the material's (``tau`` itself for the neo-Hookean solid, ``f tau`` with
``f = Jm / (Jm - (I1 - 3))`` for Gent's). In extension, where ``D^p = 0`` at a steady state,
this is ``P tau_e = D0``, which does not involve kappa. The unknowns are ``log omega1``,
``log omega2`` and the in-plane angle ``theta`` of axis a from x1 (towards x2); the spin
condition is used in the regular form ``(1 - omega1^2) W_12 - (1 + omega1^2) D_12 = 0``, so the
nearly round particles of small G are no special case. The Jacobian is by central differences;
each Newton step is damped by a backtracking line search on the residual.

Flows: any velocity gradient that leaves the x3 direction alone (``L0[2, :2] = L0[:2, 2] = 0``:
simple shear, the ``"mixed"`` flows, planar, uniaxial and biaxial extension, and every 2-D
flow). By symmetry the steady particle then has axis c along x3 and a, b in the x1-x2 plane,
which is what the unknowns assume. Other 3-D flows raise ``NotImplementedError``.

Lab-frame rheology from (4.18), (5.6), (5.7): ``Xi = tau_e + 2 (kappa - 1) D^p`` rotated back
by theta, ``mu' = Xi_12 / (2 D0_12)``, ``N1 = Xi_11 - Xi_22``, ``N2 = Xi_22 - Xi_33``.
:func:`neutral_G` finds the G at which ``mu'`` changes sign.

Accuracy: the solutions are correct to ~1e-13 for moderate G (checked against the closed forms
(5.1)-(5.8) in 2-D and Roscoe's 1967 solution in 3-D). In simple shear the problem becomes
ill-conditioned as the particle grows slender (3-D: Jacobian condition number ~1e2 at G = 2,
~2e4 at G = 5, where b/a ~ 5e-4), and rounding in the residual then limits the aspect ratios to
a relative accuracy of about 1e-12 at G = 3 and 1e-9 at G = 5.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from . import checks
from .flows import resolve_flow
from .tensors import shape_tensors

__all__ = ["ContinuationError", "SteadyBranchWarning", "SteadyState", "neutral_G", "steady_state",
           "steady_state_curve"]

#: Central-difference step of the Jacobian (in log omega and theta).
FD_STEP = 1e-6
#: Newton stops once the residual is below ``tol`` and the last step below this.
STEP_TOL = 1e-9
#: Largest Newton step in each unknown (log omega, theta in radians).
MAX_STEP = 0.5
#: Largest continuation step, as a factor in G.
MAX_G_FACTOR = 1.5
#: Continuation gives up when its step in log G falls below this.
MIN_LOG_G_STEP = 1e-7
#: ... or after this many Newton solves between two requested G.
MAX_CONTINUATION_SOLVES = 400
#: Newton iterations per continuation step (a good predictor needs fewer than 10).
CONTINUATION_MAX_ITER = 20
#: Aspect ratios beyond exp(-+ this) count as "stretched without bound" (no steady state).
LOG_OMEGA_MAX = 25.0
#: Below this G the linearised theory is a good enough first guess.
SMALL_G = 0.05
#: Scalar fields of :class:`SteadyState`, in the order of :func:`steady_state_curve`'s columns.
SCALAR_FIELDS = (
    "G", "omega1", "omega2", "theta", "a", "b", "c", "D", "tau_aa", "tau_bb", "tau_cc",
    "tau_11", "tau_22", "tau_33", "tau_12", "D12", "W12", "nu", "mu_int", "N1", "N2",
    "iterations", "residual",
)


class Particle(NamedTuple):
    """The particle's constitution: viscosity ratio and material (checked by :func:`_particle`)."""

    viscosity_ratio: float
    material: int  # codes.MATERIAL_*
    Jm: float  # inf unless Gent

    @property
    def contrast(self) -> float:
        """``2 (kappa - 1)``: the factor of ``D^p`` in ``Xi`` and of P in (3.19)."""
        return 2.0 * (self.viscosity_ratio - 1.0)

    @property
    def label(self) -> str:
        from .codes import MATERIAL_LABELS

        return MATERIAL_LABELS[self.material]


def _particle(viscosity_ratio=0.0, material="neo_hookean", Jm=None) -> Particle:
    """The checked :class:`Particle` of the public arguments (errors name the argument)."""
    kappa = checks.viscosity_ratio(viscosity_ratio)
    code, jm = checks.material(material, Jm)
    return Particle(kappa, code, jm)


#: The seed paper's particle: purely elastic, neo-Hookean.
SEED_PARTICLE = Particle(0.0, 0, math.inf)


class ContinuationError(RuntimeError):
    """Continuation in G found no steady state beyond ``G_reached`` (the last G solved)."""

    def __init__(self, message: str, G_reached: float):
        super().__init__(message)
        self.G_reached = G_reached


class SteadyBranchWarning(UserWarning):
    """:func:`steady_state_curve` found no steady state from some G on (NaN rows from there)."""


@dataclasses.dataclass(frozen=True)
class SteadyState:
    """A steady state of an initially round particle (see :func:`steady_state`).

    Attributes
    ----------
    G : float
        ``mu_f rate / eta_s`` (2.13).
    dim : int
        2 or 3.
    omega1, omega2 : float
        Aspect ratios ``b/a`` and ``c/a`` (4.1); ``omega2`` is NaN in 2-D.
    theta : float
        Angle of axis a from x1 towards x2 (radians), in (-pi/2, pi/2].
    a, b, c : float
        Semi-axes of the unit-volume particle (``abc = 1``; 2-D: ``ab = 1``, c NaN). Axis c lies
        along x3.
    D : float
        Deformation number ``(a - b) / (a + b)`` (5.5).
    tau_aa, tau_bb, tau_cc : float
        Principal elastic stresses: (4.9) / (4.10) for the neo-Hookean material, times the Gent
        factor ``Jm / (Jm - (I1 - 3))``; the shear stresses vanish (4.7).
    tau_11, tau_22, tau_33, tau_12 : float
        The particle's elastic stress in lab axes (figure 3(b)).
    D12, W12 : float
        Particle strain rate and vorticity off-diagonals in the principal axes ((5.3) in 2-D).
    nu : float
        Tank-treading angular frequency of the material, ``W12 = nu (a^2 + b^2) / (2ab)``
        and ``D12 = nu (a^2 - b^2) / (2ab)`` (positive: clockwise in the x1-x2 plane, with the
        vorticity of simple shear).
    mu_int, N1, N2 : float
        Intrinsic viscosity ``Xi_12 / (2 D0_12)`` (NaN without shear rate) and normal stress
        differences ``Xi_11 - Xi_22``, ``Xi_22 - Xi_33`` (NaN in 2-D), lab axes, (4.18), (5.6),
        (5.7).
    iterations : int
        Newton iterations used.
    residual : float
        Max-norm of the residual of (4.5), (4.6) at the solution.
    frame : numpy.ndarray
        3x3 rotation whose columns are the directions of a, b, c.
    strain_rate, vorticity : numpy.ndarray
        ``D^p`` and ``W^p`` in the principal axes (3x3; zero third row/column in 2-D).
    xi : numpy.ndarray
        ``Xi = tau_e + 2 (kappa - 1) D^p`` in lab axes (3x3).
    velocity_gradient : numpy.ndarray
        The far-field ``L0`` (3x3, lab axes).
    viscosity_ratio : float
        The particle's viscosity ratio kappa.
    material : str
        ``"neo_hookean"`` or ``"gent"``.
    Jm : float
        The Gent extensibility (``inf`` for the neo-Hookean material).
    """

    G: float
    dim: int
    omega1: float
    omega2: float
    theta: float
    a: float
    b: float
    c: float
    D: float
    tau_aa: float
    tau_bb: float
    tau_cc: float
    tau_11: float
    tau_22: float
    tau_33: float
    tau_12: float
    D12: float
    W12: float
    nu: float
    mu_int: float
    N1: float
    N2: float
    iterations: int
    residual: float
    frame: np.ndarray = dataclasses.field(repr=False)
    strain_rate: np.ndarray = dataclasses.field(repr=False)
    vorticity: np.ndarray = dataclasses.field(repr=False)
    xi: np.ndarray = dataclasses.field(repr=False)
    velocity_gradient: np.ndarray = dataclasses.field(repr=False)
    viscosity_ratio: float = 0.0
    material: str = "neo_hookean"
    Jm: float = math.inf

    def as_dict(self) -> dict:
        """The scalar fields as a dict (the columns of :func:`steady_state_curve`)."""
        return {name: getattr(self, name) for name in SCALAR_FIELDS}

    @property
    def unknowns(self) -> tuple:
        """``(omega1, omega2, theta)`` (3-D) or ``(omega1, theta)`` (2-D), usable as a guess."""
        if self.dim == 2:
            return (self.omega1, self.theta)
        return (self.omega1, self.omega2, self.theta)


# --------------------------------------------------------------------------------------------
# The steady equations
# --------------------------------------------------------------------------------------------


def _rotation(theta: float) -> np.ndarray:
    ct, st = math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])


def _log_axes(x: np.ndarray, dim: int) -> np.ndarray:
    """Logarithms of the unit-volume semi-axes from ``x = (log omega1[, log omega2], theta)``."""
    if dim == 2:
        log_a = -0.5 * x[0]  # ab = 1, b = omega a
        return np.array([log_a, log_a + x[0]])
    log_a = -(x[0] + x[1]) / 3.0  # abc = 1
    return np.array([log_a, log_a + x[0], log_a + x[1]])


def _fields(x: np.ndarray, G: float, l0: np.ndarray, dim: int, particle: Particle):
    """Principal-frame fields of the candidate steady state ``x``.

    Returns the semi-axes, the frame Q (columns = axes' directions), the elastic stress of
    ``tau`` (4.9)/(4.10), the principal-frame ``D0``, ``D^p`` (3.19) and ``W^p`` (3.16), (3.20),
    as dim x dim arrays.
    """
    log_axes = _log_axes(x, dim)
    axes = np.exp(log_axes)
    q = _rotation(x[-1])[:dim, :dim]
    lp = q.T @ l0[:dim, :dim] @ q  # far-field gradient in the principal axes, cf. (A 2)
    d0 = 0.5 * (lp + lp.T)
    w0 = 0.5 * (lp - lp.T)
    tau = np.diag(np.expm1(2.0 * log_axes) / G)  # (4.9), (4.10): G tau_ii = a_i^2 - 1
    tau_e = _elastic_stress(G, l0, tau, dim, particle)
    big_p, big_r = shape_tensors(axes)
    n = dim * dim
    contrast = particle.contrast  # 2 (kappa - 1), exactly -2 at kappa = 0
    lhs = np.eye(n) + contrast * big_p.reshape(n, n)
    rhs = d0 - np.einsum("ijkl,kl->ij", big_p, tau_e)
    d = np.linalg.solve(lhs, rhs.reshape(n)).reshape(dim, dim)
    d = 0.5 * (d + d.T)
    xi = tau_e + contrast * d
    w = w0 - np.einsum("ijkl,kl->ij", big_r, xi)
    return axes, q, tau_e, d0, d, w


def _elastic_stress(G, l0, tau, dim, particle: Particle):
    """The material's elastic stress of the state's ``tau = (B - I)/G`` (``kernels.model``).

    NaN at and beyond the Gent extensibility limit, so that Newton's line search backs off.
    """
    from .kernels.model.materials import MATERIALS
    from .kernels.model.params import pack_params

    full = np.zeros((3, 3))
    full[:dim, :dim] = tau
    out = np.empty((3, 3))
    MATERIALS[particle.material].stress_3d(
        pack_params(G, l0, particle.viscosity_ratio, particle.Jm), full, out)
    return out[:dim, :dim]


def _residual(x: np.ndarray, G: float, l0: np.ndarray, dim: int,
              particle: Particle) -> np.ndarray:
    """(4.5) and the regular form of (4.6) at ``x`` (inf beyond :data:`LOG_OMEGA_MAX`)."""
    if np.any(np.abs(x[:-1]) > LOG_OMEGA_MAX):
        return np.full(dim, np.inf)
    axes, _, _, _, d, w = _fields(x, G, l0, dim, particle)
    w1 = (axes[1] / axes[0]) ** 2
    spin = (1.0 - w1) * w[0, 1] - (1.0 + w1) * d[0, 1]
    if dim == 2:
        return np.array([d[0, 0], spin])
    return np.array([d[0, 0], d[1, 1], spin])


def _jacobian(x: np.ndarray, G: float, l0: np.ndarray, dim: int,
              particle: Particle) -> np.ndarray:
    n = x.size
    jac = np.empty((n, n))
    for k in range(n):
        step = np.zeros(n)
        step[k] = FD_STEP
        jac[:, k] = (_residual(x + step, G, l0, dim, particle)
                     - _residual(x - step, G, l0, dim, particle)) / (
            2.0 * FD_STEP
        )
    return jac


def _newton(x0, G, l0, dim, particle, tol, max_iter):
    """Damped Newton iteration; returns ``(x, iterations, residual)`` or raises RuntimeError."""
    x = np.array(x0, dtype=float)
    r = _residual(x, G, l0, dim, particle)
    norm = float(np.max(np.abs(r)))
    if not np.isfinite(norm):
        raise RuntimeError(f"steady_state: the residual is not finite at the guess (G = {G:g})")
    below_tol = norm <= tol
    for it in range(1, max_iter + 1):
        jac = _jacobian(x, G, l0, dim, particle)
        try:
            dx = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            raise RuntimeError(
                f"steady_state: singular Jacobian of (4.5)-(4.6) at G = {G:g} after {it - 1} "
                "Newton iterations (no isolated steady state near the guess)"
            ) from None
        biggest = float(np.max(np.abs(dx)))
        if biggest > MAX_STEP:
            dx *= MAX_STEP / biggest
        lam = 1.0
        while True:
            x_new = x + lam * dx
            r_new = _residual(x_new, G, l0, dim, particle)
            norm_new = float(np.max(np.abs(r_new)))
            if np.isfinite(norm_new) and (norm_new <= (1.0 - 1e-4 * lam) * norm
                                          or norm_new <= tol):
                break
            lam *= 0.5
            if lam < 1e-4:
                if norm <= tol:  # already converged; the step is below rounding
                    return x, it, norm
                raise RuntimeError(
                    f"steady_state: Newton did not converge at G = {G:g}: the line search "
                    f"failed after {it} iterations with residual {norm:.3g} (no steady "
                    "state near the guess)"
                )
        x, r, norm = x_new, r_new, norm_new
        # Converged: residual below tol, and either the step was negligible or this was
        # already a polishing step taken from below tol (near a fold, where the Jacobian is
        # nearly singular, the steps need not shrink below STEP_TOL at rounding level).
        if norm <= tol and (below_tol or lam * float(np.max(np.abs(dx))) <= STEP_TOL):
            return x, it, norm
        below_tol = norm <= tol
    raise RuntimeError(
        f"steady_state: Newton did not converge at G = {G:g} in {max_iter} iterations "
        f"(residual {norm:.3g}, tol {tol:g})"
    )


def _result(x, G, l0, dim, particle, iterations, residual) -> SteadyState:
    axes, _, tau, _, d, w = _fields(x, G, l0, dim, particle)
    nan = math.nan
    full = np.zeros((3, 3))

    def embed(m):
        out = full.copy()
        out[:dim, :dim] = m
        return out

    frame = _rotation(float(x[-1]))
    tau3, d3, w3 = embed(tau), embed(d), embed(w)
    xi_lab = frame @ (tau3 + particle.contrast * d3) @ frame.T
    tau_lab = frame @ tau3 @ frame.T
    d0_lab = 0.5 * (l0 + l0.T)
    a, b = float(axes[0]), float(axes[1])
    c = float(axes[2]) if dim == 3 else nan
    # Tank-treading: in the principal axes L12 = nu a/b, L21 = -nu b/a (given (4.5), (4.6)).
    nu = 2.0 * a * b * float(w[0, 1]) / (a * a + b * b)
    theta = (float(x[-1]) + 0.5 * math.pi) % math.pi - 0.5 * math.pi
    if theta == -0.5 * math.pi:
        theta = 0.5 * math.pi
    if theta != float(x[-1]):
        frame = _rotation(theta)  # same axes, a and b reversed in sign
    return SteadyState(
        G=G, dim=dim, omega1=b / a, omega2=c / a if dim == 3 else nan, theta=theta,
        a=a, b=b, c=c, D=(a - b) / (a + b),
        tau_aa=float(tau[0, 0]), tau_bb=float(tau[1, 1]),
        tau_cc=float(tau[2, 2]) if dim == 3 else nan,
        tau_11=float(tau_lab[0, 0]), tau_22=float(tau_lab[1, 1]),
        tau_33=float(tau_lab[2, 2]) if dim == 3 else nan, tau_12=float(tau_lab[0, 1]),
        D12=float(d[0, 1]), W12=float(w[0, 1]), nu=nu,
        mu_int=float(xi_lab[0, 1] / (2.0 * d0_lab[0, 1])) if d0_lab[0, 1] != 0.0 else nan,
        N1=float(xi_lab[0, 0] - xi_lab[1, 1]),
        N2=float(xi_lab[1, 1] - xi_lab[2, 2]) if dim == 3 else nan,
        iterations=int(iterations), residual=float(residual),
        frame=frame, strain_rate=d3, vorticity=w3, xi=xi_lab, velocity_gradient=l0.copy(),
        viscosity_ratio=particle.viscosity_ratio, material=particle.label, Jm=particle.Jm,
    )


# --------------------------------------------------------------------------------------------
# Arguments, first guesses
# --------------------------------------------------------------------------------------------


def _flow(flow, lam, velocity_gradient, dim) -> np.ndarray:
    l0 = resolve_flow(flow, lam, velocity_gradient, dim)
    what = "velocity_gradient" if velocity_gradient is not None else f"flow {flow!r}"
    if dim == 3 and (np.any(l0[2, :2] != 0.0) or np.any(l0[:2, 2] != 0.0)):
        raise NotImplementedError(
            f"steady_state: {what} couples x3 to the x1-x2 plane; steady states are "
            "implemented for flows that leave x3 alone (shear, mixed, planar/uniaxial/biaxial "
            "extension), where the particle's axis c lies along x3"
        )
    d0 = 0.5 * (l0 + l0.T)
    if not np.any(d0):
        raise ValueError(
            f"steady_state: {what} is a solid-body rotation (no strain rate); the particle stays "
            "a rotating sphere and (4.5)-(4.6) do not determine an orientation"
        )
    return l0


def _linear_guess(G: float, l0: np.ndarray, dim: int) -> np.ndarray:
    """First guess at small G from the linearised theory.

    A nearly rigid particle has ``D^p ~ 0``, hence ``P tau = D0``: ``tau = 5 D0`` (3-D,
    ``P = K/5``) or ``4 D0`` (2-D, ``P = K/4``), and the shape ``A = I + G tau`` (4.9).
    """
    d0 = 0.5 * (l0 + l0.T)
    k = 5.0 if dim == 3 else 4.0
    g = min(G, 0.5 / (k * max(1e-300, float(np.max(np.abs(d0))))))  # keep A positive
    block = np.eye(2) + g * k * d0[:2, :2]
    vals, vecs = np.linalg.eigh(block)
    a2, b2 = vals[1], vals[0]
    theta = math.atan2(vecs[1, 1], vecs[0, 1])
    theta = (theta + 0.5 * math.pi) % math.pi - 0.5 * math.pi
    if dim == 2:
        return np.array([0.5 * math.log(b2 / a2), theta])
    c2 = 1.0 + g * k * d0[2, 2]
    return np.array([0.5 * math.log(b2 / a2), 0.5 * math.log(c2 / a2), theta])


def _is_simple_shear(l0: np.ndarray) -> bool:
    ref = np.zeros((3, 3))
    ref[0, 1] = 1.0
    return bool(np.array_equal(l0, ref))


def _closed_form_guess_2d(G: float) -> np.ndarray:
    """The 2-D simple-shear steady state (5.1) as a first guess.

    ``omega = (sqrt(1 + G^2) - G)^2``, ``theta = arctan(1/G) / 2``.
    """
    s = math.hypot(1.0, G)
    return np.array([2.0 * math.log(s - G) if G < 1e8 else -2.0 * math.log(2.0 * G),
                     0.5 * math.atan(1.0 / G)])


def _guess_vector(guess, dim: int) -> np.ndarray:
    if isinstance(guess, SteadyState):
        if guess.dim != dim:
            raise ValueError(f"guess: a {guess.dim}-D steady state cannot seed dim={dim}")
        vals = guess.unknowns
    elif isinstance(guess, dict):
        keys = ("omega1", "theta") if dim == 2 else ("omega1", "omega2", "theta")
        try:
            vals = tuple(guess[k] for k in keys)
        except KeyError as exc:
            raise ValueError(f"guess: missing {exc.args[0]!r}") from None
    else:
        vals = tuple(np.asarray(guess, dtype=float).reshape(-1))
    n = dim
    if len(vals) != n:
        what = "(omega1, theta)" if dim == 2 else "(omega1, omega2, theta)"
        raise ValueError(f"guess: expected {what}, got {len(vals)} values")
    vals = np.asarray(vals, dtype=float)
    if not np.all(np.isfinite(vals)) or np.any(vals[:-1] <= 0.0):
        raise ValueError(f"guess: aspect ratios must be finite and > 0, got {vals.tolist()}")
    return np.concatenate([np.log(vals[:-1]), vals[-1:]])


def _check_numerics(tol, max_iter):
    tol = checks.positive_float(tol, "tol")
    max_iter = checks.positive_int(max_iter, "max_iter")
    return tol, max_iter


# --------------------------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------------------------


def steady_state(G, flow="shear", dim=3, lam=None, velocity_gradient=None, guess=None,
                 tol=1e-12, max_iter=50, *, viscosity_ratio=0.0, material="neo_hookean",
                 Jm=None) -> SteadyState:
    """Steady state of an initially stress-free sphere (circle) by Newton's method.

    Solves (4.5), (4.6) with (4.7), (4.9) (3-D) or (4.10) (2-D) for the aspect ratios and the
    in-plane orientation; see the module docstring for the formulation (also for viscous and
    Gent particles).

    Parameters
    ----------
    G : float
        ``mu_f rate / eta_s`` (2.13), > 0.
    flow : str
        Named flow at unit rate (as in :func:`softparticles.simulate`): ``"shear"``,
        ``"mixed"`` (needs ``lam``), ``"planar_extension"``, ``"uniaxial_extension"``,
        ``"biaxial_extension"``.
    dim : int
        3 (sphere) or 2 (circular cylinder in the x1-x2 plane).
    lam : float, optional
        Flow-type parameter of ``"mixed"``.
    velocity_gradient : array_like, optional
        Any traceless ``L0`` instead of ``flow``; in 3-D it must leave x3 alone
        (``L0[2, :2] = L0[:2, 2] = 0``).
    guess : SteadyState, dict or sequence, optional
        First guess ``(omega1, omega2, theta)`` (3-D) or ``(omega1, theta)`` (2-D). Without it,
        the linearised theory at small G, the closed form (5.1) for 2-D simple shear (of the
        seed's particle), and otherwise continuation in G from G = 0.05
        (:func:`steady_state_curve`).
    tol : float
        Tolerance on the max-norm of the residual of (4.5), (4.6) (units of the rate).
    max_iter : int
        Newton iterations allowed.
    viscosity_ratio : float
        kappa >= 0, the particle's (Kelvin-Voigt) viscosity over the fluid's (as in
        :func:`softparticles.simulate`); 0 is the seed paper's elastic particle.
    material : str
        ``"neo_hookean"`` or ``"gent"`` (with ``Jm``).
    Jm : float, optional
        The Gent extensibility, > 0 (``inf``: neo-Hookean); only with ``material="gent"``.

    Returns
    -------
    SteadyState

    Raises
    ------
    ValueError
        Bad arguments (message starting with the argument's name), or a solid-body rotation.
    NotImplementedError
        A 3-D flow that couples x3 to the x1-x2 plane.
    RuntimeError
        Newton's method did not converge (no steady state near the guess; in extension above a
        critical G there is none); :class:`ContinuationError` if the continuation from small G
        stalls.
    """
    dim = checks.dimension(dim)
    G = checks.positive_float(G, "G")
    tol, max_iter = _check_numerics(tol, max_iter)
    particle = _particle(viscosity_ratio, material, Jm)
    l0 = _flow(flow, lam, velocity_gradient, dim)
    return _steady_state(G, l0, dim, particle, guess, tol, max_iter)


def _steady_state(G, l0, dim, particle, guess, tol, max_iter) -> SteadyState:
    """:func:`steady_state` with checked arguments."""
    if guess is not None:
        x0 = _guess_vector(guess, dim)
    elif dim == 2 and _is_simple_shear(l0) and particle == SEED_PARTICLE:
        x0 = _closed_form_guess_2d(G)
    elif G <= SMALL_G:
        x0 = _linear_guess(G, l0, dim)
    else:
        start = _solve(_linear_guess(SMALL_G, l0, dim), SMALL_G, l0, dim, particle, tol,
                       max_iter)
        return _continue(start, G, l0, dim, particle, tol, max_iter)
    return _solve(x0, G, l0, dim, particle, tol, max_iter)


def _solve(x0, G, l0, dim, particle, tol, max_iter) -> SteadyState:
    x, it, res = _newton(x0, G, l0, dim, particle, tol, max_iter)
    return _result(x, G, l0, dim, particle, it, res)


def _x_of(state: SteadyState) -> np.ndarray:
    return _guess_vector(state.unknowns, state.dim)


def _continue(state: SteadyState, G_target: float, l0, dim, particle, tol, max_iter,
              previous: SteadyState | None = None) -> SteadyState:
    """Natural-parameter continuation from ``state`` to ``G_target`` in log G.

    Steps of at most a factor :data:`MAX_G_FACTOR` in G, with a secant predictor from the
    previous two solutions. A step whose Newton iteration fails (or lands on another branch) is
    halved; the step grows again after two successes in a row. The continuation stalls, with a
    RuntimeError, when the step falls below :data:`MIN_LOG_G_STEP` or after
    :data:`MAX_CONTINUATION_SOLVES` Newton solves: beyond a fold or where the particle stretches
    without bound there is no steady state to continue to.
    """
    cur, prev = state, previous
    step = math.copysign(min(abs(math.log(G_target / cur.G)), math.log(MAX_G_FACTOR)),
                         math.log(G_target / cur.G))
    successes = 0
    last_error = ""
    for _ in range(MAX_CONTINUATION_SOLVES):
        if cur.G == G_target:
            return cur
        remaining = math.log(G_target / cur.G)
        s = math.copysign(min(abs(step), abs(remaining)), remaining)
        G_next = G_target if abs(s) >= abs(remaining) else cur.G * math.exp(s)
        x0 = _x_of(cur)
        if prev is not None and prev.G != cur.G:
            slope = (x0 - _x_of(prev)) / math.log(cur.G / prev.G)
            x0 = x0 + slope * math.log(G_next / cur.G)
        try:
            new = _solve(x0, G_next, l0, dim, particle, tol,
                         min(max_iter, CONTINUATION_MAX_ITER))
            ok = _same_branch(cur, new)
            if not ok:
                last_error = f"Newton jumped to another branch at G = {G_next:.6g}"
        except RuntimeError as exc:
            ok = False
            last_error = str(exc)
        if not ok:
            successes = 0
            step = 0.5 * s
            if abs(step) < MIN_LOG_G_STEP:
                break
            continue
        successes += 1
        if successes >= 2:
            step = math.copysign(min(2.0 * abs(s), math.log(MAX_G_FACTOR)), s)
        prev, cur = cur, new
    if cur.G == G_target:
        return cur
    raise ContinuationError(
        f"steady_state: continuation in G stalled at G = {cur.G:.8g} on the way to "
        f"G = {G_target:g}; no steady state found beyond it (last: {last_error})",
        cur.G,
    )


def _same_branch(old: SteadyState, new: SteadyState) -> bool:
    """Crude guard against Newton jumping to another solution during continuation."""
    return abs(new.theta - old.theta) < 0.5 and abs(math.log(new.omega1 / old.omega1)) < 1.0


def steady_state_curve(G_values, flow="shear", dim=3, lam=None, velocity_gradient=None,
                       guess=None, tol=1e-12, max_iter=50, *, viscosity_ratio=0.0,
                       material="neo_hookean", Jm=None) -> pd.DataFrame:
    """Steady states along a sequence of G by continuation.

    The first G is solved as by :func:`steady_state` (with ``guess`` if given); every further
    G is reached from the previous solution (secant predictor in log G, intermediate steps
    inserted and halved where Newton fails). Where no steady state is found, that G and all
    later ones get NaN and ``converged = False`` (e.g. in extension above a critical G), with a
    :class:`SteadyBranchWarning` saying where the branch ends.

    Parameters
    ----------
    G_values : array_like
        Values of G (> 0), in the order to visit (normally increasing).
    flow, dim, lam, velocity_gradient, guess, tol, max_iter, viscosity_ratio, material, Jm
        As in :func:`steady_state`.

    Returns
    -------
    pandas.DataFrame
        One row per G with the columns ``converged`` and :data:`SCALAR_FIELDS` (``G``,
        ``omega1``, ``omega2``, ``theta``, ``a``, ``b``, ``c``, ``D``, ``tau_aa``, ``tau_bb``,
        ``tau_cc``, ``tau_11``, ``tau_22``, ``tau_33``, ``tau_12``, ``D12``, ``W12``, ``nu``,
        ``mu_int``, ``N1``, ``N2``, ``iterations``, ``residual``). ``attrs``: ``dim``,
        ``velocity_gradient``, ``G_last_found`` (the last requested G solved, NaN if none),
        ``G_reached`` (the largest G the continuation solved, between requested values where
        it stalled: an estimate of a critical G from below), ``failure`` (the error message
        of the first G not found, or None), ``viscosity_ratio``, ``material`` and ``Jm``.
    """
    dim = checks.dimension(dim)
    values = np.asarray(G_values, dtype=float).reshape(-1)
    if values.size == 0:
        raise ValueError("G_values: expected at least one value")
    for g in values:
        checks.positive_float(g, "G_values")
    tol, max_iter = _check_numerics(tol, max_iter)
    particle = _particle(viscosity_ratio, material, Jm)
    l0 = _flow(flow, lam, velocity_gradient, dim)
    rows = []
    failure = None
    cur = prev = None
    G_reached = math.nan
    for g in values:
        if failure is None:
            try:
                if cur is None:
                    new = _steady_state(float(g), l0, dim, particle, guess, tol, max_iter)
                else:
                    new = _continue(cur, float(g), l0, dim, particle, tol, max_iter,
                                    previous=prev)
            except RuntimeError as exc:
                failure = f"G = {g:g}: {exc}"
                if isinstance(exc, ContinuationError):
                    G_reached = exc.G_reached
            else:
                prev, cur = cur, new
                G_reached = new.G
                rows.append({"converged": True, **new.as_dict()})
                continue
        rows.append({"converged": False, **{k: math.nan for k in SCALAR_FIELDS}, "G": float(g)})
    df = pd.DataFrame(rows, columns=["converged", *SCALAR_FIELDS])
    if failure is not None:
        _warn_branch_end(df, G_reached)
    df.attrs.update(
        dim=dim, velocity_gradient=l0.tolist(),
        G_last_found=float(cur.G) if cur is not None else math.nan, failure=failure,
        G_reached=float(G_reached), viscosity_ratio=particle.viscosity_ratio,
        material=particle.label, Jm=particle.Jm,
    )
    return df


def _warn_branch_end(df: pd.DataFrame, G_reached: float) -> None:
    """Warn that the rows from the first G without a steady state on are NaN."""
    missing = df.G[~df.converged.to_numpy()]
    first = float(missing.iloc[0])
    if df.converged.any():
        where = (f"the steady branch ends near G = {G_reached:.6g} (the largest G the "
                 f"continuation solved; the last requested G solved is "
                 f"{float(df.G[df.converged].iloc[-1]):.6g})")
    else:
        where = f"no steady state was found at the first G = {first:.6g}"
    warnings.warn(f"steady_state_curve: {where}. The {len(missing)} row(s) from G = "
                  f"{first:.6g} on are NaN with converged = False (the reason is in "
                  "attrs['failure'])", SteadyBranchWarning, stacklevel=3)


def neutral_G(dim=3, flow="shear", lam=None, bracket=(0.5, 1.5), n_scan=21, xtol=1e-13,
              tol=1e-12, *, viscosity_ratio=0.0, material="neo_hookean", Jm=None) -> float:
    """The "neutral" G at which the steady intrinsic viscosity ``mu'`` changes sign.

    GHP11 section 6: about 0.88 for a sphere, exactly 1 for a circular cylinder (5.8). The
    steady curve is scanned on ``n_scan`` points of ``bracket`` by continuation, and the sign
    change of ``mu'`` refined by Brent's method, each evaluation a Newton solve seeded by the
    neighbouring curve point.

    Parameters
    ----------
    dim : int
        3 or 2.
    flow, lam : str, float, optional
        A flow with shear rate (``"shear"`` or ``"mixed"``), as in :func:`steady_state`.
    bracket : tuple of float
        G interval to search.
    n_scan : int
        Points of the scan.
    xtol : float
        Absolute tolerance on G.
    tol : float
        Newton tolerance (see :func:`steady_state`).
    viscosity_ratio, material, Jm
        The particle, as in :func:`steady_state`.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If ``mu'`` does not change sign on the bracket.
    """
    constitution = {"viscosity_ratio": viscosity_ratio, "material": material, "Jm": Jm}
    _particle(**constitution)  # checked before any work
    lo, hi = (checks.positive_float(v, "bracket") for v in bracket)
    if not lo < hi:
        raise ValueError(f"bracket: expected (low, high) with low < high, got {bracket}")
    grid = np.linspace(lo, hi, checks.positive_int(n_scan, "n_scan"))
    curve = steady_state_curve(grid, flow=flow, dim=dim, lam=lam, tol=tol, **constitution)
    mu = curve.mu_int.to_numpy()
    change = np.nonzero(curve.converged.to_numpy()[:-1] & curve.converged.to_numpy()[1:]
                        & (np.sign(mu[:-1]) != np.sign(mu[1:])))[0]
    if change.size == 0:
        raise ValueError(f"bracket: mu' does not change sign for G in [{lo:g}, {hi:g}]")
    k = int(change[0])
    row = curve.iloc[k]
    seed = (row.omega1, row.theta) if dim == 2 else (row.omega1, row.omega2, row.theta)

    def mu_of(g):
        return steady_state(g, flow=flow, dim=dim, lam=lam, guess=seed, tol=tol,
                            **constitution).mu_int

    return float(brentq(mu_of, grid[k], grid[k + 1], xtol=xtol, rtol=4 * np.finfo(float).eps))
