"""The flow protocols with every material: viscous (Kelvin-Voigt) and Gent particles.

References, none taken from the engine's output:

* small-amplitude oscillation of a viscous particle: the closed form of the linearised model
  for any viscosity ratio kappa (docs/linear-viscoelasticity.md, section 2), written here from
  the sphere's (circle's) shape tensor ``P = c K`` alone; its high-frequency limit is checked
  against Eshelby's dilute viscosity of a Newtonian inclusion, ``5 (kappa - 1) / (3 + 2 kappa)``
  in 3-D and ``2 (kappa - 1) / (1 + kappa)`` in 2-D;
* cessation: a stress-free particle at rest has its reference shape (any orientation), and a
  small deformation relaxes with the linear time ``lambda = G (1 + 2 (kappa - 1) c) / (2 c)``;
* large-amplitude oscillation of a Gent particle: the periodic response of an initially round
  particle in shear has the symmetry of shear reversal (the reflection x2 -> -x2 maps g to -g),
  ``Xi_12(t + T/2) = -Xi_12(t)`` and ``N1(t + T/2) = N1(t)``, and its first harmonic computed
  independently (trapezoidal rule over one period of a ``simulate`` trajectory) is the study's.
"""

import math

import numpy as np
import pytest

from softparticles import simulate
from softparticles.engine import evaluate_chunk
from test_batch import make_cases

#: The eigenvalue c of P (3.17) of the sphere (3-D) and the circle (2-D, plane strain) on
#: traceless symmetric tensors.
SPHERE_P = {3: 1.0 / 5.0, 2: 1.0 / 4.0}
DE = (1e-2, 1e-1, 1.0, 10.0, 100.0)


def linear_complex_viscosity(dim, De, G, kappa):
    """eta* = eta' - i eta'' of the model linearised about the stress-free sphere (circle).

    tau relaxes as ``lambda d tau/dt + tau = D0 / c`` with
    ``lambda = G (1 + 2 (kappa - 1) c) / (2 c)``; ``Xi = beta D0 + (1 - beta c) tau`` with
    ``beta = 2 (kappa - 1) / (1 + 2 (kappa - 1) c)``.
    """
    c = SPHERE_P[dim]
    omega = De / G
    denominator = 1.0 + 2.0 * (kappa - 1.0) * c
    lam = G * denominator / (2.0 * c)
    beta = 2.0 * (kappa - 1.0) / denominator
    tau_hat = (1.0 / c) / (1.0 + 1j * omega * lam)  # per unit D_hat
    return 0.5 * (beta + (1.0 - beta * c) * tau_hat)  # Xi_hat_12 / (2 D_hat_12)


def test_the_closed_form_has_the_known_limits():
    # Independent of the engine: the reference itself, against Einstein and Eshelby.
    for kappa in (0.0, 0.4, 1.0, 4.0, 1e8):
        low = linear_complex_viscosity(3, 1e-12, 1.0, kappa)
        high = linear_complex_viscosity(3, 1e12, 1.0, kappa)
        assert low.real == pytest.approx(2.5, rel=1e-10)
        assert high.real == pytest.approx(5.0 * (kappa - 1.0) / (3.0 + 2.0 * kappa), abs=1e-9)
        assert linear_complex_viscosity(2, 1e-12, 1.0, kappa).real == pytest.approx(2.0)
        assert linear_complex_viscosity(2, 1e12, 1.0, kappa).real == pytest.approx(
            2.0 * (kappa - 1.0) / (1.0 + kappa), abs=1e-9)
    # kappa = 0: the seed's relaxation times 3 G / 2 and G (the phase is 45 deg at omega lambda
    # = 1).
    for dim, lam_over_g in ((3, 1.5), (2, 1.0)):
        eta = linear_complex_viscosity(dim, 1.0 / lam_over_g, 1.0, 0.0)
        eta_0, eta_inf = (2.5, -5.0 / 3.0) if dim == 3 else (2.0, -2.0)
        assert eta.real == pytest.approx(eta_inf + 0.5 * (eta_0 - eta_inf))
        assert -eta.imag == pytest.approx(0.5 * (eta_0 - eta_inf))


def _cases(dim, G, protocol, kappa=0.0, material="neo_hookean", Jm=math.inf, aspect_b=1.0,
           aspect_c=1.0, theta0=0.0, **protocol_columns):
    G = np.atleast_1d(np.asarray(G, dtype=float))
    kappa = np.broadcast_to(np.asarray(kappa, dtype=float), G.shape)
    cases = make_cases([(g, aspect_b, aspect_c, theta0, "shear", None) for g in G], dim)
    cases["viscosity_ratio"] = kappa
    cases["material"] = material
    cases["Jm"] = Jm
    cases["protocol"] = protocol
    for name, value in protocol_columns.items():
        cases[name] = np.broadcast_to(np.asarray(value, dtype=float), G.shape)
    return cases


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_small_amplitude_oscillation_of_a_viscous_particle_is_the_linear_theory(dim):
    strain_amplitude = 1e-3
    omega = 1.0 / strain_amplitude
    kappas = (0.4, 4.0)
    De = np.tile(DE, len(kappas))
    kappa = np.repeat(kappas, len(DE))
    G = De / omega
    cases = _cases(dim, G, "oscillatory", kappa=kappa, omega=omega)
    cases["case_id"] = np.arange(len(cases))
    integration = {"t_end": math.inf, "rtol": 1e-9, "atol": 1e-12, "max_steps": 10**7}
    result = evaluate_chunk(cases, dim, integration, {"max_cycles": 2000, "periodic_tol": 1e-7},
                            threads=2)
    assert (result.regime == "periodic").all() and (result.status == "ok").all()
    eta = linear_complex_viscosity(dim, De, G, kappa)
    scale = np.abs(eta)
    np.testing.assert_array_less(np.abs(result.eta_prime - eta.real) / scale, 1e-4)
    np.testing.assert_array_less(np.abs(result.eta_double_prime + eta.imag) / scale, 1e-4)
    np.testing.assert_array_less(result.I3_I1, 1e-5)
    # The viscosity changes the response: kappa = 4 is far from the elastic particle's curve.
    elastic = linear_complex_viscosity(dim, De, G, 0.0)
    assert np.max(np.abs(result.eta_prime - elastic.real) / np.abs(elastic)) > 0.1


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("particle", [{"viscosity_ratio": 2.0},
                                      {"material": "gent", "Jm": 1.5},
                                      {"viscosity_ratio": 0.5, "material": "gent", "Jm": 3.0}])
def test_viscous_and_gent_ellipsoids_return_to_their_reference_shape(dim, particle):
    ref = (1.8, 1.0 / 1.8) if dim == 2 else (1.6, 0.9, 1.0 / (1.6 * 0.9))
    angles = (20.0, 10.0, 5.0)[:1 if dim == 2 else 3]
    t = np.array([0.0, 6.0, 150.0])
    df = simulate(0.6, dim=dim, axes=ref, orientation_deg=angles, protocol="cessation",
                  t_off=6.0, t_end=150.0, t_eval=t, rtol=1e-11, atol=1e-13, **particle)
    assert df.attrs["status"] == "ok"
    assert df.attrs["protocol"] == "cessation"
    assert df.attrs["material"] == particle.get("material", "neo_hookean")
    semi_axes = ["a", "b"] if dim == 2 else ["a", "b", "c"]
    np.testing.assert_allclose(np.sort(df[semi_axes].iloc[-1].to_numpy()), np.sort(ref),
                               rtol=1e-8)
    assert not np.allclose(np.sort(df[semi_axes].iloc[1].to_numpy()), np.sort(ref), rtol=1e-2)
    tau = df[[c for c in df.columns if c.startswith("tau_") and c[-1].isdigit()]]
    np.testing.assert_allclose(tau.iloc[-1].fillna(0.0), 0.0, atol=1e-8)
    # The same case as a study's cessation case.
    cases = _cases(dim, 0.6, "cessation", kappa=particle.get("viscosity_ratio", 0.0),
                   material=particle.get("material", "neo_hookean"),
                   Jm=particle.get("Jm", math.inf), aspect_b=ref[1] / ref[0],
                   aspect_c=ref[-1] / ref[0], theta0=20.0, t_off=6.0)
    result = evaluate_chunk(cases, dim, {"t_end": 400.0, "rtol": 1e-10, "atol": 1e-13},
                            {"rest_tol": 1e-9}, threads=2)
    assert result.regime.iloc[0] == "recovered" and result.status.iloc[0] == "ok"
    assert result.aspect_final.iloc[0] == pytest.approx(max(ref) / min(ref), rel=1e-7)
    assert result.strain_final.iloc[0] < 1e-9 < result.strain_off.iloc[0]


@pytest.mark.parametrize("dim", [2, 3])
def test_a_round_gent_particle_returns_to_a_round_shape(dim):
    cases = _cases(dim, [0.5, 2.0], "cessation", material="gent", Jm=1.0, t_off=30.0)
    result = evaluate_chunk(cases, dim, {"t_end": 400.0, "rtol": 1e-10, "atol": 1e-13},
                            {"rest_tol": 1e-9}, threads=2)
    assert list(result.regime) == ["recovered"] * 2 and result.early_stop.all()
    assert (result.D_off > 0.1).all()
    np.testing.assert_allclose(result.aspect_final, 1.0, atol=1e-8)


@pytest.mark.parametrize("dim", [2, 3])
def test_small_deformations_of_a_viscous_particle_recover_with_the_linear_time(dim):
    G = np.array([1e-3, 3e-3])
    kappa = 3.0
    cases = _cases(dim, G, "cessation", kappa=kappa, t_off=1.0)
    result = evaluate_chunk(cases, dim, {"t_end": 400.0, "rtol": 1e-10, "atol": 1e-13},
                            {"rest_tol": 1e-9}, threads=2)
    assert (result.regime == "recovered").all()
    c = SPHERE_P[dim]
    np.testing.assert_allclose(result.recovery_time, G * (1.0 + 2.0 * (kappa - 1.0) * c)
                               / (2.0 * c), rtol=1e-2)


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_a_gent_particle_in_laos_reaches_a_periodic_response(dim):
    G, Jm, strain_amplitude = 0.5, 2.0, 5.0
    omega = 1.0 / strain_amplitude
    period = 2.0 * math.pi / omega
    cases = _cases(dim, G, "oscillatory", material="gent", Jm=Jm, omega=omega)
    result = evaluate_chunk(cases, dim, {"t_end": math.inf, "rtol": 1e-9, "atol": 1e-12},
                            {"periodic_tol": 1e-7}, threads=2)
    row = result.iloc[0]
    assert row.regime == "periodic" and row.status == "ok" and row.early_stop
    assert row.I3_I1 > 1e-2  # far from the linear response
    # The trajectory over the cycles after the study's settling time: periodic, with the
    # symmetry of shear reversal.
    n_cycles = math.ceil(row.settling_time / period) + 2
    t0 = (n_cycles - 1) * period
    n = 400
    t = np.concatenate([np.linspace(0.0, t0, 3)[:-1], t0 + period * np.arange(n + 1) / n])
    df = simulate(G, dim=dim, protocol="oscillatory", omega=omega, material="gent", Jm=Jm,
                  t_end=t[-1], t_eval=t, rtol=1e-10, atol=1e-13)
    assert df.attrs["status"] == "ok"
    cycle = df.iloc[2:].reset_index(drop=True)
    xi, n1 = cycle.Xi_12.to_numpy(), cycle.N1.to_numpy()
    scale = np.max(np.abs(xi))
    np.testing.assert_allclose(xi[n // 2:], -xi[:n // 2 + 1], atol=1e-6 * scale)
    np.testing.assert_allclose(n1[n // 2:], n1[:n // 2 + 1], atol=1e-6 * np.max(np.abs(n1)))
    # The Gent particle stays below its extensibility limit: I1 - 3 < Jm.
    # For an initially round particle B = A, whose eigenvalues are the squared semi-axes.
    i1 = (cycle[["a", "b"] + (["c"] if dim == 3 else [])] ** 2).sum(axis=1) + (3 - dim)
    assert (i1 - 3.0 < Jm).all()
    # First harmonic by the (spectrally accurate) periodic trapezoidal rule.
    phase = omega * cycle.t.to_numpy()
    eta_prime = 2.0 / n * np.sum((xi * np.cos(phase))[:-1])
    eta_double_prime = 2.0 / n * np.sum((xi * np.sin(phase))[:-1])
    assert row.eta_prime == pytest.approx(eta_prime, rel=1e-5, abs=1e-6 * scale)
    assert row.eta_double_prime == pytest.approx(eta_double_prime, rel=1e-5, abs=1e-6 * scale)
    # Stiffer than the neo-Hookean particle at the same G: smaller peak deformation.
    neo = simulate(G, dim=dim, protocol="oscillatory", omega=omega, t_end=t[-1], t_eval=t,
                   rtol=1e-10, atol=1e-13)
    assert cycle.D.max() < neo.iloc[2:].D.max()
