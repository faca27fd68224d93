"""Carlson integrals against scipy.special (DLMF values) and against their integral definitions."""

import numpy as np
import pytest
import scipy.integrate as si
import scipy.special as sp

from softparticles.kernels.math.carlson import (
    carlson_rd,
    carlson_rd_cyclic,
    carlson_rd_dx,
    carlson_rf,
)


@pytest.mark.parametrize(
    ("func", "args", "expected"),
    [
        (carlson_rf, (1.0, 2.0, 0.0), 1.3110287771461),
        (carlson_rd, (0.0, 2.0, 1.0), 1.7972103521034),
        (carlson_rf, (2.0, 3.0, 4.0), 0.5840828416772),
        (carlson_rd, (2.0, 3.0, 4.0), 0.1651052729426),
    ],
)
def test_published_values(func, args, expected):
    assert func(*args) == pytest.approx(expected, abs=1e-12)


def test_against_scipy_over_twelve_decades():
    rng = np.random.default_rng(1)
    for _ in range(500):
        x = 10.0 ** rng.uniform(-6, 6, 3)
        cyc = carlson_rd_cyclic(*x)
        ref = (sp.elliprd(x[1], x[2], x[0]), sp.elliprd(x[2], x[0], x[1]),
               sp.elliprd(x[0], x[1], x[2]))
        np.testing.assert_allclose(cyc, ref, rtol=2e-15)
        assert carlson_rd(*x) == pytest.approx(ref[2], rel=2e-15)
        assert carlson_rf(*x) == pytest.approx(sp.elliprf(*x), rel=2e-15)


def _rd_dx_by_quadrature(x, y, z):
    # -3/4 int_0^inf (t+x)^-3/2 (t+y)^-1/2 (t+z)^-3/2 dt, with t = s^2 / (1 - s)^2 on [0, 1).
    def integrand(s):
        t = (s / (1.0 - s)) ** 2
        dt = 2.0 * s / (1.0 - s) ** 3
        return (t + x) ** -1.5 * (t + y) ** -0.5 * (t + z) ** -1.5 * dt

    val, _ = si.quad(integrand, 0.0, 1.0, epsabs=1e-15, epsrel=1e-13, limit=400)
    return -0.75 * val


@pytest.mark.parametrize(
    "xyz",
    [(1.0, 1.0, 1.0), (2.0, 0.5, 2.0), (2.0, 0.5, 2.0 * (1 + 1e-9)), (1e3, 1.0, 1e-3),
     (0.3, 7.0, 0.3000001), (5.0, 5.0, 0.2)],
)
def test_derivative_matches_its_integral(xyz):
    assert carlson_rd_dx(*xyz) == pytest.approx(_rd_dx_by_quadrature(*xyz), rel=1e-11)


def test_derivative_matches_central_difference():
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = 10.0 ** rng.uniform(-1, 1, 3)
        h = 1e-4 * x[0]
        # Richardson-extrapolated central difference of scipy's R_D: O(h^4) ~ 1e-16 relative.
        d1 = (sp.elliprd(x[0] + h, x[1], x[2]) - sp.elliprd(x[0] - h, x[1], x[2])) / (2 * h)
        d2 = (sp.elliprd(x[0] + 2 * h, x[1], x[2]) - sp.elliprd(x[0] - 2 * h, x[1], x[2])) / (4 * h)
        assert carlson_rd_dx(*x) == pytest.approx((4 * d1 - d2) / 3, rel=1e-8)
