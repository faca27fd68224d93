"""Oscillatory shear against the closed forms of docs/linear-viscoelasticity.md.

* Small amplitude: the complex intrinsic viscosity of the model linearised about the stress-free
  sphere (circle in 2-D) is that of one relaxation time,
  ``eta* = eta_inf + (eta_0 - eta_inf) / (1 + i omega lambda)``, with ``eta_0 = 5/2``,
  ``eta_inf = -5/3``, ``lambda = 3 G / 2`` in 3-D and ``eta_0 = 2``, ``eta_inf = -2``,
  ``lambda = G`` in 2-D; the studies' oscillatory analysis reproduces it to 1e-4 over four
  decades of the Deborah number ``De = omega G``.
* Slow oscillation at finite amplitude (De -> 0): the particle follows the steady state of the
  instantaneous rate, so the first harmonic is the average of the steady-shear intrinsic
  viscosity over a cycle, ``eta' = (4/pi) int_0^(pi/2) cos^2(phi) mu'(G cos phi) dphi``, with
  the closed form ``mu' = 2 (1 - G^2)`` (5.6) in 2-D (then ``eta' = 2 - 3 G^2 / 2``) and
  Roscoe's (1967) steady solution in 3-D.
"""

import math

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import quad

from softparticles.engine import evaluate_chunk
from softparticles.roscoe import roscoe_steady_state
from test_batch import make_cases

DE = (1e-2, 1e-1, 1.0, 10.0, 100.0)


def complex_viscosity(dim, De):
    """The closed form eta* = eta' - i eta'' of the linearised model (kappa = 0)."""
    eta_0, eta_inf, lam_over_g = (2.5, -5.0 / 3.0, 1.5) if dim == 3 else (2.0, -2.0, 1.0)
    return eta_inf + (eta_0 - eta_inf) / (1.0 + 1j * lam_over_g * De)


def oscillatory_cases(dim, G, omega, aspect_b=1.0, theta0=0.0):
    """Shear cases of the oscillatory protocol, one per (G, omega) pair."""
    G, omega = np.broadcast_arrays(np.atleast_1d(G).astype(float),
                                   np.atleast_1d(omega).astype(float))
    rows = [(g, aspect_b, 1.0, theta0, "shear", None) for g in G]
    cases = make_cases(rows, dim)
    cases["protocol"] = "oscillatory"
    cases["omega"] = omega
    return cases


def run(cases, dim, rtol=1e-9, **classification):
    integration = {"t_end": math.inf, "rtol": rtol, "atol": rtol * 1e-3, "max_steps": 10**7}
    return evaluate_chunk(cases, dim, integration, {"max_cycles": 2000, **classification},
                          threads=2)


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_small_amplitude_oscillation_is_the_linear_theory(dim):
    strain_amplitude = 1e-3
    omega = 1.0 / strain_amplitude
    De = np.array(DE)
    result = run(oscillatory_cases(dim, De / omega, omega), dim, periodic_tol=1e-7)
    assert (result.regime == "periodic").all() and (result.status == "ok").all()
    eta = complex_viscosity(dim, De)
    scale = np.abs(eta)
    np.testing.assert_array_less(np.abs(result.eta_prime - eta.real) / scale, 1e-4)
    np.testing.assert_array_less(np.abs(result.eta_double_prime + eta.imag) / scale, 1e-4)
    np.testing.assert_allclose(result.G_prime, omega * result.eta_double_prime, rtol=1e-14)
    np.testing.assert_allclose(result.G_double_prime, omega * result.eta_prime, rtol=1e-14)
    # A linear response has no third harmonic; Einstein's 2.5 (2 in 2-D) as omega -> 0.
    np.testing.assert_array_less(result.I3_I1, 1e-5)
    assert result.eta_prime.iloc[0] == pytest.approx(2.5 if dim == 3 else 2.0, abs=1e-3)


def _quasi_steady_eta(mu_steady, G):
    """The first harmonic of Xi_12 when the particle follows the steady state at every rate."""
    value, _ = quad(lambda phi: math.cos(phi) ** 2 * mu_steady(G * math.cos(phi)), 0.0,
                    0.5 * math.pi, epsabs=1e-12)
    return 4.0 / math.pi * value


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_slow_oscillation_approaches_the_steady_shear_viscosity(dim):
    G, De = 0.3, 1e-2
    if dim == 2:
        expected = _quasi_steady_eta(lambda g: 2.0 * (1.0 - g * g), G)
        assert expected == pytest.approx(2.0 - 1.5 * G * G, rel=1e-12)
    else:
        expected = _quasi_steady_eta(
            lambda g: roscoe_steady_state(g).mu_int if g > 1e-6 else 2.5, G)
    result = run(oscillatory_cases(dim, G, De / G), dim, rtol=1e-8, periodic_tol=1e-6)
    assert (result.regime == "periodic").all()
    assert result.eta_prime.iloc[0] == pytest.approx(expected, abs=1e-3)
    assert abs(result.eta_double_prime.iloc[0]) < 10.0 * De  # O(De): the lag of the state


def test_oscillatory_analysis_is_not_fooled_by_the_forcing():
    # An elongated particle swung through a large strain turns back and forth with the flow:
    # periodic, never "tumbling" or "trembling"; a sphere at small amplitude likewise.
    cases = pd.concat([oscillatory_cases(2, 0.05, 0.2, aspect_b=0.4),
                       oscillatory_cases(2, 0.05, 5.0)], ignore_index=True)
    cases["case_id"] = np.arange(len(cases))
    result = run(cases, 2, rtol=1e-7, periodic_tol=1e-5)
    assert list(result.regime) == ["periodic", "periodic"]
    assert result.theta_max.iloc[0] - result.theta_min.iloc[0] > 0.5  # a wide swing
    assert result.early_stop.all()
