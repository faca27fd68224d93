"""The benchmark's prototype right-hand side (baseline 3's second variant) is the same model.

``benchmarks/prototype.py`` integrates ``(A, tau)``, the package ``(log A, tau)``; on random
states its dtau/dt must equal the package's and its dA/dt the derivative of ``exp(Psi)`` along
the package's dPsi/dt (a central difference of ``scipy.linalg.expm``).
"""

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.special as ss

from helpers import model_rhs

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
prototype = importlib.import_module("prototype")


def test_carlson_rd_matches_scipy():
    rng = np.random.default_rng(3)
    for x, y, z in rng.uniform(1e-3, 1e2, size=(20, 3)):
        assert prototype.carlson_rd(x, y, z) == pytest.approx(ss.elliprd(x, y, z), rel=1e-14)


def test_jacobi_eigh_diagonalises():
    rng = np.random.default_rng(4)
    for _ in range(20):
        m = rng.normal(size=(3, 3))
        m = m + m.T
        w, v = prototype.jacobi_eigh(m)
        np.testing.assert_allclose(v @ np.diag(w) @ v.T, m, atol=1e-13)
        np.testing.assert_allclose(v.T @ v, np.eye(3), atol=1e-14)


def test_prototype_rhs_is_the_package_model():
    rng = np.random.default_rng(5)
    pairs = prototype.PAIRS
    l0 = np.zeros((3, 3))
    l0[0, 1] = 1.0
    l0[1, 0] = 0.3
    for _ in range(10):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        squared = np.exp(rng.uniform(-2.0, 2.0, 3))
        a = q @ np.diag(squared / np.prod(squared) ** (1.0 / 3.0)) @ q.T
        tau = rng.normal(size=(3, 3))
        tau = tau + tau.T
        g = 10 ** rng.uniform(-2.0, 1.0)
        two_over_g = 2.0 / g
        y_proto = np.array([a[i, j] for i, j in pairs] + [tau[i, j] for i, j in pairs])
        d_proto = np.empty(12)
        prototype.prototype_rhs(y_proto, d_proto, l0, two_over_g)
        psi = sl.logm(a).real
        y_pkg = np.array([psi[i, j] for i, j in pairs] + [tau[i, j] for i, j in pairs])
        d_pkg = model_rhs(3, g, l0)(y_pkg)
        np.testing.assert_allclose(d_proto[6:], d_pkg[6:], rtol=1e-10,
                                   atol=1e-10 * np.abs(d_pkg[6:]).max())
        d_psi = np.zeros((3, 3))
        for m, (i, j) in enumerate(pairs):
            d_psi[i, j] = d_psi[j, i] = d_pkg[m]
        eps = 1e-6
        d_a = (sl.expm(psi + eps * d_psi) - sl.expm(psi - eps * d_psi)) / (2.0 * eps)
        np.testing.assert_allclose(d_proto[:6], [d_a[i, j] for i, j in pairs], rtol=1e-8,
                                   atol=1e-8 * np.abs(d_a).max())
