"""Cessation and rest: the particle recovers its rest shape, in the linear limit exponentially.

References: the model linearised about the stress-free sphere (circle) relaxes with the single
time ``lambda = 3 G / 2`` (3-D) or ``G`` (2-D) (docs/linear-viscoelasticity.md); a stress-free
particle at rest has its reference shape (any orientation).
"""

import math

import numpy as np
import pytest

from softparticles import simulate
from softparticles.engine import evaluate_chunk
from test_batch import make_cases

RELAXATION_OVER_G = {2: 1.0, 3: 1.5}


def cessation_cases(dim, G, t_off, aspect_b=1.0, aspect_c=1.0, theta0=30.0):
    rows = [(g, aspect_b, aspect_c, theta0, "shear", None) for g in np.atleast_1d(G)]
    cases = make_cases(rows, dim)
    cases["protocol"] = "cessation"
    cases["t_off"] = t_off
    return cases


def run(cases, dim, **classification):
    integration = {"t_end": 400.0, "rtol": 1e-10, "atol": 1e-13}
    return evaluate_chunk(cases, dim, integration, classification, threads=2)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_round_particle_returns_to_a_round_shape(dim):
    result = run(cessation_cases(dim, [0.05, 0.5, 2.0], t_off=30.0), dim, rest_tol=1e-9)
    assert list(result.regime) == ["recovered"] * 3 and result.early_stop.all()
    assert (result.D_off > 0.04).all()
    np.testing.assert_array_less(result.D_final, 1e-8)
    np.testing.assert_allclose(result.aspect_final, 1.0, atol=1e-8)
    # For a round particle the deformation from the rest shape is the deformation itself.
    np.testing.assert_allclose(result.strain_off, result.D_off, rtol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_small_deformations_recover_with_the_linear_relaxation_time(dim):
    G = np.array([1e-3, 3e-3])
    result = run(cessation_cases(dim, G, t_off=1.0), dim, rest_tol=1e-9)
    assert (result.regime == "recovered").all()
    np.testing.assert_allclose(result.recovery_time, RELAXATION_OVER_G[dim] * G, rtol=1e-2)


@pytest.mark.parametrize("dim", [2, 3])
def test_an_ellipsoid_returns_to_its_reference_shape(dim):
    # Sheared into a different shape and orientation, then released: the semi-axes of the
    # stress-free reference come back, in another orientation.
    ref = (1.8, 1.0 / 1.8) if dim == 2 else (1.6, 0.9, 1.0 / (1.6 * 0.9))
    t = np.array([0.0, 6.0, 100.0])
    df = simulate(0.6, dim=dim, axes=ref, orientation_deg=(20.0, 10.0, 5.0)[:1 if dim == 2
                                                                            else 3],
                  protocol="cessation", t_off=6.0, t_end=100.0, t_eval=t, rtol=1e-11,
                  atol=1e-13)
    semi_axes = ["a", "b"] if dim == 2 else ["a", "b", "c"]
    final = np.sort(df[semi_axes].iloc[-1].to_numpy())
    np.testing.assert_allclose(final, np.sort(ref), rtol=1e-8)
    assert not np.allclose(np.sort(df[semi_axes].iloc[1].to_numpy()), np.sort(ref), rtol=1e-2)
    assert abs(df.theta.iloc[-1] - math.radians(20.0)) > 0.1  # the orientation has changed
    tau = df[[c for c in df.columns if c.startswith("tau_") and c[-1].isdigit()]]
    np.testing.assert_allclose(tau.iloc[-1].fillna(0.0), 0.0, atol=1e-8)
    result = run(cessation_cases(dim, 0.6, t_off=6.0, aspect_b=ref[1] / ref[0],
                                 aspect_c=ref[-1] / ref[0], theta0=20.0), dim, rest_tol=1e-9)
    assert result.regime.iloc[0] == "recovered"
    assert result.aspect_final.iloc[0] == pytest.approx(max(ref) / min(ref), rel=1e-7)
    assert result.strain_final.iloc[0] < 1e-9 < result.strain_off.iloc[0]


@pytest.mark.parametrize("dim", [2, 3])
def test_a_small_initial_stress_relaxes_exponentially_at_rest(dim):
    # Linearised about the stress-free sphere: d tau/dt = -tau / lambda for a traceless tau,
    # and the shape tends to the reference shape, Psi = log A -> -G tau0.
    G = 0.4
    tau0 = 1e-5 * (np.array([[0.0, 1.0], [1.0, 0.0]]) if dim == 2 else
                   np.array([[0.3, 1.0, -0.2], [1.0, -0.5, 0.4], [-0.2, 0.4, 0.2]]))
    lam = RELAXATION_OVER_G[dim] * G
    t = np.linspace(0.0, 3.0, 7)
    df = simulate(G, dim=dim, protocol="rest", tau0=tau0, t_end=3.0, t_eval=t, rtol=1e-12,
                  atol=1e-16)
    np.testing.assert_allclose(df.tau_12, tau0[0, 1] * np.exp(-t / lam), rtol=1e-4)
    np.testing.assert_allclose(df.tau_11, tau0[0, 0] * np.exp(-t / lam), atol=1e-4 * 1e-5)
    psi_12_end = df.A_12.iloc[-1]  # A = exp(Psi) = I + Psi to first order
    assert psi_12_end == pytest.approx(-G * tau0[0, 1] * (1 - math.exp(-3.0 / lam)), rel=1e-4)
    np.testing.assert_array_equal(df.rate, 0.0)


@pytest.mark.parametrize("protocol", ["oscillatory", "cessation"])
def test_a_spent_cpu_budget_ends_a_protocols_case_with_status_budget(protocol):
    # The step loop's CPU budget holds for every observer: 1 ns is spent at the first check,
    # attempt 64; the case is failed, not periodic or recovered.
    cases = cessation_cases(2, [0.05, 0.5], t_off=30.0)
    if protocol == "oscillatory":
        cases = cases.drop(columns="t_off").assign(protocol="oscillatory", omega=0.3)
    integration = {"t_end": 400.0, "rtol": 1e-10, "atol": 1e-13, "max_cpu_seconds": 1e-9}
    result = evaluate_chunk(cases, 2, integration, {}, threads=2)
    assert list(result.status) == ["budget"] * 2
    assert list(result.regime) == ["failed"] * 2
    assert list(result.n_steps + result.n_rejected) == [64] * 2
