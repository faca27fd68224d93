"""The right-hand side against the independent deformation-gradient formulation in naive.py."""

import numpy as np
import pytest
import scipy.integrate as si

import naive
from helpers import SYM3, model_rhs, pack_state, random_rotation


def _log_derivative(a, a_rate):
    """d(log A)/dt = int_0^inf (A + s I)^-1 dA/dt (A + s I)^-1 ds (integral representation)."""
    eye = np.eye(a.shape[0])

    def integrand(u):
        s = u / (1.0 - u)
        inv = np.linalg.inv(a + s * eye)
        return inv @ a_rate @ inv / (1.0 - u) ** 2

    val, _ = si.quad_vec(integrand, 0.0, 1.0, epsabs=1e-13, epsrel=1e-12)
    return val


def _pack_unique(dim, psi, tau):
    pairs = ((0, 0), (1, 1), (0, 1)) if dim == 2 else SYM3
    return np.array([psi[i, j] for i, j in pairs] + [tau[i, j] for i, j in pairs])


def _random_case(rng, dim, G):
    q = random_rotation(rng, dim)
    axes = np.exp(rng.uniform(-1.2, 1.2, dim))
    shape = q @ np.diag(axes**2) @ q.T
    # A neo-Hookean stress: tau = (B - I)/G with B positive definite.
    qb = random_rotation(rng, dim)
    finger = qb @ np.diag(np.exp(rng.uniform(-0.8, 0.8, dim))) @ qb.T
    tau = (finger - np.eye(dim)) / G
    l0 = rng.normal(size=(dim, dim))
    l0 -= np.trace(l0) / dim * np.eye(dim)
    return shape, tau, finger, l0


@pytest.mark.parametrize("dim", [2, 3])
def test_strain_rate_vorticity_and_stress_rate_match_reference(dim):
    rng = np.random.default_rng(10 + dim)
    for G in (0.05, 0.7, 4.0):
        for _ in range(6):
            shape, tau, finger, l0 = _random_case(rng, dim, G)
            ref = naive.particle_state(np.eye(dim), l0, G, shape, finger)
            l0_3 = np.zeros((3, 3))
            l0_3[:dim, :dim] = l0
            y = pack_state(dim, shape, tau)
            f = model_rhs(dim, G, l0_3)
            dydt = f(y)
            ws = f.ws
            d_lab = ws[0] @ ws[2] @ ws[0].T
            w_lab = ws[0] @ ws[3] @ ws[0].T
            scale = 1.0 + np.max(np.abs(tau))
            np.testing.assert_allclose(d_lab[:dim, :dim], ref["D"], atol=1e-12 * scale)
            np.testing.assert_allclose(w_lab[:dim, :dim], ref["W"], atol=1e-12 * scale)
            lp = ref["D"] + ref["W"]
            # (4.4) and (4.1)-(4.3) as dA/dt = L A + A L^T, mapped to d(log A)/dt.
            tau_rate = lp @ tau + tau @ lp.T + 2.0 / G * ref["D"]
            shape_rate = lp @ shape + shape @ lp.T
            psi_rate = _log_derivative(shape, shape_rate)
            expected = _pack_unique(dim, psi_rate, tau_rate)
            np.testing.assert_allclose(dydt, expected, atol=1e-11 * scale**2)


@pytest.mark.parametrize("dim", [2, 3])
def test_regular_at_a_sphere(dim):
    # Exactly round shape: the spin formula (4.3) would divide by zero, the kernel must not.
    for offset in (0.0, 1e-14, 1e-9):
        shape = np.eye(dim)
        shape[0, 0] += offset
        y = pack_state(dim, shape, np.zeros((dim, dim)))
        dydt = model_rhs(dim, 0.3)(y)
        assert np.all(np.isfinite(dydt))
        # Sphere, no stress: D^p = (I - 2K/5)^-1 D0 = 5/3 D0, so d(log A)/dt = 2 D^p.
        k = 1.0 / 5.0 if dim == 3 else 1.0 / 4.0
        d12 = 0.5 / (1.0 - 2.0 * k)
        assert dydt[3 if dim == 3 else 2] == pytest.approx(2.0 * d12, abs=1e-8)


def test_quadrature_path_gives_the_same_rhs():
    rng = np.random.default_rng(12)
    shape, tau, _, l0 = _random_case(rng, 3, 0.5)
    y = pack_state(3, shape, tau)
    out = [model_rhs(3, 0.5, l0, shape_tensors=method)(y) for method in (0, 1)]
    np.testing.assert_allclose(out[0], out[1], atol=1e-11 * (1 + np.max(np.abs(tau))) ** 2)
