"""Viscous (Kelvin-Voigt) and finitely extensible (Gent) particles (issue 21).

Every expected number comes from an independent route: the deformation-gradient reference of
naive.py (full fourth-order tensors, a flattened linear solve), closed forms derived here
(Jeffery's orbit, the 2-D Kelvin-Voigt steady state, the scalar steady equation of extension),
or Roscoe's (1967) solution with solid viscosity.
"""

import math
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq, root

import naive
from helpers import SHEAR, model_rhs, pack_state, random_rotation
from softparticles import simulate
from softparticles.codes import MATERIAL_GENT, MATERIAL_NEO_HOOKEAN
from softparticles.roscoe import roscoe_branch_end, roscoe_steady_state
from softparticles.steady import (
    ContinuationError,
    neutral_G,
    steady_state,
    steady_state_curve,
)

UNIAXIAL = np.diag([1.0, -0.5, -0.5])
PLANAR = np.diag([1.0, -1.0, 0.0])


def _random_state(rng, dim, G):
    """A random shape, a random neo-Hookean state ``tau = (B - I)/G`` and a random flow."""
    q = random_rotation(rng, dim)
    axes = np.exp(rng.uniform(-1.0, 1.0, dim))
    shape = q @ np.diag(axes**2) @ q.T
    qb = random_rotation(rng, dim)
    finger = qb @ np.diag(np.exp(rng.uniform(-0.7, 0.7, dim))) @ qb.T
    l0 = rng.normal(size=(dim, dim))
    l0 -= np.trace(l0) / dim * np.eye(dim)
    l0_3 = np.zeros((3, 3))
    l0_3[:dim, :dim] = l0
    return shape, (finger - np.eye(dim)) / G, finger, l0, l0_3


def _kernel_fields(dim, G, l0_3, shape, tau, **particle):
    """Lab-frame ``D^p``, ``W^p`` and ``dtau/dt`` of the package's right-hand side."""
    f = model_rhs(dim, G, l0_3, **particle)
    dydt = f(pack_state(dim, shape, tau))
    q = f.ws[0]
    d = (q @ f.ws[2] @ q.T)[:dim, :dim]
    w = (q @ f.ws[3] @ q.T)[:dim, :dim]
    rate = np.zeros((dim, dim))
    pairs = ((0, 0), (1, 1), (0, 1)) if dim == 2 else ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2),
                                                      (1, 2))
    for k, (i, j) in enumerate(pairs):
        rate[i, j] = rate[j, i] = dydt[len(pairs) + k]
    return d, w, rate


def _gent_jm(finger):
    """An extensibility with the state well inside it: ``I1 - 3`` is 40 % of Jm."""
    return max(float(np.trace(finger - np.eye(finger.shape[0]))), 0.05) / 0.4


# --------------------------------------------------------------------------------------------
# The right-hand side against the reference
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("material", ["neo_hookean", "gent"])
def test_rhs_matches_the_reference_for_any_viscosity_ratio(dim, material):
    rng = np.random.default_rng(40 + dim)
    for G in (0.1, 1.3):
        for kappa in (0.0, 0.35, 1.0, 4.0, 250.0):
            shape, tau, finger, l0, l0_3 = _random_state(rng, dim, G)
            jm = _gent_jm(finger) if material == "gent" else np.inf
            code = MATERIAL_GENT if material == "gent" else MATERIAL_NEO_HOOKEAN
            ref = naive.particle_state(np.eye(dim), l0, G, shape, finger, kappa, jm)
            d, w, rate = _kernel_fields(dim, G, l0_3, shape, tau, viscosity_ratio=kappa,
                                        material=code, Jm=jm)
            scale = 1.0 + np.max(np.abs(ref["tau_e"]))
            np.testing.assert_allclose(d, ref["D"], atol=1e-12 * scale)
            np.testing.assert_allclose(w, ref["W"], atol=1e-12 * scale)
            lp = ref["D"] + ref["W"]
            # (4.4) evolves the state's tau whatever the material and kappa.
            expected = lp @ tau + tau @ lp.T + 2.0 / G * ref["D"]
            np.testing.assert_allclose(rate, expected, atol=1e-11 * scale**2)


@pytest.mark.parametrize("dim", [2, 3])
def test_gent_stress_is_the_stiffened_neo_hookean_stress(dim):
    # The Gent factor changes D^p exactly as the reference's tau_e = Jm / (Jm - (I1 - 3)) tau
    # does, and Jm = inf is the neo-Hookean right-hand side to the last bit.
    rng = np.random.default_rng(50 + dim)
    shape, tau, finger, _, l0_3 = _random_state(rng, dim, 0.4)
    y = pack_state(dim, shape, tau)
    neo = model_rhs(dim, 0.4, l0_3)(y)
    gent_inf = model_rhs(dim, 0.4, l0_3, material=MATERIAL_GENT, Jm=np.inf)(y)
    assert np.array_equal(neo, gent_inf)
    stretch = float(np.trace(finger - np.eye(dim)))  # I1 - 3 (plane strain: stretch 1 along x3)
    gent = model_rhs(dim, 0.4, l0_3, material=MATERIAL_GENT, Jm=2.0 * stretch)(y)
    assert not np.allclose(gent, neo)
    # Beyond the limit the law gives NaN, never a stress of the wrong sign.
    for jm in (0.99 * stretch, 0.5 * stretch):
        assert np.all(np.isnan(model_rhs(dim, 0.4, l0_3, material=MATERIAL_GENT, Jm=jm)(y)))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("material", ["neo_hookean", "gent"])
def test_viscosity_ratio_one_gives_the_explicit_strain_rate(dim, material):
    # kappa = 1: the particle's viscosity equals the fluid's, (3.19) is D^p = D0 - P tau_e and
    # (3.20) W^p = W0 - R tau_e, with no solve.
    rng = np.random.default_rng(60 + dim)
    for _ in range(3):
        shape, tau, finger, l0, l0_3 = _random_state(rng, dim, 0.7)
        jm = _gent_jm(finger) if material == "gent" else np.inf
        ref = naive.particle_state(np.eye(dim), l0, 0.7, shape, finger, 0.0, jm)  # P, R, tau_e
        d0, w0 = 0.5 * (l0 + l0.T), 0.5 * (l0 - l0.T)
        expected_d = d0 - naive.apply4(ref["P"], ref["tau_e"])
        expected_w = w0 - naive.apply4(ref["R"], ref["tau_e"])
        d, w, _ = _kernel_fields(dim, 0.7, l0_3, shape, tau, viscosity_ratio=1.0,
                                 material=MATERIAL_GENT if material == "gent" else 0, Jm=jm)
        scale = 1.0 + np.max(np.abs(ref["tau_e"]))
        np.testing.assert_allclose(d, expected_d, atol=2e-13 * scale)
        np.testing.assert_allclose(w, expected_w, atol=2e-13 * scale)


@pytest.mark.parametrize("dim", [2, 3])
def test_large_viscosity_ratio_is_the_rigid_particle(dim):
    # As kappa grows, 2 (kappa - 1) D^p -> P^-1 D0 - tau_e (on deviators) and W^p tends to the
    # rigid body's spin W0 - R P^-1 D0 (naive.rigid_body_spin, which is Jeffery's), both with
    # an error O(1/kappa).
    rng = np.random.default_rng(70 + dim)
    shape, tau, finger, l0, l0_3 = _random_state(rng, dim, 0.5)
    ref = naive.particle_state(np.eye(dim), l0, 0.5, shape, finger)
    w_rigid = naive.rigid_body_spin(ref["P"], ref["R"], l0)
    d0 = 0.5 * (l0 + l0.T)
    n = dim * dim
    m = ref["P"].reshape(n, n) + np.eye(n) - naive.deviatoric_projector(dim).reshape(n, n)
    xi_rigid = np.linalg.solve(m, d0.ravel()).reshape(dim, dim)  # P Xi = D0, Xi deviatoric
    dev_tau = tau - np.trace(tau) / dim * np.eye(dim)
    errors = []
    for kappa in (1e3, 1e6):
        d, w, _ = _kernel_fields(dim, 0.5, l0_3, shape, tau, viscosity_ratio=kappa)
        err_w = np.max(np.abs(w - w_rigid))
        err_xi = np.max(np.abs(2.0 * (kappa - 1.0) * d - (xi_rigid - dev_tau)))
        assert err_w < 50.0 / kappa and err_xi < 50.0 / kappa
        errors.append(err_w)
    assert errors[1] < 1e-2 * errors[0]  # the approach is O(1/kappa)


# --------------------------------------------------------------------------------------------
# Trajectories: the rigid limit, the reference, Gent at the limit
# --------------------------------------------------------------------------------------------


def _half_turn_times(t, theta):
    """Times where the unwrapped angle crosses a level pi/2 + k pi (linear interpolation)."""
    branch = np.floor((theta + 0.5 * np.pi) / np.pi)
    out = []
    for i in np.nonzero(np.diff(branch) != 0.0)[0]:
        level = max(branch[i], branch[i + 1]) * np.pi - 0.5 * np.pi
        s = (level - theta[i]) / (theta[i + 1] - theta[i])
        out.append(t[i] + s * (t[i + 1] - t[i]))
    return np.array(out)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("G", [1.0, 0.01])
def test_nearly_rigid_particle_tumbles_with_jeffery_period(dim, G):
    # kappa = 1e6: an ellipsoid of axis ratio 2 in the shear plane tumbles with Jeffery's
    # period 2 pi (r + 1/r) (rigid-body closed form), at any G.
    r = 2.0
    period = 2.0 * math.pi * (r + 1.0 / r)
    axes = (r, 1.0) if dim == 2 else (r, 1.0, 1.0)
    t = np.linspace(0.0, 2.3 * period, 4001)
    df = simulate(G, dim=dim, axes=axes, viscosity_ratio=1e6, t_eval=t, t_end=t[-1],
                  rtol=1e-11, atol=1e-13)
    assert df.attrs["status"] == "ok"
    # theta(t) = -atan(tan(t / (r + 1/r)) / r): half-turns at T/4, 3T/4, ..., 9T/4.
    times = _half_turn_times(df.t.to_numpy(), df.theta.to_numpy())
    assert len(times) == 5
    assert times[0] == pytest.approx(0.25 * period, rel=1e-4)
    measured = (times[-1] - times[0]) / 2.0  # four half-turns
    assert measured == pytest.approx(period, rel=1e-4)
    # The shape hardly changes: the strain rate is ~ 1/kappa.
    assert df.omega1.iloc[-1] == pytest.approx(1.0 / r, rel=1e-4)


@pytest.mark.parametrize("dim", [2, 3])
def test_trajectory_matches_the_reference_with_viscosity_and_gent(dim):
    # The whole ODE, both extensions at once, against the deformation-gradient formulation.
    G, kappa, jm = 0.6, 2.5, 3.0
    axes = (1.6, 0.8) if dim == 2 else (1.6, 1.0, 0.7)
    frame = random_rotation(np.random.default_rng(80 + dim), dim) if dim == 3 else None
    t = np.linspace(0.0, 6.0, 7)
    ref = naive.solve_reference(G, SHEAR, axes, frame, t, dim=dim, rtol=1e-11, atol=1e-12,
                                viscosity_ratio=kappa, Jm=jm)
    full = np.eye(3)
    if frame is not None:
        full = frame
    df = simulate(G, dim=dim, axes=axes, orientation=full, t_eval=t, t_end=t[-1],
                  rtol=1e-11, atol=1e-13, viscosity_ratio=kappa, material="gent", Jm=jm)
    pairs = ((0, 0), (1, 1), (0, 1)) if dim == 2 else ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2),
                                                      (1, 2))
    for i, j in pairs:
        lab = f"{i + 1}{j + 1}"
        np.testing.assert_allclose(df[f"A_{lab}"], ref["A"][:, i, j], atol=1e-8)
        np.testing.assert_allclose(df[f"tau_{lab}"], ref["tau_e"][:, i, j], atol=1e-8)
        np.testing.assert_allclose(df[f"Xi_{lab}"], ref["Xi"][:, i, j], atol=1e-8)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_gent_particle_driven_to_its_limit_ends_with_that_status(dim):
    # At G = 1e16 the particle is a cavity stretched against its limit, I1 - 3 = Jm (1 - 1/G
    # or so): beyond the resolution of the stress, so the steps fail there. The status says
    # why, and the rows written are finite.
    flow = "uniaxial_extension" if dim == 3 else "planar_extension"
    with pytest.warns(UserWarning, match="extensibility_limit"):
        df = simulate(1e16, dim=dim, flow=flow, material="gent", Jm=1.0, t_end=10.0, n_out=11)
    assert df.attrs["status"] == "extensibility_limit"
    assert np.all(np.isfinite(df[["a", "b", "omega1", "tau_11", "tau_22", "Xi_11", "Xi_22",
                                  "N1"]].to_numpy()))


def test_the_batch_engine_reports_the_limits():
    # The studies' kernel: the same statuses through the online observer, regime 'failed'.
    from softparticles.codes import (
        REGIME_FAILED,
        STATUS_EXTENSIBILITY_LIMIT,
        STATUS_SINGULAR_POLARIZATION,
        STEPPER_DOP853,
        model_code,
    )
    from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS
    from softparticles.kernels.analysis.online import INT_FIELDS
    from softparticles.kernels.drivers.batch import run_batch, settings_vector
    from softparticles.kernels.model.params import pack_params

    settings = settings_vector({**INTEGRATION_DEFAULTS, **CLASSIFICATION_DEFAULTS,
                                "t_end": 40.0, "max_aspect": 1e30})
    shapes = np.array([[1.0, 1.0, 0.0, 0.0, 0.0]])
    steppers = np.array([STEPPER_DOP853])
    l0 = np.diag([1.0, -1.0, 0.0])
    _, ints = run_batch(model_code(2, 0, MATERIAL_GENT), shapes,
                        pack_params(np.array([1e16]), l0[None], 0.0, 1.0), settings, steppers)
    assert ints[0, INT_FIELDS.index("status")] == STATUS_EXTENSIBILITY_LIMIT
    assert ints[0, INT_FIELDS.index("regime")] == REGIME_FAILED
    # A neo-Hookean ellipse above the critical G of planar extension thins until (3.19) is
    # singular (b/a near 1e-16).
    _, ints = run_batch(model_code(2), shapes, pack_params(np.array([10.0]), l0[None]),
                        settings, steppers)
    assert ints[0, INT_FIELDS.index("status")] == STATUS_SINGULAR_POLARIZATION


def test_a_singular_polarization_ends_with_that_status():
    # (max_aspect = inf: by default simulate stops the stretching particle at a/b = 1e4.)
    with pytest.warns(UserWarning, match="singular_polarization"):
        df = simulate(10.0, dim=2, flow="planar_extension", t_end=40.0, n_out=41,
                      max_aspect=math.inf)
    assert df.attrs["status"] == "singular_polarization"
    assert df.omega1.iloc[-1] < 1e-15
    assert np.all(np.isfinite(df[["a", "b", "tau_11", "tau_22", "Xi_11", "N1"]].to_numpy()))


# --------------------------------------------------------------------------------------------
# Steady states with solid viscosity: Roscoe, the 2-D closed form, long integrations
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kappa", [0.5, 1.0, 3.0, 10.0])
def test_steady_state_agrees_with_roscoe_with_solid_viscosity(kappa):
    # Two independent routes; for kappa = 3 and 10 Roscoe's branch ends at a finite alpha1
    # (cos 2 theta = 1 in his (80)), which the large G approach.
    end = roscoe_branch_end(kappa)
    for G in (0.05, 0.3, 1.0, 3.0, 10.0):
        r = roscoe_steady_state(G, viscosity_ratio=kappa)
        s = steady_state(G, viscosity_ratio=kappa)
        assert r.G == pytest.approx(G, rel=1e-11)
        assert r.alpha1 < end
        for name in ("omega1", "omega2", "theta", "D", "nu", "D12", "W12", "tau_aa", "tau_bb",
                     "tau_cc", "mu_int", "N1", "N2"):
            assert getattr(s, name) == pytest.approx(getattr(r, name), rel=1e-8, abs=1e-10), (
                name, G)
    if kappa >= 3.0:
        assert 1.0 < end < 2.0
        # G ~ (alpha1_end - alpha1)^(-1/2) near the end.
        assert roscoe_steady_state(1e4, viscosity_ratio=kappa).alpha1 == pytest.approx(
            end, rel=1e-6)
        assert steady_state(1e4, viscosity_ratio=kappa).a == pytest.approx(end, rel=1e-6)
    else:
        assert end == math.inf


def test_roscoe_solid_viscosity_reduces_to_the_elastic_solution():
    a = roscoe_steady_state(0.7)
    b = roscoe_steady_state(0.7, viscosity_ratio=0.0)
    assert a == b
    # The steady deformation falls with the viscosity ratio at fixed G.
    d = [roscoe_steady_state(0.7, viscosity_ratio=k).D for k in (0.0, 1.0, 5.0)]
    assert d[0] > d[1] > d[2]
    with pytest.raises(ValueError, match="viscosity_ratio"):
        roscoe_steady_state(0.7, viscosity_ratio=-1.0)


def _cos_2theta_2d(delta, kappa):
    """``cos 2 theta`` of the 2-D Kelvin-Voigt steady state (:func:`_steady_2d_shear`)."""
    c = 2.0 * (kappa - 1.0)
    return delta * (4.0 + c * (1.0 + delta**2)) / (2.0 * (1.0 + (1.0 + c) * delta**2))


def _steady_2d_shear(delta, kappa):
    """The 2-D Kelvin-Voigt steady state in unit shear, parametrised by D = (a - b)/(a + b).

    In the principal frame (A7) gives ``P_1111 = omega / (2 (1 + omega)^2)``,
    ``P_1212 = (1 + omega^2) / (4 (1 + omega)^2)``, ``R_1212 = (1 - omega) / (4 (1 + omega))``
    (omega = b/a). D'_11 = 0 needs ``sin(2 theta)/2 = P_1111 (tau_11 - tau_22)`` with
    ``G tau = diag(a^2 - 1, b^2 - 1)``: ``sin 2 theta = D / G``. With tau_12 = 0 the
    off-diagonal of (3.19) gives ``D'_12 = cos(2 theta) / (2 (1 + 2 c P_1212))``
    (c = 2 (kappa - 1)), (3.20) ``W'_12 = 1/2 - 2 c R_1212 D'_12``, and the tank-treading
    condition (4.6) ``(1 - omega^2) W'_12 = (1 + omega^2) D'_12`` then reads
    ``cos 2 theta = D (4 + c (1 + D^2)) / (2 (1 + (1 + c) D^2))`` (D at kappa = 0, (5.1)).
    Returns ``(G, theta, mu_int)``, or None beyond the end of the branch (cos 2 theta >= 1).
    """
    c = 2.0 * (kappa - 1.0)
    cos2 = _cos_2theta_2d(delta, kappa)
    if not abs(cos2) < 1.0:
        return None
    sin2 = math.sqrt(1.0 - cos2**2)
    G = delta / sin2
    omega = (1.0 - delta) / (1.0 + delta)
    p66 = (1.0 + omega**2) / (4.0 * (1.0 + omega) ** 2)
    d12 = cos2 / (2.0 * (1.0 + 2.0 * c * p66))
    tau_diff = (1.0 / omega - omega) / G  # tau_11 - tau_22, a^2 = 1/omega
    xi_12 = 0.5 * tau_diff * sin2 + c * d12 * cos2  # Xi' = diag(tau) + c D', rotated by theta
    return G, 0.5 * math.acos(cos2), xi_12  # mu' = Xi_12 / (2 D0_12), D0_12 = 1/2


@pytest.mark.parametrize("kappa", [0.0, 0.5, 2.0, 10.0])
def test_2d_steady_state_with_solid_viscosity_matches_the_closed_form(kappa):
    found = 0
    for delta in (0.02, 0.1, 0.2, 0.3, 0.35):
        closed = _steady_2d_shear(delta, kappa)
        if closed is None:
            continue
        found += 1
        G, theta, mu = closed
        s = steady_state(G, dim=2, viscosity_ratio=kappa)
        assert s.D == pytest.approx(delta, rel=1e-10)
        assert s.theta == pytest.approx(theta, rel=1e-10)
        assert s.mu_int == pytest.approx(mu, rel=1e-9, abs=1e-12)
    assert found == (2 if kappa == 10.0 else 5)
    if kappa == 10.0:  # above kappa = 2 the branch ends: deformation bounded, G -> inf
        delta_end = brentq(lambda x: _cos_2theta_2d(x, kappa) - 1.0, 0.05, 0.5, xtol=1e-15)
        assert steady_state(1e4, dim=2, viscosity_ratio=kappa).D == pytest.approx(
            delta_end, rel=1e-6)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kappa", [0.7, 4.0])
def test_long_integration_ends_on_the_steady_state(dim, kappa):
    G = 0.5
    s = steady_state(G, dim=dim, viscosity_ratio=kappa)
    end = simulate(G, dim=dim, viscosity_ratio=kappa, t_end=250.0, n_out=2, rtol=1e-10,
                   atol=1e-12).iloc[-1]
    names = ("omega1", "theta", "mu_int", "N1", "tau_aa", "tau_bb")
    if dim == 3:
        names += ("omega2", "N2", "tau_cc")
    for name in names:
        assert getattr(end, name) == pytest.approx(getattr(s, name), abs=1e-7), name


# --------------------------------------------------------------------------------------------
# Gent in extension
# --------------------------------------------------------------------------------------------


def _uniaxial_stretch(G, jm):
    """The steady stretch a (b = c = a^-1/2) of uniaxial extension from ``D0 = P tau_e``.

    At a steady state in extension D^p = 0, so (3.19) is ``P tau_e = D0`` whatever kappa; by
    symmetry its 11 component decides. P is naive's Eshelby route; the lowest root on a scan
    of a up to the extensibility limit is refined by Brent's method. Also returns the roots
    counted on the scan.
    """
    def residual(a):
        b = a**-0.5
        axes = np.array([a, b, b])
        p, _ = naive.shape_tensors_eshelby_3d(axes)
        tau = np.diag(axes**2 - 1.0) / G
        stretch = a**2 + 2.0 * b**2 - 3.0
        tau_e = tau * (jm / (jm - stretch) if np.isfinite(jm) else 1.0)
        return naive.apply4(p, tau_e)[0, 0] - 1.0

    a_max = brentq(lambda a: a**2 + 2.0 / a - 3.0 - jm, 1.0 + 1e-9, 1e3) if np.isfinite(jm) \
        else 50.0
    grid = 1.0 + (a_max - 1.0) * np.linspace(1e-3, 1.0 - 1e-9, 80) ** 2
    values = np.array([residual(a) for a in grid])
    changes = np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0]
    if changes.size == 0:
        return math.nan, 0
    k = changes[0]
    return brentq(residual, grid[k], grid[k + 1], xtol=1e-15, rtol=1e-14), changes.size


def _neo_hookean_fold_uniaxial():
    with pytest.warns(UserWarning):
        curve = steady_state_curve([0.1, 0.2, 0.3, 0.4, 0.5], flow="uniaxial_extension")
    return curve.attrs["G_reached"]


def test_gent_has_steady_states_in_uniaxial_extension_far_above_the_neo_hookean_fold():
    g_fold = _neo_hookean_fold_uniaxial()
    assert 0.3 < g_fold < 0.4
    for G in (2.0 * g_fold, 10.0 * g_fold):
        with pytest.raises(ContinuationError):
            steady_state(G, flow="uniaxial_extension")
        for jm in (5.0, 20.0):
            s = steady_state(G, flow="uniaxial_extension", material="gent", Jm=jm)
            a, roots = _uniaxial_stretch(G, jm)
            assert roots == 1
            assert s.a == pytest.approx(a, rel=1e-10)
            assert s.omega1 == pytest.approx(s.omega2, rel=1e-10)
            assert s.theta == pytest.approx(0.0, abs=1e-12)
            assert s.a**2 + s.b**2 + s.c**2 - 3.0 < jm
            # kappa does not enter the steady state of extension (D^p = 0).
            v = steady_state(G, flow="uniaxial_extension", material="gent", Jm=jm,
                             viscosity_ratio=3.0)
            assert v.a == pytest.approx(s.a, rel=1e-10)


def test_gent_in_planar_extension_solves_the_steady_equations():
    # Planar extension: three distinct axes, c along x3; D0 = P tau_e has two independent
    # components, solved here from the undeformed guess by scipy's hybrid method.
    G, jm = 1.0, 10.0  # the neo-Hookean fold of planar extension is at G = 0.266

    def residual(x):
        a, c = np.exp(x)
        b = 1.0 / (a * c)
        axes = np.array([a, b, c])
        p, _ = naive.shape_tensors_eshelby_3d(axes)
        stretch = float(np.sum(axes**2) - 3.0)
        tau_e = np.diag(axes**2 - 1.0) / G * jm / (jm - stretch)
        out = naive.apply4(p, tau_e)
        return [out[0, 0] - 1.0, out[1, 1] + 1.0]

    sol = root(residual, [0.5, 0.0], options={"xtol": 1e-13})
    assert np.max(np.abs(residual(sol.x))) < 1e-12
    s = steady_state(G, flow="planar_extension", material="gent", Jm=jm)
    assert s.a == pytest.approx(math.exp(sol.x[0]), rel=1e-9)
    assert s.c == pytest.approx(math.exp(sol.x[1]), rel=1e-9)
    with pytest.raises(ContinuationError):
        steady_state(G, flow="planar_extension")


def test_gent_tends_to_neo_hookean_as_jm_grows():
    G = 0.25  # below the neo-Hookean fold of uniaxial extension
    neo = steady_state(G, flow="uniaxial_extension")
    assert neo.a == pytest.approx(_uniaxial_stretch(G, np.inf)[0], rel=1e-10)
    jms = np.array([1e2, 1e3, 1e4, 1e5])
    errors = np.array([steady_state(G, flow="uniaxial_extension", material="gent", Jm=jm).a
                       - neo.a for jm in jms])
    assert np.all(errors < 0.0) and errors[0] < -1e-2  # stiffer: less stretched
    scaled = errors * jms  # -> a constant: the error is O(1/Jm)
    changes = np.abs(np.diff(scaled)) / np.abs(scaled[1:])
    assert changes[0] < 0.1 and changes[1] < 0.1 * changes[0] * 1.5
    assert changes[2] < 0.1 * changes[1] * 1.5
    inf = steady_state(G, flow="uniaxial_extension", material="gent", Jm=math.inf)
    assert inf.a == neo.a and inf.N1 == neo.N1


def test_2d_gent_in_planar_extension():
    # 2-D: with D = (a - b)/(a + b), P_1111 (tau_11 - tau_22) = 1 is f D = 2 G (the neo-Hookean
    # closed form D = 2 G, so no steady state above G = 1/2), with the Gent factor
    # f = Jm / (Jm - (a^2 + b^2 - 2)) and a^2 + b^2 - 2 = 4 D^2 / (1 - D^2).
    jm = 4.0
    for G in (0.3, 1.0, 5.0):
        delta = brentq(lambda d, G=G: jm * d / (jm - 4.0 * d * d / (1.0 - d * d)) - 2.0 * G, 0.0,
                       math.sqrt(jm / (jm + 4.0)) * (1.0 - 1e-15), xtol=1e-15)
        s = steady_state(G, dim=2, flow="planar_extension", material="gent", Jm=jm)
        assert s.D == pytest.approx(delta, rel=1e-10)
    end = simulate(5.0, dim=2, flow="planar_extension", material="gent", Jm=jm, t_end=60.0,
                   n_out=2, rtol=1e-10, atol=1e-12).iloc[-1]
    assert end.D == pytest.approx(s.D, abs=1e-8)


def test_gent_uniaxial_extension_integrates_to_its_steady_state():
    G, jm = 1.0, 10.0
    s = steady_state(G, flow="uniaxial_extension", material="gent", Jm=jm)
    df = simulate(G, flow="uniaxial_extension", material="gent", Jm=jm, t_end=80.0, n_out=2,
                  rtol=1e-10, atol=1e-12)
    end = df.iloc[-1]
    for name in ("omega1", "omega2", "N1", "N2", "tau_aa", "tau_bb"):
        assert getattr(end, name) == pytest.approx(getattr(s, name), rel=1e-7), name
    # The neo-Hookean particle at the same G stretches without bound.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        neo = simulate(G, flow="uniaxial_extension", t_end=12.0, n_out=2, max_aspect=math.inf)
        stopped = simulate(G, flow="uniaxial_extension", t_end=12.0, n_out=2)
    assert neo.omega1.iloc[-1] < 1e-4
    assert stopped.attrs["status"] == "max_aspect"  # a/c beyond 1e4 before t = 12


def test_neutral_G_with_solid_viscosity_moves_up():
    # mu' changes sign at larger G for a more viscous particle (it deforms less); the value is
    # where the Roscoe steady state's mu' changes sign.
    g = neutral_G(viscosity_ratio=0.5, bracket=(0.5, 3.0), n_scan=11, xtol=1e-10)
    mu = brentq(lambda x: roscoe_steady_state(x, viscosity_ratio=0.5).mu_int, 0.5, 3.0,
                xtol=1e-12)
    assert g == pytest.approx(mu, rel=1e-8)
    assert g > neutral_G()


# --------------------------------------------------------------------------------------------
# Arguments
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, match", [
    ({"viscosity_ratio": -0.1}, "viscosity_ratio: must be >= 0"),
    ({"viscosity_ratio": math.nan}, "viscosity_ratio: must be a number >= 0, got NaN"),
    ({"viscosity_ratio": math.inf}, "viscosity_ratio: must be finite"),
    ({"viscosity_ratio": None}, "viscosity_ratio: expected a number"),
    ({"material": "mooney"}, "material: expected one of neo_hookean, gent"),
    ({"material": "gent"}, "Jm: material 'gent' needs"),
    ({"material": "gent", "Jm": 0.0}, "Jm: must be > 0"),
    ({"material": "gent", "Jm": -3.0}, "Jm: must be > 0"),
    ({"material": "gent", "Jm": math.nan}, "Jm: must be > 0"),
    ({"Jm": 10.0}, "Jm: only material 'gent'"),
])
def test_bad_particle_arguments_are_refused_before_any_work(kwargs, match):
    for call in (lambda: simulate(0.3, dim=2, **kwargs),
                 lambda: steady_state(0.3, **kwargs),
                 lambda: steady_state_curve([0.3], **kwargs),
                 lambda: neutral_G(**kwargs)):
        with pytest.raises(ValueError, match=match):
            call()


def test_gent_initial_stress_is_the_elastic_stress():
    # tau0 is the elastic stress also for Gent: the first row shows it back.
    tau0 = np.array([[0.4, 0.1, 0.0], [0.1, -0.2, 0.0], [0.0, 0.0, -0.2]])
    df = simulate(0.5, tau0=tau0, material="gent", Jm=2.0, t_end=1.0, n_out=3)
    first = df.iloc[0]
    assert first.tau_11 == pytest.approx(0.4, rel=1e-14)
    assert first.tau_12 == pytest.approx(0.1, rel=1e-14)
    with pytest.raises(ValueError, match="tau0: beyond the Gent extensibility limit"):
        simulate(0.5, tau0=-20.0 * np.eye(3), material="gent", Jm=2.0)


def test_attrs_name_the_particle():
    df = simulate(0.3, dim=2, t_end=1.0, n_out=2, viscosity_ratio=2.0, material="gent", Jm=7.0)
    assert (df.attrs["viscosity_ratio"], df.attrs["material"], df.attrs["Jm"]) == (
        2.0, "gent", 7.0)
    s = steady_state(0.3, dim=2, viscosity_ratio=2.0, material="gent", Jm=7.0)
    assert (s.viscosity_ratio, s.material, s.Jm) == (2.0, "gent", 7.0)
    assert simulate(0.3, dim=2, t_end=1.0, n_out=2).attrs["Jm"] is None


def test_auto_stepper_sees_the_slower_relaxation_of_a_viscous_particle():
    # G (1 + 2 kappa / 3) against stiff_below_G in 3-D: 0.002 is stiff for an elastic particle,
    # not for one 10 times more viscous than the fluid.
    assert simulate(0.002, t_end=0.1, n_out=2).attrs["method"] == "rodas4"
    assert simulate(0.002, t_end=0.1, n_out=2, viscosity_ratio=10.0).attrs["method"] == "dop853"


def test_cli_simulate_takes_the_particle(tmp_path, capsys):
    import json

    import pandas as pd
    import pyarrow.parquet as pq

    from softparticles.cli import main

    path = tmp_path / "traj.parquet"
    assert main(["simulate", "--G", "1", "--dim", "2", "--flow", "planar_extension",
                 "--viscosity-ratio", "3", "--material", "gent", "--Jm", "4", "--t-end", "60",
                 "--n-out", "2", "--out", str(path)]) == 0
    meta = json.loads(pq.read_schema(path).metadata[b"softparticles"])
    assert (meta["viscosity_ratio"], meta["material"], meta["Jm"]) == (3.0, "gent", 4.0)
    end = pd.read_parquet(path).iloc[-1]
    s = steady_state(1.0, dim=2, flow="planar_extension", material="gent", Jm=4.0)
    assert end.D == pytest.approx(s.D, abs=1e-6)
    for argv, message in (
            (["--Jm", "5"], "--Jm: only material 'gent'"),
            (["--material", "gent"], "--Jm: material 'gent' needs"),
            (["--material", "gent", "--Jm", "0"], "--Jm: must be > 0"),
            (["--viscosity-ratio", "-1"], "--viscosity-ratio: must be >= 0"),
            (["--viscosity-ratio", "nan"], "--viscosity-ratio: must be a number >= 0"),
            (["--material", "rubber"], "argument --material: invalid choice")):
        with pytest.raises(SystemExit) as info:
            main(["simulate", "--G", "0.3", "--dim", "2", *argv])
        err = capsys.readouterr().err
        assert info.value.code == 2 and message in err, (argv, err)


# --------------------------------------------------------------------------------------------
# The seed's particle: bit for bit the engine before viscous and Gent particles
# --------------------------------------------------------------------------------------------


def _seed_reference():
    import sys
    from pathlib import Path

    data = Path(__file__).parent / "data"
    sys.path.insert(0, str(data))
    try:
        from make_seed_reference import ATTRS, TRAJECTORIES
    finally:
        sys.path.remove(str(data))
    return TRAJECTORIES, ATTRS, np.load(data / "seed_trajectories.npz")


@pytest.mark.parametrize("particle", [
    {}, {"viscosity_ratio": 0.0}, {"viscosity_ratio": 0.0, "material": "gent", "Jm": math.inf}])
def test_the_seed_particle_reproduces_the_engine_before_the_change_bit_for_bit(particle):
    # seed_trajectories.npz was written by main at d056d4c (make_seed_reference.py): 2-D and
    # 3-D, shear and extension, each stepper. kappa = 0 and Jm = inf change no bit of it,
    # nor the step counts. (The same for studies: tests/test_materials_studies.py.)
    trajectories, attrs, ref = _seed_reference()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k, kwargs in enumerate(trajectories):
            df = simulate(**kwargs, **particle)
            columns = [key.split("/", 1)[1] for key in ref.files
                       if key.startswith(f"{k}/") and key != f"{k}/attrs"]
            assert len(columns) > 20
            for column in columns:
                assert np.array_equal(df[column].to_numpy(), ref[f"{k}/{column}"],
                                      equal_nan=True), (k, column)
            assert [df.attrs[name] for name in attrs] == ref[f"{k}/attrs"].tolist(), k
