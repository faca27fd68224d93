"""Steady states by Newton's method against closed forms, long integrations and Roscoe (1967)."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

import naive
from softparticles import simulate
from softparticles.flows import named_velocity_gradient
from softparticles.roscoe import (
    roscoe_curve,
    roscoe_from_alpha1,
    roscoe_integrals,
    roscoe_steady_state,
)
from softparticles.steady import (
    ContinuationError,
    SteadyBranchWarning,
    SteadyState,
    neutral_G,
    steady_state,
    steady_state_curve,
)

G_3D = (0.05, 0.2, 0.4, 0.88, 1.5)


# --------------------------------------------------------------------------------------------
# 2-D: the closed forms (5.1)-(5.8)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("G", [1e-3, 0.01, 0.1, 0.5, 1.0, 3.0])
def test_2d_shear_matches_the_closed_form(G):
    s = steady_state(G, dim=2)
    ref = naive.steady_2d_shear(G)
    pairs = (("omega1", "omega"), ("theta", "theta"), ("tau_aa", "tau11_principal"),
             ("tau_bb", "tau22_principal"), ("D12", "D12_principal"),
             ("W12", "W12_principal"), ("D", "deformation"), ("mu_int", "mu_int"), ("N1", "N1"))
    for ours, theirs in pairs:
        assert getattr(s, ours) == pytest.approx(ref[theirs], rel=1e-10, abs=1e-10), ours
    # (5.4): tau_12 = D_11 = D_22 = 0 in the principal axes; ab = 1.
    assert s.strain_rate[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert s.strain_rate[1, 1] == pytest.approx(0.0, abs=1e-12)
    assert s.a * s.b == pytest.approx(1.0, rel=1e-14)
    assert math.isnan(s.omega2) and math.isnan(s.N2) and math.isnan(s.c)


def test_2d_shear_from_a_poor_guess_and_by_continuation():
    # Newton from far away (the damping at work), and the curve against the closed form.
    s = steady_state(0.7, dim=2, guess=(0.9, 0.1))
    assert s.omega1 == pytest.approx(naive.steady_2d_shear(0.7)["omega"], rel=1e-12)
    G = np.geomspace(0.01, 5.0, 15)
    curve = steady_state_curve(G, dim=2)
    assert curve.converged.all()
    ref = [naive.steady_2d_shear(g) for g in G]
    np.testing.assert_allclose(curve.omega1, [r["omega"] for r in ref], rtol=1e-10)
    np.testing.assert_allclose(curve.theta, [r["theta"] for r in ref], rtol=1e-10)
    np.testing.assert_allclose(curve.mu_int, [r["mu_int"] for r in ref], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(curve.N1, [r["N1"] for r in ref], rtol=1e-10)


def test_2d_planar_extension_closed_form_and_critical_G():
    # With theta = 0, D^p = 0 needs P tau = D0: (1 - omega)/(1 + omega) = 2G, so the steady
    # state exists only for G < 1/2 (the particle stretches without bound beyond).
    G = np.array([0.05, 0.2, 0.4, 0.45, 0.6, 0.8])
    with pytest.warns(SteadyBranchWarning, match=r"branch ends near G = 0\.5"):
        curve = steady_state_curve(G, flow="planar_extension", dim=2)
    ok = curve.converged.to_numpy()
    assert ok.tolist() == [True, True, True, True, False, False]
    np.testing.assert_allclose(curve.omega1[ok], (1 - 2 * G[ok]) / (1 + 2 * G[ok]), rtol=1e-10)
    np.testing.assert_allclose(curve.theta[ok], 0.0, atol=1e-12)
    assert curve.attrs["G_reached"] == pytest.approx(0.5, abs=1e-4)
    assert curve.attrs["G_reached"] < 0.5
    assert "no steady state" in curve.attrs["failure"]


def test_2d_neutral_G_is_one():
    assert neutral_G(dim=2) == pytest.approx(1.0, abs=1e-11)


# --------------------------------------------------------------------------------------------
# 3-D: long integrations, limits, the neutral G
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def curve_3d():
    return steady_state_curve(G_3D)


@pytest.mark.parametrize("G", G_3D)
def test_3d_shear_agrees_with_long_time_integration(G, curve_3d):
    # The approach to steady state is slowest at large G (t_end = 200 leaves < 1e-9 at 1.5).
    s = steady_state(G)
    end = simulate(G, t_end=200.0, n_out=2, rtol=1e-10, atol=1e-12).iloc[-1]
    for name in ("omega1", "omega2", "theta", "mu_int", "N1", "N2", "tau_aa", "tau_bb",
                 "tau_cc"):
        assert getattr(end, name) == pytest.approx(getattr(s, name), abs=1e-7), name
    assert end.tau_ab == pytest.approx(0.0, abs=1e-8)  # (4.7)
    row = curve_3d[curve_3d.G == G].iloc[0]  # continuation lands on the same solution
    for name in ("omega1", "omega2", "theta", "mu_int", "N1", "N2"):
        assert row[name] == pytest.approx(getattr(s, name), rel=1e-11, abs=1e-12), name


def test_3d_shear_small_G_limits():
    # Einstein's 5/2 and D = (a - b)/(a + b) ~ 1.25 G (the paper reads 1.24 G off figure 7c).
    s = steady_state(1e-4)
    assert s.mu_int == pytest.approx(2.5, abs=1e-6)
    assert s.D / 1e-4 == pytest.approx(1.25, abs=1e-6)
    assert s.theta == pytest.approx(math.pi / 4, abs=1e-4)
    assert s.omega1 == pytest.approx(1 - 2.5e-4, abs=1e-6)
    # c grows above the initial radius (figure 6b); a b c = 1.
    assert s.c > 1.0
    assert s.a * s.b * s.c == pytest.approx(1.0, rel=1e-14)


def test_3d_shear_trends_along_the_curve():
    curve = steady_state_curve(np.geomspace(0.01, 5.0, 30))
    assert curve.converged.all()
    # Figure 7: stretching and aligning with the flow as G grows; figure 8: N1 > 0 > N2.
    assert np.all(np.diff(curve.omega1) < 0) and np.all(np.diff(curve.theta) < 0)
    assert np.all(np.diff(curve.mu_int) < 0)
    assert np.all(curve.N1 > 0) and np.all(curve.N2 < 0)
    assert np.all(curve.omega2 > curve.omega1)
    assert np.all(curve.iterations <= 10)
    assert np.all(curve.residual <= 1e-12)


def test_3d_neutral_G():
    g0 = neutral_G()
    print(f"neutral G (3-D sphere in simple shear): {g0:.12f}")
    assert 0.87 < g0 < 0.885  # "approximately 0.88" (section 6)
    assert abs(steady_state(g0).mu_int) < 1e-10
    assert steady_state(g0 - 1e-3).mu_int > 0.0 > steady_state(g0 + 1e-3).mu_int
    end = simulate(g0, t_end=200.0, n_out=2, rtol=1e-10, atol=1e-12).iloc[-1]
    assert abs(end.mu_int) < 1e-7


def test_steady_states_satisfy_the_full_rate_equations():
    # Independent of the solver: with A = diag(a^2, b^2, c^2) in the particle's axes and
    # tau = (A - I)/G, the slow reference's D^p, W^p (Eshelby route, numpy) must make
    # dA/dt = L A + A L^T and (4.4) vanish: a true steady state of the ODEs.
    cases = [(3, "shear", None, 0.4), (3, "shear", None, 1.5), (3, "mixed", 0.5, 0.2),
             (3, "mixed", -0.5, 1.0), (3, "planar_extension", None, 0.2),
             (3, "uniaxial_extension", None, 0.25), (3, "biaxial_extension", None, 0.2),
             (2, "shear", None, 0.8), (2, "mixed", 0.3, 0.4)]
    for dim, flow, lam, G in cases:
        s = steady_state(G, flow=flow, dim=dim, lam=lam)
        axes = np.array([s.a, s.b, s.c][:dim])
        q = s.frame[:dim, :dim]
        A = q @ np.diag(axes**2) @ q.T
        F = q @ np.diag(axes) @ q.T  # any F with F F^T = A
        l0 = named_velocity_gradient(flow, lam)[:dim, :dim]
        st = naive.particle_state(F, l0, G, np.eye(dim), np.eye(dim))
        lp = st["D"] + st["W"]
        dA = lp @ A + A @ lp.T
        dtau = lp @ st["tau"] + st["tau"] @ lp.T + (2.0 / G) * st["D"]
        assert np.max(np.abs(dA)) < 1e-9, (dim, flow, lam, G)
        assert np.max(np.abs(dtau)) < 1e-9 * max(1.0, np.max(np.abs(st["tau"]))), (flow, G)
        np.testing.assert_allclose(st["Xi"], s.xi[:dim, :dim], atol=1e-9)


@pytest.mark.parametrize(("flow", "lam", "G", "t_end"),
                         [("planar_extension", None, 0.2, 100.0), ("mixed", 0.5, 0.2, 100.0),
                          ("mixed", -0.5, 1.0, 300.0)])
def test_3d_other_flows_agree_with_integration(flow, lam, G, t_end):
    s = steady_state(G, flow=flow, lam=lam)
    end = simulate(G, flow=flow, lam=lam, t_end=t_end, n_out=2, rtol=1e-10,
                   atol=1e-12).iloc[-1]
    for name in ("omega1", "omega2", "theta", "N1"):
        assert getattr(end, name) == pytest.approx(getattr(s, name), abs=1e-7), name


def test_3d_planar_extension_has_a_fold():
    # Steady states end at a fold near G = 0.26605 (found by continuation); above it the
    # particle stretches without bound (checked by integration at G = 0.3).
    with pytest.warns(SteadyBranchWarning, match=r"ends near G = 0\.266"):
        curve = steady_state_curve([0.1, 0.2, 0.26, 0.28, 0.3], flow="planar_extension")
    assert curve.converged.tolist() == [True, True, True, False, False]
    assert 0.2660 < curve.attrs["G_reached"] < 0.2661
    df = simulate(0.3, flow="planar_extension", t_end=15.0, n_out=4, max_aspect=np.inf)
    assert np.all(np.diff(np.log(df.omega1)) < -2.0)  # b/a falls ever faster, ~1e-6 at t = 15
    assert df.omega1.iloc[-1] < 1e-5
    with pytest.raises(ContinuationError, match="no steady state found"):
        steady_state(0.3, flow="planar_extension")


# --------------------------------------------------------------------------------------------
# Roscoe (1967)
# --------------------------------------------------------------------------------------------


def test_roscoe_integrals():
    # Sphere: g'' = 4/15, g'_3 = 2/5, so I = 1, J = 0, K = 1.
    np.testing.assert_allclose(roscoe_integrals(1.0, 1.0, 1.0), [4 / 15, 4 / 15, 4 / 15, 0.4],
                               rtol=1e-15)
    a = np.array([2.3, 0.7, 1.0 / (2.3 * 0.7)])

    def delta(t):
        return np.sqrt(np.prod(a**2 + t))

    ref = [quad(lambda t, j=j, k=k: t / ((a[j] ** 2 + t) * (a[k] ** 2 + t) * delta(t)), 0,
                np.inf, epsabs=0, epsrel=1e-13)[0] for j, k in ((1, 2), (0, 2), (0, 1))]
    ref.append(quad(lambda t: 1 / ((a[0] ** 2 + t) * (a[1] ** 2 + t) * delta(t)), 0, np.inf,
                    epsabs=0, epsrel=1e-13)[0])
    np.testing.assert_allclose(roscoe_integrals(*a), ref, rtol=1e-12)


@pytest.mark.parametrize("G", [0.01, 0.05, 0.2, 0.4, 0.88, 1.5, 3.0])
def test_roscoe_agrees_with_newton(G):
    # Figure 7 and 8: two independent routes to the same steady state.
    r = roscoe_steady_state(G)
    s = steady_state(G)
    assert r.G == pytest.approx(G, rel=1e-11)  # (79)-(80) lose digits at large G
    for name in ("omega1", "omega2", "theta", "D", "nu", "D12", "W12"):
        assert getattr(r, name) == pytest.approx(getattr(s, name), rel=1e-10, abs=1e-12), name
    for name in ("tau_aa", "tau_bb", "tau_cc", "mu_int", "N1", "N2"):
        assert getattr(r, name) == pytest.approx(getattr(s, name), rel=1e-10, abs=1e-10), name
    assert r.alpha1 * r.alpha2 * r.alpha3 == pytest.approx(1.0, rel=1e-14)


def test_roscoe_limits_and_curve():
    r = roscoe_from_alpha1(1.0 + 1e-4)
    assert r.theta == pytest.approx(math.pi / 4, abs=1e-3)
    assert r.D / r.G == pytest.approx(1.25, rel=1e-3)
    assert r.I == pytest.approx(1.0, abs=1e-3) and r.K == pytest.approx(1.0, abs=1e-3)
    df = roscoe_curve([0.1, 1.0])
    assert list(df.G) == pytest.approx([0.1, 1.0], rel=1e-13)
    with pytest.raises(ValueError, match="alpha1"):
        roscoe_from_alpha1(0.9)


# --------------------------------------------------------------------------------------------
# API
# --------------------------------------------------------------------------------------------


def test_result_object_and_guess_forms():
    s = steady_state(0.4)
    assert isinstance(s, SteadyState)
    d = s.as_dict()
    assert d["G"] == 0.4 and set(d) >= {"omega1", "omega2", "theta", "a", "b", "c", "tau_aa",
                                        "tau_bb", "tau_cc", "D12", "W12", "mu_int", "N1",
                                        "N2", "D", "iterations", "residual"}
    for guess in (s, s.unknowns, {"omega1": 0.4, "omega2": 0.6, "theta": 0.5}):
        t = steady_state(0.41, guess=guess)
        assert t.omega1 == pytest.approx(steady_state(0.41).omega1, rel=1e-12)
    assert s.frame[:, 0] == pytest.approx([math.cos(s.theta), math.sin(s.theta), 0.0])


def test_errors():
    with pytest.raises(ValueError, match=r"^G:"):
        steady_state(-1.0)
    with pytest.raises(ValueError, match=r"^flow:"):
        steady_state(0.1, flow="couette")
    with pytest.raises(ValueError, match="solid-body rotation"):
        steady_state(0.1, flow="mixed", lam=-1.0)
    with pytest.raises(NotImplementedError, match="velocity_gradient"):
        steady_state(0.1, velocity_gradient=[[0, 1, 0.2], [0, 0, 0], [0, 0, 0]])
    with pytest.raises(ValueError, match=r"^guess:"):
        steady_state(0.1, guess=(0.5, 0.5))
    with pytest.raises(ValueError, match=r"^guess:"):
        steady_state(0.1, dim=2, guess=steady_state(0.1))
    with pytest.raises(RuntimeError, match="did not converge"):
        steady_state(0.4, max_iter=1, guess=(0.9, 0.95, 0.7))
    with pytest.raises(RuntimeError, match="Newton"):
        steady_state(0.4, flow="planar_extension", guess=(0.5, 0.7, 0.0))
    with pytest.raises(ValueError, match=r"^tol:"):
        steady_state(0.1, tol=0.0)
    with pytest.raises(ValueError, match=r"^G_values:"):
        steady_state_curve([0.1, -0.2])
    with pytest.raises(ValueError, match=r"^bracket:"):
        neutral_G(bracket=(0.1, 0.5))


def test_a_curve_past_the_end_of_the_branch_says_where_it_ends():
    # The README's example: in 3-D planar extension the branch ends at a fold near G = 0.266.
    with pytest.warns(SteadyBranchWarning) as caught:
        curve = steady_state_curve([0.1, 0.5, 1.0, 2.0], flow="planar_extension")
    message = str(caught[0].message)
    assert f"ends near G = {curve.attrs['G_reached']:.6g}" in message
    assert "3 row(s) from G = 0.5 on are NaN" in message
    assert curve.converged.tolist() == [True, False, False, False]


def test_a_curve_on_the_branch_does_not_warn():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        curve = steady_state_curve([0.1, 0.3], flow="planar_extension", dim=2)
    assert curve.converged.all()
