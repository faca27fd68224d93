"""Time-dependent far fields ``L0(t) = g(t) L_hat``: the protocols, the step loop, simulate.

References: the closed forms of g and of the applied strain; scipy ``solve_ivp`` on the same
compiled right-hand side (a two-piece integration for cessation); rotated and restarted runs
of the model itself for frame indifference and time translation.
"""

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import SHEAR, initial_state, model_rhs, random_rotation, run_trajectory
from softparticles import simulate
from softparticles.codes import STATUS_OK
from softparticles.kernels.model.params import pack_params
from softparticles.kernels.model.protocols import cessation, oscillatory, rest, steady


def test_protocol_kernels_are_their_closed_forms():
    params = pack_params(0.3, SHEAR, omega=2.5, t_off=4.0)
    for t in (0.0, 0.3, 1.7, 4.0, 9.1):
        assert oscillatory.rate(t, params) == pytest.approx(math.cos(2.5 * t), abs=1e-15)
        assert oscillatory.rate_derivative(t, params) == pytest.approx(-2.5 * math.sin(2.5 * t))
        assert oscillatory.strain(t, params) == pytest.approx(math.sin(2.5 * t) / 2.5)
        assert cessation.rate(t, params) == (1.0 if t < 4.0 else 0.0)
        assert cessation.strain(t, params) == min(t, 4.0)
        assert (steady.rate(t, params), steady.strain(t, params)) == (1.0, t)
        assert (rest.rate(t, params), rest.strain(t, params)) == (0.0, 0.0)
    period = 2.0 * math.pi / 2.5
    assert [oscillatory.breakpoint(k, params) for k in (1, 2, 3)] == pytest.approx(
        [period, 2 * period, 3 * period], rel=1e-15)
    assert oscillatory.max_step(params) == pytest.approx(period / 8)
    assert cessation.breakpoint(1, params) == 4.0 and cessation.breakpoint(2, params) == math.inf
    assert steady.breakpoint(1, params) == math.inf == steady.max_step(params)


@pytest.mark.parametrize("dim", [2, 3])
def test_time_derivative_of_the_right_hand_side(dim):
    # df/dt at fixed y (the Rosenbrock stepper's f_t) against a central difference in t.
    import numba

    from softparticles.codes import PROTOCOL_OSCILLATORY, model_code
    from softparticles.kernels.model.layout import new_workspace
    from softparticles.kernels.model.rhs import rhs_time_derivative

    omega, G = 1.7, 0.4
    model = model_code(dim, protocol=PROTOCOL_OSCILLATORY)

    @numba.njit
    def f_t(t, y, f0, out, params, ws):
        rhs_time_derivative(model, t, y, f0, out, params, ws)

    f = model_rhs(dim, G, protocol="oscillatory", omega=omega)
    y = initial_state(dim, np.array((1.5, 0.8, 1 / 1.2)[:dim]), np.eye(3))[0]
    y[dim:dim + 2] = (0.3, -0.2)  # some stress
    # g = cos(omega t) = 0.04 and 0.94: F_1 from the rate 1 and from the rate 0 (both ways).
    for t in (0.9, 0.2):
        out = np.empty_like(y)
        f_t(t, y, f(y, t), out, pack_params(G, SHEAR, omega=omega), new_workspace())
        step = 1e-5
        central = (f(y, t + step) - f(y, t - step)) / (2 * step)
        np.testing.assert_allclose(out, central, rtol=1e-7, atol=1e-9)


def test_simulate_reports_the_applied_rate_and_strain():
    t = np.linspace(0.0, 12.0, 25)
    osc = simulate(0.2, dim=2, protocol="oscillatory", omega=1.3, t_end=12.0, t_eval=t)
    np.testing.assert_allclose(osc.rate, np.cos(1.3 * t), atol=1e-14)
    np.testing.assert_allclose(osc.strain, np.sin(1.3 * t) / 1.3, atol=1e-14)
    assert osc.attrs["protocol"] == "oscillatory" and osc.attrs["omega"] == 1.3
    by_amplitude = simulate(0.2, dim=2, protocol="oscillatory", strain_amplitude=1 / 1.3,
                            t_end=12.0, t_eval=t)
    np.testing.assert_allclose(by_amplitude.Xi_12, osc.Xi_12, rtol=0, atol=1e-12)
    stop = simulate(0.2, dim=2, protocol="cessation", t_off=5.0, t_end=12.0, t_eval=t)
    np.testing.assert_array_equal(stop.rate, np.where(t < 5.0, 1.0, 0.0))
    np.testing.assert_array_equal(stop.strain, np.minimum(t, 5.0))
    plain = simulate(0.2, dim=2, t_end=12.0, t_eval=t)
    np.testing.assert_array_equal(plain.rate, 1.0)
    np.testing.assert_array_equal(plain.strain, t)


@pytest.mark.parametrize("kwargs, message", [
    ({"protocol": "oscillatory"}, "omega: the oscillatory protocol takes omega or"),
    ({"protocol": "oscillatory", "omega": 1.0, "strain_amplitude": 1.0}, "omega: the osc"),
    ({"protocol": "oscillatory", "omega": -1.0}, "omega: must be > 0"),
    ({"protocol": "oscillatory", "strain_amplitude": 0.0}, "strain_amplitude: must be > 0"),
    ({"omega": 1.0}, "omega: only the oscillatory protocol"),
    ({"protocol": "cessation"}, "t_off: the cessation protocol needs t_off"),
    ({"protocol": "cessation", "t_off": 0.0}, "t_off: must be > 0"),
    ({"protocol": "cessation", "t_off": 60.0}, "t_off: must not exceed t_end"),
    ({"protocol": "oscillatory", "omega": 1.0, "t_off": 1.0}, "t_off: only the cessation"),
    ({"protocol": "shaken"}, "protocol: expected one of"),
])
def test_simulate_refuses_bad_protocol_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate(0.3, t_end=50.0, **kwargs)


@functools.cache
def oscillatory_reference(dim, omega, G, t_end):
    f = model_rhs(dim, G, protocol="oscillatory", omega=omega)
    y0 = initial_state(dim, np.ones(dim), np.eye(3))[0]
    sol = solve_ivp(lambda t, y: f(y, t), (0.0, t_end), y0, method="DOP853", rtol=1e-13,
                    atol=1e-15, dense_output=True)
    assert sol.success
    return sol


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("method", ["dopri5", "dop853", "rodas4"])
def test_oscillatory_trajectories_match_a_reference(method, dim):
    omega, G = 2.0, 0.5
    t = np.linspace(0.0, 9.0, 19)
    ref = oscillatory_reference(dim, omega, G, 9.0)
    df = simulate(G, dim=dim, protocol="oscillatory", omega=omega, t_end=9.0, t_eval=t,
                  method=method, rtol=1e-10, atol=1e-12)
    n = 3 if dim == 2 else 6
    np.testing.assert_allclose(df[[f"tau_{i}{j}" for i, j in
                                   (("1", "1"), ("2", "2"), ("1", "2"))]].to_numpy(),
                               ref.sol(t)[[n, n + 1, n + 2 if dim == 2 else n + 3]].T,
                               atol=5e-8)


@pytest.mark.parametrize("dim", [2, 3])
def test_cessation_matches_a_two_piece_reference(dim):
    # Before t_off the steady flow, after it no flow: two smooth integrations by scipy.
    G, t_off, t_end = 0.4, 3.3, 6.0
    axes = np.array((1.4, 1 / 1.4)) if dim == 2 else np.array((1.4, 1.0, 1 / 1.4))
    y0, mu0 = initial_state(dim, axes, np.eye(3))
    on = solve_ivp(lambda t, y: model_rhs(dim, G)(y), (0.0, t_off), y0, method="DOP853",
                   rtol=1e-13, atol=1e-15)
    off = solve_ivp(lambda t, y: model_rhs(dim, G, protocol="rest")(y), (t_off, t_end),
                    on.y[:, -1], method="DOP853", rtol=1e-13, atol=1e-15)
    for method in (1, 0, 2):  # rodas4, dopri5, dop853
        status, y, _ = run_trajectory(dim, method, G, y0, np.eye(3), mu0, [t_off, t_end],
                                      protocol="cessation", t_off=t_off)
        assert status == STATUS_OK
        np.testing.assert_allclose(y[0], on.y[:, -1], atol=1e-8)
        np.testing.assert_allclose(y[1], off.y[:, -1], atol=1e-8)


def test_steps_resolve_the_forcing():
    # A circle in an oscillating solid rotation (mixed flow, lam = -1) does not respond at all:
    # the error control alone would then take one step per cycle (each cycle ends on a step).
    # No step is longer than an eighth of a period.
    omega, cycles = 4.0, 5
    df = simulate(0.5, dim=2, flow="mixed", lam=-1.0, protocol="oscillatory", omega=omega,
                  method="dopri5", t_end=cycles * 2 * math.pi / omega, n_out=3)
    assert df.attrs["status"] == "ok"
    np.testing.assert_array_equal(df.D, 0.0)
    assert 8 * cycles <= df.attrs["n_steps"] <= 8 * cycles + 10  # + the initial growth


@pytest.mark.parametrize("dim", [2, 3])
def test_oscillatory_flow_is_frame_indifferent(dim):
    rng = np.random.default_rng(31 + dim)
    if dim == 3:
        q = random_rotation(rng)
        axes, frame = (1.5, 1.0, 0.7), random_rotation(rng)
        l0 = np.array([[0.2, 1.0, 0.3], [0.1, -0.5, 0.0], [0.0, 0.4, 0.3]])
    else:
        angle = 0.6
        q = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0],
                      [0, 0, 1.0]])
        axes, frame, l0 = (1.4, 1 / 1.4), np.eye(3), SHEAR
    kw = dict(t_end=9.0, n_out=19, rtol=1e-11, atol=1e-13, dim=dim, axes=axes,
              protocol="oscillatory", omega=1.7)
    cut = slice(None) if dim == 3 else slice(0, 2)
    base = simulate(0.4, velocity_gradient=l0[cut, cut], orientation=frame, **kw)
    turned_l0 = q @ l0 @ q.T
    turned = simulate(0.4, velocity_gradient=turned_l0[cut, cut], orientation=q @ frame, **kw)
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)) if dim == 3 else \
        ((0, 0), (1, 1), (0, 1))
    for name in ("A", "tau", "Xi"):
        m = np.zeros((len(base), 3, 3))
        for i, j in pairs:
            m[:, i, j] = m[:, j, i] = base[f"{name}_{i + 1}{j + 1}"]
        expected = np.einsum("ia,nab,jb->nij", q, m, q)
        for i, j in pairs:
            np.testing.assert_allclose(turned[f"{name}_{i + 1}{j + 1}"], expected[:, i, j],
                                       atol=1e-8)


def _restart_kwargs(row, dim):
    """Simulate's initial shape and stress of a trajectory row (its A and tau)."""
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    a = np.zeros((3, 3))
    tau = np.zeros((3, 3))
    for i, j in pairs:
        if dim == 2 and 2 in (i, j):
            continue
        a[i, j] = a[j, i] = row[f"A_{i + 1}{j + 1}"]
        tau[i, j] = tau[j, i] = row[f"tau_{i + 1}{j + 1}"]
    w, v = np.linalg.eigh(a[:dim, :dim])
    frame = np.eye(3)
    frame[:dim, :dim] = v
    if np.linalg.det(frame) < 0:
        frame[:, 0] = -frame[:, 0]
    return {"axes": np.sqrt(w), "orientation": frame, "tau0": tau[:dim, :dim]}


@pytest.mark.parametrize("dim", [2, 3])
def test_time_translation(dim):
    # The oscillatory forcing is periodic: restarting at t = 0 from the state at the end of the
    # second cycle continues the trajectory. Cessation after t_off is the rest protocol.
    omega, G = 1.5, 0.35
    period = 2 * math.pi / omega
    kw = dict(dim=dim, rtol=1e-11, atol=1e-13)
    t = np.linspace(0.0, 3 * period, 31)
    full = simulate(G, protocol="oscillatory", omega=omega, t_end=3 * period, t_eval=t, **kw)
    at = full.iloc[20]  # t = 2 periods
    assert at.t == pytest.approx(2 * period)
    later = t[20:] - t[20]
    again = simulate(G, protocol="oscillatory", omega=omega, t_end=later[-1], t_eval=later,
                     **_restart_kwargs(at, dim), **kw)
    for column in ("Xi_12", "Xi_11", "tau_12", "A_11", "A_12"):
        np.testing.assert_allclose(again[column], full[column].iloc[20:], atol=1e-8)
    t = np.linspace(0.0, 8.0, 17)
    stopped = simulate(G, protocol="cessation", t_off=4.0, t_end=8.0, t_eval=t, **kw)
    resting = simulate(G, protocol="rest", t_end=4.0, t_eval=t[8:] - 4.0,
                       **_restart_kwargs(stopped.iloc[8], dim), **kw)
    for column in ("Xi_12", "tau_11", "tau_12", "A_11", "A_12"):
        np.testing.assert_allclose(resting[column], stopped[column].iloc[8:], atol=1e-8)
