"""Tests that the slow reference implementations in ``naive.py`` are themselves right.

These tests do not import ``softparticles``. They check the references against the paper's
closed forms (Gao, Hu & Ponte Castañeda, J. Fluid Mech. 2011; equation numbers are the
paper's), against each other (brute quadrature of (3.17) vs the Eshelby route), and against
classical results (Einstein, Jeffery, Carlson's tabulated values).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad
from scipy.spatial.transform import Rotation
from scipy.special import elliprd, elliprf

import naive

SHEAR = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])

TRIAXIAL_AXES = [
    (5.0, 2.0, 1.0),
    (1.0, 3.0, 5.0),
    (1.0, 1.0, 0.2),
    (1.7, 0.6, 1.1),
    (5.0, 1.0, 1.0),
]


def _random_axes(seed: int) -> np.ndarray:
    """Three distinct semi-axes with ratio max/min up to 5."""
    rng = np.random.default_rng(seed)
    return np.exp(rng.uniform(0.0, np.log(5.0), size=3))


def _random_traceless(d: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(d, d))
    return L - np.trace(L) / d * np.eye(d)


# --------------------------------------------------------------------------------------------
# Shape tensors: spheres, circles, closed forms
# --------------------------------------------------------------------------------------------


def test_sphere_quadrature():
    P, R = naive.shape_tensors_quadrature_3d(np.eye(3))
    assert_allclose(P, naive.deviatoric_projector(3) / 5.0, rtol=0, atol=1e-14)
    assert_allclose(R, 0.0, rtol=0, atol=1e-14)


def test_sphere_eshelby():
    P, R = naive.shape_tensors_eshelby_3d([1.0, 1.0, 1.0])
    assert_allclose(P, naive.deviatoric_projector(3) / 5.0, rtol=0, atol=1e-14)
    assert_allclose(R, 0.0, rtol=0, atol=1e-14)


def test_sphere_size_does_not_matter():
    P, R = naive.shape_tensors_eshelby_3d([2.5, 2.5, 2.5])
    assert_allclose(P, naive.deviatoric_projector(3) / 5.0, rtol=0, atol=1e-14)
    assert_allclose(R, 0.0, rtol=0, atol=1e-14)


def test_circle_quadrature():
    P, R = naive.shape_tensors_quadrature_2d(np.eye(2))
    K2 = naive.deviatoric_projector(2)
    # 2-D K = sym identity - (1/2) d d
    d = np.eye(2)
    sym_identity = 0.5 * (np.einsum("ik,jl->ijkl", d, d) + np.einsum("il,jk->ijkl", d, d))
    assert_allclose(K2, sym_identity - 0.5 * np.einsum("ij,kl->ijkl", d, d), atol=0)
    assert_allclose(P, K2 / 4.0, rtol=0, atol=1e-15)
    assert_allclose(R, 0.0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("omega", [1.0, 0.8, 0.5, 0.2, 0.05])
def test_ellipse_closed_form_A7(omega):
    """(A7): P11 = P22 = -P12 = w/(2(w+1)^2), P66 = (w^2+1)/(4(w+1)^2), R66 = -(w-1)/(4(w+1)).

    Contracted notation (Wetzel & Tucker 2001): P11 = P_1111, P12 = P_1122, P66 = P_1212,
    R66 = R_1212 = R_1221 = -R_2112.
    """
    a, b = 1.0 / np.sqrt(omega), np.sqrt(omega)  # any a with b/a = omega
    P, R = naive.shape_tensors_quadrature_2d(np.diag([a, b]), n=2048)
    w = omega
    p11 = w / (2.0 * (w + 1.0) ** 2)
    assert_allclose(P[0, 0, 0, 0], p11, rtol=1e-13)
    assert_allclose(P[1, 1, 1, 1], p11, rtol=1e-13)
    assert_allclose(P[0, 0, 1, 1], -p11, rtol=1e-13)
    assert_allclose(P[0, 1, 0, 1], (w**2 + 1.0) / (4.0 * (w + 1.0) ** 2), rtol=1e-13)
    r66 = -(w - 1.0) / (4.0 * (w + 1.0))
    assert_allclose(R[0, 1, 0, 1], r66, rtol=1e-12, atol=1e-15)
    assert_allclose(R[0, 1, 1, 0], r66, rtol=1e-12, atol=1e-15)
    assert_allclose(R[1, 0, 0, 1], -r66, rtol=1e-12, atol=1e-15)
    # nothing else: the listed components and their symmetric images are all there is
    expected_P = np.zeros((2, 2, 2, 2))
    expected_P[0, 0, 0, 0] = expected_P[1, 1, 1, 1] = p11
    expected_P[0, 0, 1, 1] = expected_P[1, 1, 0, 0] = -p11
    for i, j in ((0, 1), (1, 0)):
        for k, m in ((0, 1), (1, 0)):
            expected_P[i, j, k, m] = (w**2 + 1.0) / (4.0 * (w + 1.0) ** 2)
    assert_allclose(P, expected_P, rtol=0, atol=1e-14)


# --------------------------------------------------------------------------------------------
# Brute quadrature of (3.17) vs the Eshelby route
# --------------------------------------------------------------------------------------------


def test_quadrature_3d_converged_by_doubling():
    Q = Rotation.random(random_state=3).as_matrix()
    Z = Q @ np.diag([5.0, 1.0, 2.0]) @ Q.T
    P1, R1 = naive.shape_tensors_quadrature_3d(Z)
    P2, R2 = naive.shape_tensors_quadrature_3d(Z, n_theta=256, n_phi=512)
    assert_allclose(P1, P2, rtol=0, atol=1e-13)
    assert_allclose(R1, R2, rtol=0, atol=1e-13)


def test_quadrature_2d_converged_by_doubling():
    Q = Rotation.from_euler("z", 0.7).as_matrix()[:2, :2]
    Z = Q @ np.diag([5.0, 1.0]) @ Q.T
    P1, R1 = naive.shape_tensors_quadrature_2d(Z)
    P2, R2 = naive.shape_tensors_quadrature_2d(Z, n=512)
    assert_allclose(P1, P2, rtol=0, atol=1e-15)
    assert_allclose(R1, R2, rtol=0, atol=1e-15)


@pytest.mark.parametrize("axes", [*TRIAXIAL_AXES, *(tuple(_random_axes(s)) for s in range(3))])
def test_quadrature_vs_eshelby_principal(axes):
    """Item 1 vs item 4 in principal axes, including the sign of R."""
    P_q, R_q = naive.shape_tensors_quadrature_3d(np.diag(axes))
    P_e, R_e = naive.shape_tensors_eshelby_3d(axes)
    assert_allclose(P_q, P_e, rtol=0, atol=1e-11)
    assert_allclose(R_q, R_e, rtol=0, atol=1e-11)
    # R is not trivially zero, so the comparison above does fix its sign
    assert np.max(np.abs(R_e)) > 1e-2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_quadrature_rotated_equals_rotated_eshelby(seed):
    axes = _random_axes(10 + seed)
    Q = Rotation.random(random_state=seed).as_matrix()
    Z = Q @ np.diag(axes) @ Q.T
    P_q, R_q = naive.shape_tensors_quadrature_3d(Z)
    P_e, R_e = naive.shape_tensors_eshelby_3d(axes)
    assert_allclose(P_q, naive.rotate4(P_e, Q), rtol=0, atol=1e-11)
    assert_allclose(R_q, naive.rotate4(R_e, Q), rtol=0, atol=1e-11)


def test_quadrature_2d_rotated_equals_rotated_principal():
    Q = Rotation.from_euler("z", -1.1).as_matrix()[:2, :2]
    axes = np.array([1.8, 0.6])
    P_p, R_p = naive.shape_tensors_quadrature_2d(np.diag(axes))
    P_l, R_l = naive.shape_tensors_quadrature_2d(Q @ np.diag(axes) @ Q.T)
    assert_allclose(P_l, naive.rotate4(P_p, Q), rtol=0, atol=1e-15)
    assert_allclose(R_l, naive.rotate4(R_p, Q), rtol=0, atol=1e-15)


def test_rotate4_matches_einsum_and_inverts():
    rng = np.random.default_rng(5)
    T = rng.normal(size=(3, 3, 3, 3))
    Q = Rotation.random(random_state=5).as_matrix()
    expected = np.einsum("ia,jb,kc,ld,abcd->ijkl", Q, Q, Q, Q, T)
    assert_allclose(naive.rotate4(T, Q), expected, rtol=0, atol=1e-13)
    assert_allclose(naive.rotate4(naive.rotate4(T, Q), Q.T), T, rtol=0, atol=1e-13)


@pytest.mark.parametrize("a, b", [(2.0, 1.0), (1.0, 0.3), (1.0, 1.0)])
def test_3d_tends_to_2d_for_long_cylinder(a, b):
    """As c -> inf the in-plane components of the 3-D P, R tend to (A5), (A6)."""
    P3, R3 = naive.shape_tensors_eshelby_3d([a, b, 1e4])
    P2, R2 = naive.shape_tensors_quadrature_2d(np.diag([a, b]))
    # the difference decays roughly like (a/c)^2 log(c/a); it is ~4e-8 for c = 1e4
    assert_allclose(P3[:2, :2, :2, :2], P2, rtol=0, atol=1e-6)
    assert_allclose(R3[:2, :2, :2, :2], R2, rtol=0, atol=1e-6)


# --------------------------------------------------------------------------------------------
# Symmetries of P and R, from the definition (3.13), (3.17)
# --------------------------------------------------------------------------------------------


def _rotated_examples():
    Q = Rotation.random(random_state=7).as_matrix()
    Z = Q @ np.diag([3.0, 1.0, 0.7]) @ Q.T
    yield naive.shape_tensors_quadrature_3d(Z)
    yield naive.shape_tensors_eshelby_3d([3.0, 1.0, 0.7])
    Q2 = Rotation.from_euler("z", 0.9).as_matrix()[:2, :2]
    yield naive.shape_tensors_quadrature_2d(Q2 @ np.diag([2.0, 0.5]) @ Q2.T)


@pytest.mark.parametrize("example", list(_rotated_examples()), ids=["quad3d", "eshelby", "2d"])
def test_shape_tensor_symmetries(example):
    P, R = example
    atol = 1e-14
    # minor symmetries
    assert_allclose(P, np.transpose(P, (1, 0, 2, 3)), rtol=0, atol=atol)
    assert_allclose(P, np.transpose(P, (0, 1, 3, 2)), rtol=0, atol=atol)
    # major symmetry
    assert_allclose(P, np.transpose(P, (2, 3, 0, 1)), rtol=0, atol=atol)
    # P annihilates isotropic tensors and produces traceless ones
    assert_allclose(np.einsum("ijkk->ij", P), 0.0, rtol=0, atol=atol)
    assert_allclose(np.einsum("iikl->kl", P), 0.0, rtol=0, atol=atol)
    # R antisymmetric in the first pair, symmetric in the second, annihilates isotropic tensors
    assert_allclose(R, -np.transpose(R, (1, 0, 2, 3)), rtol=0, atol=atol)
    assert_allclose(R, np.transpose(R, (0, 1, 3, 2)), rtol=0, atol=atol)
    assert_allclose(np.einsum("ijkk->ij", R), 0.0, rtol=0, atol=atol)
    # P is positive definite on symmetric traceless tensors, with eigenvalues below 1/2,
    # so that I - 2P in (3.19) is invertible
    d = P.shape[0]
    Pm = P.reshape(d * d, d * d)
    eig = np.linalg.eigvalsh(0.5 * (Pm + Pm.T))
    nonzero = eig[np.abs(eig) > 1e-12]
    assert nonzero.size == (d * (d + 1)) // 2 - 1
    assert np.all(nonzero > 0.0)
    assert np.all(nonzero < 0.5)


# --------------------------------------------------------------------------------------------
# Mura's integrals and Carlson's functions
# --------------------------------------------------------------------------------------------


def test_carlson_values():
    """DLMF 19.39 / Carlson (1995) test values."""
    assert_allclose(elliprf(1.0, 2.0, 0.0), 1.3110287771461, rtol=0, atol=1e-12)
    assert_allclose(elliprd(0.0, 2.0, 1.0), 1.7972103521034, rtol=0, atol=1e-12)
    assert_allclose(elliprf(2.0, 3.0, 4.0), 0.5840828416772, rtol=0, atol=1e-12)
    assert_allclose(elliprd(2.0, 3.0, 4.0), 0.1651052729426, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "axes", [*TRIAXIAL_AXES, (1.0, 1.0, 1.0), (1.0, 1.0, 1e-3), (1e3, 1.0, 2.0), (1.0, 2.0, 1e4)]
)
def test_mura_identities(axes):
    """Mura (1987, (11.19)) identities, including extreme shapes.

    ``sum I_i = 4 pi``, ``3 I_ii + sum_{j!=i} I_ij = 4 pi / a_i^2`` and
    ``3 a_i^2 I_ii + sum_{j!=i} a_j^2 I_ij = 3 I_i``.
    """
    Ii, Iij = naive.depolarization_integrals(axes)
    a2 = np.asarray(axes, dtype=float) ** 2
    assert_allclose(Ii.sum(), 4.0 * np.pi, rtol=1e-13)
    assert_allclose(Iij, Iij.T, rtol=0, atol=0)
    for i in range(3):
        off = [j for j in range(3) if j != i]
        lhs = 3.0 * Iij[i, i] + sum(Iij[i, j] for j in off)
        assert_allclose(lhs, 4.0 * np.pi / a2[i], rtol=1e-12)
        lhs2 = 3.0 * a2[i] * Iij[i, i] + sum(a2[j] * Iij[i, j] for j in off)
        assert_allclose(lhs2, 3.0 * Ii[i], rtol=1e-12)


def test_mura_sphere_values():
    Ii, Iij = naive.depolarization_integrals([2.0, 2.0, 2.0])
    assert_allclose(Ii, 4.0 * np.pi / 3.0, rtol=1e-14)
    assert_allclose(Iij, 4.0 * np.pi / (5.0 * 4.0), rtol=1e-14)


@pytest.mark.parametrize("axes", [*TRIAXIAL_AXES[:2], (1e3, 1.0, 2.0), (0.01, 1.0, 3.0)])
def test_carlson_route_matches_quad(axes):
    """I_i = (4 pi/3) a1 a2 a3 R_D(a_j^2, a_k^2, a_i^2), I_ij = (I_j - I_i)/(a_i^2 - a_j^2)."""
    Ii_q, Iij_q = naive.depolarization_integrals(axes)
    Ii_c, Iij_c = naive.depolarization_integrals_carlson(axes)
    assert_allclose(Ii_c, Ii_q, rtol=1e-13, atol=1e-15)
    assert_allclose(Iij_c, Iij_q, rtol=1e-11, atol=1e-15)


def test_nearly_equal_axes_handled_in_ode_path():
    """Near a sphere the R_D route cancels; the ODE path must still give accurate P, R."""
    axes = np.array([1.0, 1.0 + 1e-9, 1.0 - 2e-9])
    P, R = naive._principal_shape_tensors(axes, 3)
    assert_allclose(P, naive.deviatoric_projector(3) / 5.0, rtol=0, atol=1e-8)
    assert_allclose(R, 0.0, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------------
# Rigid limit: (3.16) with D^p = 0 must give Jeffery's spin; this checks the sign of R
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("route", ["quadrature", "eshelby"])
@pytest.mark.parametrize("seed", [0, 1])
def test_rigid_spin_is_jeffery_3d(route, seed):
    axes = _random_axes(20 + seed)
    L0 = _random_traceless(3, seed)
    if route == "quadrature":
        P, R = naive.shape_tensors_quadrature_3d(np.diag(axes))
    else:
        P, R = naive.shape_tensors_eshelby_3d(axes)
    Wp = naive.rigid_body_spin(P, R, L0)
    D0 = 0.5 * (L0 + L0.T)
    W0 = 0.5 * (L0 - L0.T)
    a2 = axes**2
    expected = W0 - (a2[:, None] - a2[None, :]) / (a2[:, None] + a2[None, :]) * D0
    assert_allclose(Wp, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("r", [1.0, 2.0, 5.0])
def test_rigid_ellipse_tumbles_with_jeffery_period(r):
    """A rigid ellipse (D^p = 0 in (3.16)) in unit shear rotates with period 2 pi (r + 1/r)."""
    L0 = SHEAR[:2, :2]

    def angular_velocity(theta: float) -> float:
        c, s = np.cos(theta), np.sin(theta)
        Q = np.array([[c, -s], [s, c]])
        Z = Q @ np.diag([r, 1.0]) @ Q.T
        P, R = naive.shape_tensors_quadrature_2d(Z)
        Wp = naive.rigid_body_spin(P, R, L0)
        return Wp[1, 0]  # counter-clockwise rotation rate d(theta)/dt

    # the body always turns clockwise in this shear
    assert all(angular_velocity(th) < 0.0 for th in np.linspace(0.0, np.pi, 7))
    period = quad(lambda th: -1.0 / angular_velocity(th), 0.0, 2.0 * np.pi, epsrel=1e-12)[0]
    assert_allclose(period, naive.jeffery_period(r), rtol=1e-10)


# --------------------------------------------------------------------------------------------
# The ODE reference
# --------------------------------------------------------------------------------------------


def _principal_frame_2d(A: np.ndarray) -> tuple[float, float, float, np.ndarray]:
    """Semi-axes a >= b, angle of the long axis in (-pi/2, pi/2], right-handed frame (n1, n2)."""
    eigvals, vecs = np.linalg.eigh(A)
    b, a = np.sqrt(eigvals)
    n1 = vecs[:, 1]
    if n1[0] < 0.0:
        n1 = -n1
    n2 = np.array([-n1[1], n1[0]])
    return a, b, float(np.arctan2(n1[1], n1[0])), np.column_stack([n1, n2])


def test_circle_in_shear_reaches_closed_form_steady_state():
    """2-D, initially circular, G = 0.2: (5.1)-(5.8) by integrating to t = 80."""
    G = 0.2
    out = naive.solve_reference(G, SHEAR, [1.0, 1.0], None, np.linspace(0.0, 80.0, 9), dim=2)
    ref = naive.steady_2d_shear(G)
    assert_allclose(ref["omega"], (np.sqrt(1.0 + G**2) - G) ** 2, rtol=1e-15)
    assert_allclose(ref["theta"], 0.5 * np.arctan(1.0 / G), rtol=1e-15)

    a, b, theta, Qp = _principal_frame_2d(out["A"][-1])
    Xi = out["Xi"][-1]
    tau_p = Qp.T @ out["tau"][-1] @ Qp
    D_p = Qp.T @ out["D"][-1] @ Qp
    W_p = Qp.T @ out["W"][-1] @ Qp
    tol = 1e-6
    assert_allclose(b / a, ref["omega"], rtol=0, atol=tol)
    assert_allclose(theta, ref["theta"], rtol=0, atol=tol)
    assert_allclose((a - b) / (a + b), ref["deformation"], rtol=0, atol=tol)
    assert_allclose(a * b, 1.0, rtol=1e-10)  # area conserved
    assert_allclose(tau_p[0, 0], ref["tau11_principal"], rtol=0, atol=tol)
    assert_allclose(tau_p[1, 1], ref["tau22_principal"], rtol=0, atol=tol)
    assert_allclose(D_p[0, 1], ref["D12_principal"], rtol=0, atol=tol)
    assert_allclose(W_p[0, 1], ref["W12_principal"], rtol=0, atol=tol)
    # (5.4): tau12 = D11 = D22 = 0 in principal axes
    assert_allclose([tau_p[0, 1], D_p[0, 0], D_p[1, 1]], 0.0, rtol=0, atol=tol)
    # (5.8): mu' = Xi_12 / (2 D0_12) with D0_12 = 1/2, N1 = Xi_11 - Xi_22
    assert_allclose(Xi[0, 1] / (2.0 * 0.5), ref["mu_int"], rtol=0, atol=tol)
    assert_allclose(Xi[0, 0] - Xi[1, 1], ref["N1"], rtol=0, atol=tol)
    # and it is a steady state: the last two outputs agree
    assert_allclose(out["A"][-1], out["A"][-2], rtol=0, atol=tol)
    assert_allclose(out["axes_sorted"][-1], [a, b], rtol=1e-14)


def test_steady_2d_closed_forms_consistent():
    """Internal consistency of (5.1)-(5.5) with (4.10): G tau11 = 1/w - 1, G tau22 = w - 1."""
    for G in (0.05, 0.2, 1.0, 3.0):
        ref = naive.steady_2d_shear(G)
        w = ref["omega"]
        assert_allclose(G * ref["tau11_principal"], 1.0 / w - 1.0, rtol=1e-12)
        assert_allclose(G * ref["tau22_principal"], w - 1.0, rtol=1e-12)
        assert_allclose(ref["deformation"], (1.0 - w) / (1.0 + w), rtol=1e-12)
    assert naive.jeffery_period(1.0) == pytest.approx(4.0 * np.pi)


def test_steady_state_is_invariant_when_started_there():
    """Start at the closed-form steady state (shape, orientation, stress): nothing moves.

    The reference state is the unit circle, so ``B0 = A0`` and ``tau0 = (A0 - I) / G``.
    """
    G = 0.5
    ref = naive.steady_2d_shear(G)
    th = ref["theta"]
    Q = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    axes = np.array([1.0 / np.sqrt(ref["omega"]), np.sqrt(ref["omega"])])
    A0 = Q @ np.diag(axes**2) @ Q.T
    tau0 = (A0 - np.eye(2)) / G
    out = naive.solve_reference(G, SHEAR, axes, Q, np.linspace(0.0, 5.0, 6), dim=2, tau0=tau0)
    for k in range(6):
        assert_allclose(out["A"][k], A0, rtol=0, atol=1e-10)
        assert_allclose(out["tau"][k], tau0, rtol=0, atol=1e-10)
    Xi = out["Xi"][-1]
    assert_allclose(Xi[0, 1], ref["mu_int"], rtol=0, atol=1e-10)
    assert_allclose(Xi[0, 0] - Xi[1, 1], ref["N1"], rtol=0, atol=1e-10)


def test_long_cylinder_3d_matches_2d_steady_state():
    """3-D ellipsoid with axes (1, 1, 1e4) in shear behaves like the 2-D circle (A5)-(A8)."""
    G = 0.2
    c = 1e4
    out = naive.solve_reference(G, SHEAR, [1.0, 1.0, c], None, np.linspace(0.0, 40.0, 5))
    ref = naive.steady_2d_shear(G)
    A = out["A"][-1]
    assert_allclose(A[:2, 2], 0.0, atol=1e-12)  # the long axis stays along the vorticity
    a, b, theta, _ = _principal_frame_2d(A[:2, :2])
    Xi = out["Xi"][-1]
    tol = 1e-5  # the 3-D/2-D difference is O((a/c)^2 log c); observed ~2e-6
    assert_allclose(b / a, ref["omega"], rtol=0, atol=tol)
    assert_allclose(theta, ref["theta"], rtol=0, atol=tol)
    assert_allclose(Xi[0, 1], ref["mu_int"], rtol=0, atol=tol)
    assert_allclose(Xi[0, 0] - Xi[1, 1], ref["N1"], rtol=0, atol=tol)
    assert_allclose(np.linalg.det(out["F"][-1]), 1.0, rtol=1e-10)


@pytest.mark.slow
def test_sphere_in_shear_einstein_limit():
    """3-D initially spherical particle: mu' -> 5/2 (Einstein) and D/G -> 5/4 as G -> 0.

    Both mu'(G) and D(G)/G approach their limits with O(G^2) corrections (observed
    mu' ~ 2.5 - 5.2 G^2, D/G ~ 1.25 - 1.1 G^2), so Richardson extrapolation in G^2 from
    G = 0.1 and 0.05 gives the G -> 0 limits to well within 1e-3.
    """
    results = {}
    for G in (0.1, 0.05):
        out = naive.solve_reference(G, SHEAR, [1.0, 1.0, 1.0], None, np.linspace(0.0, 30.0, 4))
        A = out["A"][-1]
        a, b, _, _ = _principal_frame_2d(A[:2, :2])
        results[G] = (out["Xi"][-1][0, 1], (a - b) / (a + b) / G)
        assert_allclose(np.linalg.det(out["F"][-1]), 1.0, rtol=1e-10)
        assert_allclose(out["A"][-1], out["A"][-2], rtol=0, atol=1e-8)  # steady
        assert np.sqrt(A[2, 2]) > 1.0  # the vorticity axis grows slightly (figure 6b)
    mu0 = (4.0 * results[0.05][0] - results[0.1][0]) / 3.0
    d0 = (4.0 * results[0.05][1] - results[0.1][1]) / 3.0
    assert_allclose(mu0, 2.5, atol=1e-3)
    assert_allclose(d0, 1.25, atol=1e-3)
    assert results[0.1][0] < results[0.05][0] < 2.5  # shear thinning


def test_frame_indifference_3d():
    """Rotating the initial configuration and the flow together rotates the solution."""
    G = 0.4
    axes = np.array([1.5, 1.0, 0.7])
    L0 = _random_traceless(3, 11)
    Q = Rotation.random(random_state=11).as_matrix()
    t_eval = np.linspace(0.0, 2.0, 3)
    out = naive.solve_reference(G, L0, axes, None, t_eval)
    out_rot = naive.solve_reference(G, Q @ L0 @ Q.T, axes, Q, t_eval)
    for key in ("A", "tau", "D", "W", "Xi"):
        rotated = np.einsum("ia,nab,jb->nij", Q, out[key], Q)
        assert_allclose(out_rot[key], rotated, rtol=0, atol=1e-9)
    assert_allclose(out_rot["axes_sorted"], out["axes_sorted"], rtol=0, atol=1e-9)
    for F in out["F"]:
        assert_allclose(np.linalg.det(F), 1.0, rtol=1e-10)


def test_rhs_matches_stress_evolution_4_4():
    """dF/dt = L F implies d tau/dt = L tau + tau L^T + (2/G) D (4.4); check by differencing."""
    G = 0.3
    rng = np.random.default_rng(4)
    L0 = _random_traceless(3, 4)
    F = np.eye(3) + 0.2 * rng.normal(size=(3, 3))
    F /= np.cbrt(np.linalg.det(F))
    A0 = np.diag([1.2, 1.0, 0.8]) ** 2
    B0 = np.eye(3)
    state = naive.particle_state(F, L0, G, A0, B0)
    Lp = state["D"] + state["W"]
    dF = naive.rhs_deformation_gradient(0.0, F.ravel(), L0, G, A0, B0, 3).reshape(3, 3)
    h = 1e-6
    tau_plus = naive.particle_state(F + h * dF, L0, G, A0, B0)["tau"]
    tau_minus = naive.particle_state(F - h * dF, L0, G, A0, B0)["tau"]
    dtau = (tau_plus - tau_minus) / (2.0 * h)
    tau = state["tau"]
    expected = Lp @ tau + tau @ Lp.T + 2.0 / G * state["D"]
    assert_allclose(dtau, expected, rtol=0, atol=1e-7)
    assert abs(np.trace(state["D"])) < 1e-13
    assert_allclose(state["W"], -state["W"].T, rtol=0, atol=1e-15)
