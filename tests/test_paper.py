"""The model against the seed paper (Gao, Hu & Ponte Castaneda 2011) and Jeffery's rigid limit."""

import numpy as np
import pytest

import naive
from helpers import SHEAR, random_rotation
from softparticles import simulate


@pytest.mark.parametrize("G", [0.01, 0.1, 0.5, 1.0, 3.0])
def test_2d_circle_reaches_the_closed_form_steady_state(G):
    # (5.1)-(5.8). The approach is slow at large G (weakly damped), hence the long run.
    df = simulate(G, dim=2, t_end=300.0 if G < 3 else 400.0, n_out=3, rtol=1e-10, atol=1e-12)
    assert df.attrs["status"] == "ok"
    end = df.iloc[-1]
    ref = naive.steady_2d_shear(G)
    assert end.omega1 == pytest.approx(ref["omega"], abs=1e-6)
    assert end.theta == pytest.approx(ref["theta"], abs=1e-6)
    assert end.tau_aa == pytest.approx(ref["tau11_principal"], abs=1e-6)
    assert end.tau_bb == pytest.approx(ref["tau22_principal"], abs=1e-6)
    assert end.tau_ab == pytest.approx(0.0, abs=1e-6)
    assert end.D == pytest.approx(ref["deformation"], abs=1e-6)
    assert end.mu_int == pytest.approx(ref["mu_int"], abs=1e-6)
    assert end.N1 == pytest.approx(ref["N1"], abs=1e-6)


def test_3d_sphere_small_G_limits():
    # Einstein's 5/2 for rigid spheres, and D = (a - b)/(a + b) ~ 1.25 G (the paper: ~1.24 G).
    df = simulate(1e-3, t_end=40.0, n_out=3)
    end = df.iloc[-1]
    assert end.mu_int == pytest.approx(2.5, abs=1e-4)
    assert end.D / 1e-3 == pytest.approx(1.25, abs=5e-3)


def test_3d_sphere_viscosity_changes_sign_near_088():
    above = simulate(0.85, t_end=60.0, n_out=3).iloc[-1].mu_int
    below = simulate(0.91, t_end=60.0, n_out=3).iloc[-1].mu_int
    assert above > 0.0 > below


def test_3d_sphere_at_G04_c_grows_and_matches_the_slow_reference():
    t_eval = np.linspace(0.0, 10.0, 21)
    df = simulate(0.4, t_eval=t_eval, t_end=10.0, rtol=1e-11, atol=1e-13)
    # Figure 6(b): the vorticity-direction axis c grows slightly above the initial radius.
    assert df.c.max() > 1.02
    assert df.c.iloc[-1] > 1.0
    # tau_ab is identically zero for an initially spherical particle (figure 6 caption).
    assert np.max(np.abs(df.tau_ab)) < 1e-8
    ref = naive.solve_reference(0.4, SHEAR, (1.0, 1.0, 1.0), None, t_eval)
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    for name, key in (("A", "A"), ("tau", "tau"), ("Xi", "Xi")):
        for i, j in pairs:
            col = df[f"{name}_{i + 1}{j + 1}"].to_numpy()
            np.testing.assert_allclose(col, ref[key][:, i, j], atol=1e-8, err_msg=f"{name}_{i}{j}")
    np.testing.assert_allclose(np.sort(df[["a", "b", "c"]].to_numpy(), axis=1)[:, ::-1],
                               ref["axes_sorted"], atol=1e-8)


def _half_turn_times(df):
    """Times at which the unwrapped angle of axis a crosses -pi/2 - k pi (a along the gradient)."""
    theta = df.theta.to_numpy()
    t = df.t.to_numpy()
    times = []
    for k in range(8):
        level = -0.5 * np.pi - k * np.pi
        idx = np.nonzero((theta[:-1] > level) & (theta[1:] <= level))[0]
        if idx.size:
            i = idx[0]
            times.append(t[i] + (level - theta[i]) / (theta[i + 1] - theta[i]) * (t[i + 1] - t[i]))
    return np.array(times)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("r", [2.0, 4.0])
def test_rigid_limit_tumbles_with_jeffery_period(dim, r):
    if dim == 2:
        axes = (np.sqrt(r), 1.0 / np.sqrt(r))
    else:
        axes = (r ** (2 / 3), r ** (-1 / 3), r ** (-1 / 3))  # prolate spheroid, axis along x1
    period = naive.jeffery_period(r)
    df = simulate(1e-3, dim=dim, axes=axes, t_end=2.2 * period, n_out=4001)
    assert df.attrs["status"] == "ok"
    assert np.all(np.diff(df.theta.to_numpy()) < 0.0)  # tumbling: theta decreases steadily
    half_turns = np.diff(_half_turn_times(df))
    assert half_turns.size >= 3
    np.testing.assert_allclose(2.0 * half_turns, period, rtol=1e-2)


@pytest.mark.parametrize("dim", [2, 3])
def test_frame_indifference(dim):
    # Rotating the flow and the initial state together rotates the whole solution.
    rng = np.random.default_rng(20 + dim)
    if dim == 3:
        q = random_rotation(rng)
        axes, frame = (1.8, 1.0, 0.6), random_rotation(rng)
    else:
        angle = 0.7
        q = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0],
                      [0, 0, 1.0]])
        axes, frame = (1.6, 0.7), np.eye(3)
    l0 = np.array([[0.2, 1.0, 0.3], [0.1, -0.5, 0.0], [0.0, 0.4, 0.3]]) if dim == 3 else SHEAR
    kw = dict(t_end=12.0, n_out=25, rtol=1e-11, atol=1e-13, dim=dim, axes=axes)
    base = simulate(0.3, velocity_gradient=l0 if dim == 3 else l0[:2, :2], orientation=frame, **kw)
    lr = q @ l0 @ q.T
    turned = simulate(0.3, velocity_gradient=lr if dim == 3 else lr[:2, :2],
                      orientation=q @ frame, **kw)
    idx = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)) if dim == 3 else ((0, 0), (1, 1), (0, 1))
    for name in ("A", "tau"):
        m = np.zeros((len(base), 3, 3))
        for i, j in idx:
            m[:, i, j] = m[:, j, i] = base[f"{name}_{i + 1}{j + 1}"]
        expected = np.einsum("ia,nab,jb->nij", q, m, q)
        for i, j in idx:
            np.testing.assert_allclose(turned[f"{name}_{i + 1}{j + 1}"], expected[:, i, j],
                                       atol=1e-8)
    np.testing.assert_allclose(turned[["a", "b"]], base[["a", "b"]], atol=1e-9)


def test_long_3d_cylinder_approaches_the_2d_model():
    # An ellipsoid whose axis c along x3 is 1e3 times longer behaves like the elliptic cylinder.
    two = simulate(0.3, dim=2, axes=(1.5, 0.8), t_end=10.0, n_out=11, rtol=1e-10)
    three = simulate(0.3, dim=3, axes=(1.5, 0.8, 1500.0), t_end=10.0, n_out=11, rtol=1e-10)
    np.testing.assert_allclose(three.omega1, two.omega1, atol=1e-4)
    np.testing.assert_allclose(three.theta, two.theta, atol=1e-4)


def test_initial_stress_at_the_steady_state_stays_there():
    # Start from the closed-form steady state (5.1)-(5.2) of a 2-D circle: the current shape is
    # the ellipse, the reference (stress-free) shape the unit circle, so tau0 is the steady stress.
    G = 0.2
    ref = naive.steady_2d_shear(G)
    omega, theta = ref["omega"], ref["theta"]
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    tau0 = rot @ np.diag([ref["tau11_principal"], ref["tau22_principal"]]) @ rot.T
    df = simulate(G, dim=2, axes=(omega**-0.5, omega**0.5), orientation=theta, tau0=tau0,
                  t_end=30.0, n_out=4, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(df.omega1, omega, atol=1e-9)
    np.testing.assert_allclose(df.theta, theta, atol=1e-9)
    np.testing.assert_allclose(df.mu_int, ref["mu_int"], atol=1e-8)
