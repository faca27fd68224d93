"""Slow, obvious reference implementations for testing ``softparticles``.

Everything here is plain numpy/scipy, written for clarity rather than speed, and derived
directly from the definitions in

    T. Gao, H. H. Hu & P. Ponte Castañeda, "Rheology of a suspension of elastic particles in a
    viscous shear flow", J. Fluid Mech. 687 (2011) 209-237,

referred to below as GHP11. Equation numbers are the paper's. Nothing here imports
``softparticles``; the fast kernels are tested against these functions.

Conventions
-----------
* ``L0[i, j] = du_i / dx_j`` is the uniform, traceless far-field velocity gradient;
  ``D0 = sym(L0)``, ``W0 = skew(L0)``.
* The particle is ``{x : |Z^-1 x| <= 1}`` with ``Z`` symmetric positive definite, so that
  ``Z = Q diag(a, b, c) Q^T`` and the shape tensor ``A = Z Z^T = Z^2`` satisfies
  ``{x : x^T A^-1 x <= 1}``.
* Fourth-order tensors are full ``(d, d, d, d)`` arrays and act on second-order tensors by
  double contraction over the last pair: ``(P tau)_ij = sum_pq P_ijpq tau_pq``.
* Everything is dimensionless (GHP11 section 2): lengths by the particle size, time by the
  inverse shear rate, stresses by (fluid viscosity x rate); ``G = mu_f rate / eta_s`` (2.13).
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.special import elliprd

__all__ = [
    "depolarization_integrals",
    "deviatoric_projector",
    "eshelby_tensors_3d",
    "jeffery_period",
    "rhs_deformation_gradient",
    "rigid_body_spin",
    "rotate4",
    "shape_tensors_eshelby_3d",
    "shape_tensors_quadrature_2d",
    "shape_tensors_quadrature_3d",
    "solve_reference",
    "steady_2d_shear",
]


# --------------------------------------------------------------------------------------------
# Small tensor helpers
# --------------------------------------------------------------------------------------------


def deviatoric_projector(dim: int = 3) -> np.ndarray:
    """Deviatoric projector on symmetric second-order tensors.

    ``K_ijkl = (1/2)(d_ik d_jl + d_il d_jk) - (1/dim) d_ij d_kl``, so that ``K tau`` is the
    symmetric, traceless part of ``tau``.

    Parameters
    ----------
    dim : int
        Space dimension (2 or 3).

    Returns
    -------
    numpy.ndarray
        Shape ``(dim, dim, dim, dim)``.
    """
    d = np.eye(dim)
    sym_identity = 0.5 * (np.einsum("ik,jl->ijkl", d, d) + np.einsum("il,jk->ijkl", d, d))
    return sym_identity - np.einsum("ij,kl->ijkl", d, d) / dim


def double_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Double contraction of two fourth-order tensors, ``(A:B)_ijkl = sum_mn A_ijmn B_mnkl``.

    Parameters
    ----------
    a, b : numpy.ndarray
        Shape ``(d, d, d, d)`` each.

    Returns
    -------
    numpy.ndarray
        Shape ``(d, d, d, d)``.
    """
    return np.einsum("ijmn,mnkl->ijkl", a, b)


def apply4(t4: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """Apply a fourth-order tensor to a second-order one, ``(T t)_ij = sum_pq T_ijpq t_pq``.

    Parameters
    ----------
    t4 : numpy.ndarray
        Shape ``(d, d, d, d)``.
    t2 : numpy.ndarray
        Shape ``(d, d)``.

    Returns
    -------
    numpy.ndarray
        Shape ``(d, d)``.
    """
    return np.einsum("ijpq,pq->ij", t4, t2)


def rotate4(T: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Rotate a fourth-order tensor: ``T'_ijkl = Q_ia Q_jb Q_kc Q_ld T_abcd``.

    With ``Q`` the matrix whose columns are the principal directions (as returned by
    ``numpy.linalg.eigh``), this maps components in the principal frame to the lab frame.

    Parameters
    ----------
    T : numpy.ndarray
        Shape ``(d, d, d, d)``.
    Q : numpy.ndarray
        Orthogonal matrix, shape ``(d, d)``.

    Returns
    -------
    numpy.ndarray
        Shape ``(d, d, d, d)``.
    """
    d = Q.shape[0]
    # Same as np.einsum("ia,jb,kc,ld,abcd->ijkl", Q, Q, Q, Q, T), written with the Kronecker
    # product kron(Q, Q)[(i, j), (a, b)] = Q_ia Q_jb acting on T as a (d^2, d^2) matrix.
    QQ = np.kron(Q, Q)
    return (QQ @ T.reshape(d * d, d * d) @ QQ.T).reshape(d, d, d, d)


def _symmetrise_h_t(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Build the integrated H and T tensors (3.13) from ``X_ijpq = int F_ip xi_j xi_q w``.

    ``H = X|_(ij)(pq)``, ``T = X|_[ij](pq)``:

    * ``H_ijpq = (1/4)[X_ijpq + X_jipq + X_ijqp + X_jiqp]``
    * ``T_ijpq = (1/4)[X_ijpq - X_jipq + X_ijqp - X_jiqp]``

    Since the symmetrisation is linear it commutes with the quadrature.
    """
    x_ji = np.transpose(x, (1, 0, 2, 3))  # X_jipq
    x_qp = np.transpose(x, (0, 1, 3, 2))  # X_ijqp
    x_jiqp = np.transpose(x, (1, 0, 3, 2))  # X_jiqp
    h = 0.25 * (x + x_ji + x_qp + x_jiqp)
    t = 0.25 * (x - x_ji + x_qp - x_jiqp)
    return h, t


# --------------------------------------------------------------------------------------------
# Shape tensors by brute quadrature of the definitions (3.17), (A5), (A6)
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)
def _sphere_rule(n_theta: int, n_phi: int) -> tuple[np.ndarray, np.ndarray]:
    """Product rule on the unit sphere: Gauss-Legendre in cos(theta) x trapezoid in phi.

    Returns unit vectors ``xi`` of shape ``(n_theta * n_phi, 3)`` and weights of shape
    ``(n_theta * n_phi,)`` summing to ``4 pi`` (``dS = d(cos theta) d phi``).
    """
    mu, w_mu = np.polynomial.legendre.leggauss(n_theta)
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    w_phi = np.full(n_phi, 2.0 * np.pi / n_phi)
    mu_g, phi_g = np.meshgrid(mu, phi, indexing="ij")
    sin_theta = np.sqrt(1.0 - mu_g**2)
    xi = np.stack([sin_theta * np.cos(phi_g), sin_theta * np.sin(phi_g), mu_g], axis=-1).reshape(
        -1, 3
    )
    w = np.outer(w_mu, w_phi).ravel()
    xi.setflags(write=False)
    w.setflags(write=False)
    return xi, w


def shape_tensors_quadrature_3d(
    Z: np.ndarray, n_theta: int = 128, n_phi: int = 256
) -> tuple[np.ndarray, np.ndarray]:
    """Shape tensors P and R of an ellipsoid by brute quadrature of GHP11 (3.17).

    ``P = det(Z)/(4 pi) int_{|xi|=1} H(xi) |Z xi|^-3 dS`` and
    ``R = det(Z)/(4 pi) int_{|xi|=1} T(xi) |Z xi|^-3 dS``, with ``F(xi) = I - xi xi^T`` and
    (3.13)

    * ``H_ijpq = (1/4)[F_ip xi_j xi_q + F_jp xi_i xi_q + F_iq xi_j xi_p + F_jq xi_i xi_p]``,
    * ``T_ijpq = (1/4)[F_ip xi_j xi_q - F_jp xi_i xi_q + F_iq xi_j xi_p - F_jq xi_i xi_p]``.

    The rule is a product of ``n_theta`` Gauss-Legendre nodes in ``cos(theta)`` and an
    ``n_phi``-point trapezoid rule in ``phi`` over the whole sphere. The integrand is smooth on
    the sphere, so the rule converges spectrally; the defaults give about 1e-15 for axis ratios
    up to 5 in any orientation (checked by doubling both numbers, and already ~1e-12 with half
    of them). More elongated shapes need proportionally more points (roughly
    ``n_theta ~ 25 a_max / a_min``, ``n_phi = 2 n_theta``); one call takes ~25 ms.

    Parameters
    ----------
    Z : numpy.ndarray
        Symmetric positive-definite shape tensor, shape ``(3, 3)``; the particle is
        ``{x : |Z^-1 x| <= 1}``, i.e. ``Z = Q diag(a, b, c) Q^T``.
    n_theta : int
        Number of Gauss-Legendre nodes in ``cos(theta)``.
    n_phi : int
        Number of trapezoid nodes in ``phi`` (use an even number).

    Returns
    -------
    P, R : numpy.ndarray
        Shape ``(3, 3, 3, 3)`` each, components in the same frame as ``Z``.
    """
    Z = np.asarray(Z, dtype=float)
    xi, w = _sphere_rule(int(n_theta), int(n_phi))
    z_xi = xi @ Z.T  # rows: Z xi
    weight = w * np.einsum("ni,ni->n", z_xi, z_xi) ** -1.5  # |Z xi|^-3 dS
    F = np.eye(3)[None, :, :] - np.einsum("ni,nj->nij", xi, xi)
    # X_ijpq = int F_ip xi_j xi_q |Z xi|^-3 dS
    x = np.einsum("n,nip,nj,nq->ijpq", weight, F, xi, xi)
    h, t = _symmetrise_h_t(x)
    prefactor = np.linalg.det(Z) / (4.0 * np.pi)
    return prefactor * h, prefactor * t


@functools.lru_cache(maxsize=64)
def _circle_rule(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Periodic trapezoid rule on the unit circle, with the integrand's tensor part cached.

    Returns the ``n`` unit vectors ``xi`` ``(n, 2)``, the weights ``2 pi / n`` ``(n,)`` and
    ``X[m, i, j, p, q] = F_ip(xi_m) xi_mj xi_mq`` ``(n, 2, 2, 2, 2)`` with
    ``F = I2 - xi xi^T``.
    """
    phi = 2.0 * np.pi * np.arange(n) / n
    xi = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    w = np.full(n, 2.0 * np.pi / n)
    F = np.eye(2)[None, :, :] - np.einsum("ni,nj->nij", xi, xi)
    x = np.einsum("nip,nj,nq->nijpq", F, xi, xi)
    for arr in (xi, w, x):
        arr.setflags(write=False)
    return xi, w, x


def shape_tensors_quadrature_2d(Z2: np.ndarray, n: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Two-dimensional shape tensors P and R by quadrature of GHP11 (A5), (A6).

    ``P = det(Z)/(2 pi) int_{|xi|=1} H(xi) |Z xi|^-2 ds`` and
    ``R = det(Z)/(2 pi) int_{|xi|=1} T(xi) |Z xi|^-2 ds`` over the unit circle, with the
    two-dimensional ``F(xi) = I2 - xi xi^T`` and the same H, T formulas (3.13) with indices in
    {0, 1}. The periodic trapezoid rule is spectrally accurate; the error behaves like
    ``exp(-n b/a)``, so ``n`` should exceed about ``40 a/b`` for full double precision.

    Parameters
    ----------
    Z2 : numpy.ndarray
        Symmetric positive-definite 2-D shape tensor, shape ``(2, 2)``
        (``Z2 = Q diag(a, b) Q^T``).
    n : int
        Number of trapezoid nodes.

    Returns
    -------
    P, R : numpy.ndarray
        Shape ``(2, 2, 2, 2)`` each, components in the same frame as ``Z2``.
    """
    Z2 = np.asarray(Z2, dtype=float)
    xi, w, x_nodes = _circle_rule(int(n))
    z_xi = xi @ Z2.T
    weight = w / np.einsum("ni,ni->n", z_xi, z_xi)  # |Z xi|^-2 ds
    # X_ijpq = int F_ip xi_j xi_q |Z xi|^-2 ds
    x = np.tensordot(weight, x_nodes, axes=1)
    h, t = _symmetrise_h_t(x)
    prefactor = np.linalg.det(Z2) / (2.0 * np.pi)
    return prefactor * h, prefactor * t


# --------------------------------------------------------------------------------------------
# Shape tensors via the classical Eshelby route (Mura's depolarization integrals)
# --------------------------------------------------------------------------------------------


def _mura_integral(a2: np.ndarray, extra: tuple[int, ...]) -> float:
    """``2 pi a1 a2 a3 int_0^inf ds / (prod_{k in extra} (a_k^2 + s) Delta(s))`` by ``quad``.

    The range is split at the squared semi-axes so that ``quad`` never has to resolve a
    feature much narrower than its interval (shapes with axis ratios of 1e4 occur):

    * ``[0, s1]`` (``s1`` the smallest ``a_k^2``): plain ``s``;
    * ``[s1, s2]``, ``[s2, s3]``: ``s = exp(x)``, ``ds = s dx`` (the integrand is a smooth
      combination of power laws there);
    * ``[s3, inf)``: ``s = s3 / u^2``, ``u in (0, 1]``. With ``h_k = s3 + a_k^2 u^2`` one has
      ``a_k^2 + s = h_k / u^2`` and ``ds = 2 s3 u^-3 du``, so the integrand becomes
      ``2 s3 u^(2p - 3) / prod_k h_k^(m_k)``, with ``m_k = 1/2 + (number of times k is in
      extra)`` and ``p = sum_k m_k`` (5/2 or 7/2): smooth and bounded on ``[0, 1]``.
    """
    abc = float(np.sqrt(np.prod(a2)))
    m = np.full(3, 0.5)
    for k in extra:
        m[k] += 1.0
    p = float(np.sum(m))
    prefactor = 2.0 * np.pi * abc

    def f_s(s: float) -> float:
        return prefactor * float(np.prod((a2 + s) ** -m))

    def f_log(x: float) -> float:
        s = np.exp(x)
        return f_s(s) * s

    s1, s2, s3 = np.sort(a2)

    def f_tail(u: float) -> float:
        h = s3 + a2 * u * u
        return prefactor * 2.0 * s3 * u ** (2.0 * p - 3.0) * float(np.prod(h**-m))

    # Every piece has a positive integrand and the integrals span many orders of magnitude
    # (I_33 ~ 1e-14 for c = 1e4), so only a relative tolerance is imposed (epsabs = 0).
    opts = {"epsabs": 0.0, "epsrel": 1e-13, "limit": 500}
    total = quad(f_s, 0.0, s1, **opts)[0]
    for lo, hi in ((s1, s2), (s2, s3)):
        if hi > lo:
            total += quad(f_log, np.log(lo), np.log(hi), **opts)[0]
    total += quad(f_tail, 0.0, 1.0, **opts)[0]
    return total


def depolarization_integrals(axes) -> tuple[np.ndarray, np.ndarray]:
    """Mura's depolarization integrals ``I_i`` and ``I_ij`` of an ellipsoid, by ``quad``.

    ``I_i  = 2 pi a1 a2 a3 int_0^inf ds / ((a_i^2 + s) Delta(s))``,
    ``I_ij = 2 pi a1 a2 a3 int_0^inf ds / ((a_i^2 + s)(a_j^2 + s) Delta(s))``,
    ``Delta(s) = sqrt((a1^2 + s)(a2^2 + s)(a3^2 + s))`` (Mura 1987, section 11; these feed the
    Eshelby tensor used for GHP11 (3.17), see :func:`shape_tensors_eshelby_3d`).
    Each integral is computed directly (no identities used), the infinite range being handled
    by the substitutions described in :func:`_mura_integral`, with ``epsrel = 1e-13`` and no
    absolute tolerance (so tiny integrals such as ``I_33`` of a long cylinder are still
    accurate to ~1e-13 relative). About 4 ms per call.

    Parameters
    ----------
    axes : array_like
        The three semi-axes ``(a1, a2, a3)``, any order, all positive.

    Returns
    -------
    Ii : numpy.ndarray
        ``I_i``, shape ``(3,)``.
    Iij : numpy.ndarray
        Shape ``(3, 3)``, symmetric, including the diagonal ``I_ii``.
    """
    a2 = np.asarray(axes, dtype=float) ** 2
    Ii = np.array([_mura_integral(a2, (i,)) for i in range(3)])
    Iij = np.empty((3, 3))
    for i in range(3):
        for j in range(i, 3):
            Iij[i, j] = _mura_integral(a2, (i, j))
            Iij[j, i] = Iij[i, j]
    return Ii, Iij


def depolarization_integrals_carlson(axes) -> tuple[np.ndarray, np.ndarray]:
    """Mura's integrals from Carlson's ``R_D``; fast, but cancels for nearly equal axes.

    ``I_i = (4 pi / 3) a1 a2 a3 R_D(a_j^2, a_k^2, a_i^2)`` ({i, j, k} distinct),
    ``I_ij = (I_j - I_i) / (a_i^2 - a_j^2)`` for ``i != j`` and, from Mura's identity
    ``3 I_ii + sum_{j != i} I_ij = 4 pi / a_i^2`` (Mura 1987, (11.19)), the diagonal
    ``I_ii = (4 pi / a_i^2 - sum_{j != i} I_ij) / 3``. (The identity
    ``3 I_ii + sum_{j != i} I_ij = 3 I_i / a_i^2`` sometimes quoted is wrong; the correct
    companion is ``3 a_i^2 I_ii + sum_{j != i} a_j^2 I_ij = 3 I_i``.)

    The off-diagonal formula loses about ``log10(1 / rel. difference of a_i^2, a_j^2)`` digits;
    callers must use :func:`depolarization_integrals` when two axes are nearly equal.

    Parameters
    ----------
    axes : array_like
        The three semi-axes ``(a1, a2, a3)``, pairwise distinct.

    Returns
    -------
    Ii : numpy.ndarray
        ``I_i``, shape ``(3,)``.
    Iij : numpy.ndarray
        Shape ``(3, 3)``.
    """
    a = np.asarray(axes, dtype=float)
    a2 = a**2
    abc = np.prod(a)
    Ii = np.empty(3)
    for i in range(3):
        j, k = [m for m in range(3) if m != i]
        Ii[i] = 4.0 * np.pi / 3.0 * abc * elliprd(a2[j], a2[k], a2[i])
    Iij = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            if i != j:
                Iij[i, j] = (Ii[j] - Ii[i]) / (a2[i] - a2[j])
    for i in range(3):
        off = sum(Iij[i, j] for j in range(3) if j != i)
        Iij[i, i] = (4.0 * np.pi / a2[i] - off) / 3.0
    return Ii, Iij


def eshelby_tensors_3d(axes, Ii: np.ndarray, Iij: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Classical incompressible (nu = 1/2) Eshelby tensor S and rotation tensor Pi.

    In the principal axes of the ellipsoid (Mura 1987, (11.16), (11.41), nu = 1/2):

    * ``S_iiii = 3 a_i^2 I_ii / (4 pi)``,
    * ``S_iijj = a_j^2 I_ij / (4 pi)`` (i != j),
    * ``S_ijij = S_ijji = (a_i^2 + a_j^2) I_ij / (8 pi)`` (i != j),
    * ``Pi_ijij = Pi_ijji = (I_j - I_i) / (8 pi)`` (i != j), antisymmetric in its first pair
      (``Pi_jiij = -Pi_ijij``), symmetric in its second,

    all other components zero.

    Parameters
    ----------
    axes : array_like
        Semi-axes, shape ``(3,)``.
    Ii, Iij : numpy.ndarray
        Mura's integrals ``I_i`` and ``I_ij``, shapes ``(3,)`` and ``(3, 3)``.

    Returns
    -------
    S, Pi : numpy.ndarray
        Shape ``(3, 3, 3, 3)`` each.
    """
    a2 = np.asarray(axes, dtype=float) ** 2
    S = np.zeros((3, 3, 3, 3))
    Pi = np.zeros((3, 3, 3, 3))
    for i in range(3):
        S[i, i, i, i] = 3.0 * a2[i] * Iij[i, i] / (4.0 * np.pi)
        for j in range(3):
            if i == j:
                continue
            S[i, i, j, j] = a2[j] * Iij[i, j] / (4.0 * np.pi)
            S[i, j, i, j] = (a2[i] + a2[j]) * Iij[i, j] / (8.0 * np.pi)
            S[i, j, j, i] = S[i, j, i, j]
            Pi[i, j, i, j] = (Ii[j] - Ii[i]) / (8.0 * np.pi)
            Pi[i, j, j, i] = Pi[i, j, i, j]
    return S, Pi


def shape_tensors_from_integrals(
    axes, Ii: np.ndarray, Iij: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``P = (1/2) S:K`` and ``R = (1/2) Pi:K`` from Mura's integrals (principal axes).

    See :func:`shape_tensors_eshelby_3d` for the reasoning; this is the part shared with the
    ODE right-hand side, which may obtain ``Ii``, ``Iij`` by a faster route.
    """
    S, Pi = eshelby_tensors_3d(axes, Ii, Iij)
    K = deviatoric_projector(3)
    return 0.5 * double_dot(S, K), 0.5 * double_dot(Pi, K)


def shape_tensors_eshelby_3d(axes) -> tuple[np.ndarray, np.ndarray]:
    """Shape tensors P, R of GHP11 (3.17) in principal axes, via the Eshelby route.

    ``P = (1/2) S:K`` and ``R = (1/2) Pi:K`` with S, Pi the incompressible (nu = 1/2) Eshelby
    and rotation tensors (:func:`eshelby_tensors_3d`) built from Mura's integrals
    (:func:`depolarization_integrals`, by ``quad``) and K the deviatoric projector. The factor
    1/2 is because the polarization ``Xi`` (3.18) is an eigenstress in a fluid of unit
    viscosity (eigenstrain ``-Xi/2``); the projector K is needed because (3.17) annihilates
    isotropic tensors (``P:I = 0``) while the raw nu = 1/2 Eshelby tensor does not
    (``sum_j S_iijj = 3 I_i / (4 pi)``). The sign of R here agrees with the brute quadrature
    of (3.17) (see ``test_naive.py``).

    Parameters
    ----------
    axes : array_like
        Semi-axes ``(a1, a2, a3)``; component ``k`` refers to the direction of ``a_k``.

    Returns
    -------
    P, R : numpy.ndarray
        Shape ``(3, 3, 3, 3)`` each, principal-axes components.
    """
    Ii, Iij = depolarization_integrals(axes)
    return shape_tensors_from_integrals(axes, Ii, Iij)


def rigid_body_spin(P: np.ndarray, R: np.ndarray, L0: np.ndarray) -> np.ndarray:
    """Vorticity of a rigid particle (``D^p = 0``) from GHP11 (3.16).

    With ``D^p = 0``, (3.16) gives ``P Xi = D0``; Xi is taken symmetric and traceless (the part
    that P and R see). Since P vanishes outside the symmetric-traceless subspace and is
    positive definite on it, ``Xi`` solves ``(P + Id - K) Xi = D0`` on flattened tensors (Id
    the identity on all second-order tensors). Then ``W^p = W0 - R Xi``. For a rigid
    ellipsoid this must reproduce Jeffery's (1922) spin
    ``W_ij - ((a_i^2 - a_j^2)/(a_i^2 + a_j^2)) D_ij`` in principal axes, which checks the sign
    of R against P.

    Parameters
    ----------
    P, R : numpy.ndarray
        Shape tensors, ``(d, d, d, d)``.
    L0 : numpy.ndarray
        Far-field velocity gradient, ``(d, d)``, same frame as P, R.

    Returns
    -------
    numpy.ndarray
        ``W^p``, shape ``(d, d)``.
    """
    d = L0.shape[0]
    D0 = 0.5 * (L0 + L0.T)
    W0 = 0.5 * (L0 - L0.T)
    n = d * d
    K = deviatoric_projector(d).reshape(n, n)
    M = P.reshape(n, n) + np.eye(n) - K
    Xi = np.linalg.solve(M, D0.ravel()).reshape(d, d)
    return W0 - apply4(R, Xi)


# --------------------------------------------------------------------------------------------
# Particle ODE in terms of the deformation gradient
# --------------------------------------------------------------------------------------------

#: Relative difference of two squared semi-axes below which Mura's integrals are taken from
#: ``quad`` instead of Carlson's ``R_D`` (whose ``I_ij`` cancels for nearly equal axes).
NEAR_EQUAL_AXES_RTOL = 1e-3


def _principal_shape_tensors(axes: np.ndarray, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """P, R in the principal frame for given semi-axes (3-D: Eshelby route; 2-D: (A5), (A6))."""
    if dim == 3:
        a2 = axes**2
        nearly_equal = any(
            abs(a2[i] - a2[j]) < NEAR_EQUAL_AXES_RTOL * max(a2[i], a2[j])
            for i in range(3)
            for j in range(i + 1, 3)
        )
        if nearly_equal:
            Ii, Iij = depolarization_integrals(axes)
        else:
            Ii, Iij = depolarization_integrals_carlson(axes)
        return shape_tensors_from_integrals(axes, Ii, Iij)
    ratio = float(np.max(axes) / np.min(axes))
    n = max(256, 2 * int(np.ceil(20.0 * ratio)))  # trapezoid error ~ exp(-n b/a)
    return shape_tensors_quadrature_2d(np.diag(axes), n=n)


def particle_state(F: np.ndarray, L0: np.ndarray, G: float, A0: np.ndarray, B0: np.ndarray,
                   viscosity_ratio: float = 0.0, Jm: float = np.inf):
    """Instantaneous particle fields for a given deformation gradient (GHP11 section 3).

    * shape: ``A = F A0 F^T`` (the particle is ``{x : x^T A^-1 x <= 1}``);
    * neo-Hookean extra stress, (2.6) made dimensionless: ``tau = (F B0 F^T - I) / G``, and the
      elastic stress ``tau_e``: ``tau`` itself, or for a Gent solid of extensibility ``Jm``
      ``tau_e = Jm / (Jm - (I1 - 3)) tau`` with ``I1 - 3 = tr(B - I)`` (in 2-D too: the
      out-of-plane stretch is 1);
    * P, R from the semi-axes ``sqrt(eig(A))`` in the principal frame, rotated to the lab;
    * a Kelvin-Voigt particle of viscosity ratio kappa has the stress polarization
      ``Xi = tau_e + 2 (kappa - 1) D^p`` (the seed's (3.18) ``tau - 2 D^p`` at kappa = 0), so
      (3.16) ``D^p = D0 - P Xi`` is ``(I + 2 (kappa - 1) P) D^p = D0 - P tau_e`` (a linear
      solve on flattened tensors; (3.19) at kappa = 0);
    * (3.16), (3.20): ``W^p = W0 - R Xi``.

    Parameters
    ----------
    F : numpy.ndarray
        Deformation gradient from the reference state, ``(d, d)``.
    L0 : numpy.ndarray
        Far-field velocity gradient, ``(d, d)``, traceless.
    G : float
        Capillary-like number ``mu_f rate / eta_s`` (2.13).
    A0, B0 : numpy.ndarray
        Initial shape tensor ``Z0 Z0^T`` and initial left Cauchy-Green tensor
        ``I + G tau0``, ``(d, d)`` each.
    viscosity_ratio : float
        kappa, the particle's viscosity over the fluid's.
    Jm : float
        Gent extensibility (``inf``: neo-Hookean).

    Returns
    -------
    dict
        ``A``, ``tau``, ``tau_e``, ``D``, ``W``, ``Xi`` (``(d, d)`` each, lab frame), ``axes``
        (semi-axes in ``eigh`` order, ascending) and ``Q`` (principal directions, columns).
    """
    d = F.shape[0]
    n = d * d
    identity = np.eye(d)
    A = F @ A0 @ F.T
    A = 0.5 * (A + A.T)
    finger = F @ B0 @ F.T
    tau = (finger - identity) / G
    tau_e = tau if np.isinf(Jm) else Jm / (Jm - np.trace(finger - identity)) * tau
    eigvals, Q = np.linalg.eigh(A)
    axes = np.sqrt(eigvals)
    P_principal, R_principal = _principal_shape_tensors(axes, d)
    P = rotate4(P_principal, Q)
    R = rotate4(R_principal, Q)
    D0 = 0.5 * (L0 + L0.T)
    W0 = 0.5 * (L0 - L0.T)
    contrast = 2.0 * (viscosity_ratio - 1.0)
    lhs = np.eye(n) + contrast * P.reshape(n, n)
    rhs = (D0 - apply4(P, tau_e)).ravel()
    D = np.linalg.solve(lhs, rhs).reshape(d, d)
    Xi = tau_e + contrast * D
    W = W0 - apply4(R, Xi)
    return {"A": A, "tau": tau, "tau_e": tau_e, "D": D, "W": W, "Xi": Xi, "axes": axes, "Q": Q,
            "P": P, "R": R}


def _velocity_gradient(L0: np.ndarray, dim: int) -> np.ndarray:
    """Far-field gradient for the given dimension (upper-left block in 2-D), checked traceless."""
    L0 = np.asarray(L0, dtype=float)
    L = L0[:dim, :dim].copy()
    if abs(np.trace(L)) > 1e-12 * max(1.0, float(np.max(np.abs(L)))):
        raise ValueError("the (upper-left block of the) velocity gradient must be traceless")
    return L


def rhs_deformation_gradient(t, y, L0, G, A0, B0, dim, viscosity_ratio=0.0, Jm=np.inf):
    """Right-hand side ``dF/dt = L^p F`` of the particle ODE (for ``solve_ivp``).

    This is a formulation independent of the paper's (4.1)-(4.4): the state is the
    deformation gradient F of the particle material (uniform, section 3) from its reference
    state. Since ``A = F A0 F^T`` and ``tau = (F B0 F^T - I)/G``, ``dF/dt = L^p F`` implies the
    shape evolution ``dA/dt = L^p A + A L^pT`` ((4.1)-(4.3)) and the stress evolution (4.4)
    ``dtau/dt = L^p tau + tau L^pT + (2/G) D^p``. ``L^p = D^p + W^p`` comes from (3.19),
    (3.16), (3.18), (3.20) via :func:`particle_state`.

    Parameters
    ----------
    t : float
        Time (unused; the flow is steady).
    y : numpy.ndarray
        ``F.ravel()``, shape ``(dim * dim,)``.
    L0 : numpy.ndarray
        Far-field velocity gradient, ``(3, 3)`` or ``(dim, dim)``; for ``dim = 2`` its
        upper-left 2x2 block is used and must be traceless.
    G : float
        ``mu_f rate / eta_s`` (2.13).
    A0, B0 : numpy.ndarray
        ``(dim, dim)``: initial shape tensor ``Z0 Z0^T`` and initial ``I + G tau0``.
    dim : int
        2 or 3.
    viscosity_ratio, Jm : float
        As in :func:`particle_state`.

    Returns
    -------
    numpy.ndarray
        ``(L^p F).ravel()``, shape ``(dim * dim,)``.
    """
    F = np.asarray(y, dtype=float).reshape(dim, dim)
    L = _velocity_gradient(L0, dim)
    state = particle_state(F, L, G, A0, B0, viscosity_ratio, Jm)
    Lp = state["D"] + state["W"]
    return (Lp @ F).ravel()


def solve_reference(
    G,
    L0,
    axes,
    orientation,
    t_eval,
    dim=3,
    tau0=None,
    rtol=1e-12,
    atol=1e-12,
    viscosity_ratio=0.0,
    Jm=np.inf,
):
    """Integrate the particle ODE (:func:`rhs_deformation_gradient`) with DOP853 from F = I.

    Parameters
    ----------
    G : float
        ``mu_f rate / eta_s`` (2.13).
    L0 : array_like
        Far-field velocity gradient ``(3, 3)`` (or ``(dim, dim)``), traceless (in 2-D its
        upper-left block must be traceless).
    axes : array_like
        Initial semi-axes, shape ``(dim,)``.
    orientation : array_like or None
        Rotation ``R0``, ``(dim, dim)``, whose columns are the initial directions of the axes;
        identity if None. ``A0 = R0 diag(axes^2) R0^T``.
    t_eval : array_like
        Output times (increasing, starting at or after 0).
    dim : int
        2 or 3.
    tau0 : array_like or None
        Initial extra stress ``(dim, dim)`` (stress-free if None); ``B0 = I + G tau0``.
    rtol, atol : float
        Tolerances passed to ``solve_ivp``.
    viscosity_ratio, Jm : float
        The particle's viscosity ratio and Gent extensibility (:func:`particle_state`).

    Returns
    -------
    dict
        Arrays over ``t_eval``: ``t`` ``(n,)``; ``F``, ``A``, ``tau``, ``tau_e`` (the elastic
        stress), ``D`` (particle strain
        rate ``D^p``), ``W`` (``W^p``), ``Xi = tau_e + 2 (kappa - 1) D^p``, each
        ``(n, dim, dim)`` in the lab frame; ``axes_sorted`` ``(n, dim)``, semi-axes from
        ``eigh(A)``, descending.
    """
    t_eval = np.asarray(t_eval, dtype=float)
    L = _velocity_gradient(L0, dim)
    axes = np.asarray(axes, dtype=float)
    R0 = np.eye(dim) if orientation is None else np.asarray(orientation, dtype=float)
    A0 = R0 @ np.diag(axes**2) @ R0.T
    B0 = np.eye(dim) if tau0 is None else np.eye(dim) + G * np.asarray(tau0, dtype=float)
    sol = solve_ivp(
        rhs_deformation_gradient,
        (0.0, float(t_eval[-1])),
        np.eye(dim).ravel(),
        method="DOP853",
        t_eval=t_eval,
        args=(L, G, A0, B0, dim, viscosity_ratio, Jm),
        rtol=rtol,
        atol=atol,
    )
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    n = sol.t.size
    out = {
        "t": sol.t,
        "F": np.empty((n, dim, dim)),
        "A": np.empty((n, dim, dim)),
        "tau": np.empty((n, dim, dim)),
        "tau_e": np.empty((n, dim, dim)),
        "D": np.empty((n, dim, dim)),
        "W": np.empty((n, dim, dim)),
        "Xi": np.empty((n, dim, dim)),
        "axes_sorted": np.empty((n, dim)),
    }
    for k in range(n):
        F = sol.y[:, k].reshape(dim, dim)
        state = particle_state(F, L, G, A0, B0, viscosity_ratio, Jm)
        out["F"][k] = F
        for key in ("A", "tau", "tau_e", "D", "W", "Xi"):
            out[key][k] = state[key]
        out["axes_sorted"][k] = np.sort(state["axes"])[::-1]
    return out


# --------------------------------------------------------------------------------------------
# Closed forms from the paper
# --------------------------------------------------------------------------------------------


def steady_2d_shear(G: float) -> dict:
    """Steady state of an initially circular 2-D particle in unit simple shear, GHP11 (5.1)-(5.8).

    Shear ``u = (x2, 0)``, i.e. ``D0_12 = W0_12 = 1/2``. Principal components refer to the
    right-handed frame of the long axis ``n1`` (at angle ``theta`` from the flow direction) and
    ``n2``.

    Parameters
    ----------
    G : float
        ``mu_f rate / eta_s`` (2.13).

    Returns
    -------
    dict
        ``omega = b/a = (sqrt(1+G^2) - G)^2`` and ``theta = (1/2) arctan(1/G)`` (5.1);
        ``tau11_principal = 2(sqrt(1+G^2) + G)``, ``tau22_principal = 2(G - sqrt(1+G^2))``
        (5.2); ``D12_principal = G sqrt(1+G^2)``, ``W12_principal = 1/2 + G^2`` (5.3)
        (``tau12 = D11 = D22 = 0`` (5.4)); ``deformation = (a-b)/(a+b) = G/sqrt(1+G^2)`` (5.5);
        ``mu_int = 2(1 - G^2)`` and ``N1 = 8 G`` (5.8).
    """
    s = np.sqrt(1.0 + G**2)
    return {
        "omega": (s - G) ** 2,
        "theta": 0.5 * np.arctan(1.0 / G),
        "tau11_principal": 2.0 * (s + G),
        "tau22_principal": 2.0 * (G - s),
        "D12_principal": G * s,
        "W12_principal": 0.5 + G**2,
        "deformation": G / s,
        "mu_int": 2.0 * (1.0 - G**2),
        "N1": 8.0 * G,
    }


def jeffery_period(r: float) -> float:
    """Jeffery's (1922) tumbling period ``2 pi (r + 1/r)`` of a rigid body of axis ratio r.

    For unit shear rate (GHP11 section 7 recovers Jeffery's solution as G -> 0). The shape
    looks the same again after half a period.
    """
    return 2.0 * np.pi * (r + 1.0 / r)
