"""Dormand-Prince 5(4) stepper: order of accuracy, agreement with scipy, status codes."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import SHEAR, frame_from_angles, initial_state
from softparticles.kernels.dopri5 import (
    STATUS_MAX_STEPS,
    STATUS_NON_FINITE,
    STATUS_STEP_UNDERFLOW,
    STATUS_SUCCESS,
)
from softparticles.kernels.model import new_workspace, rhs
from softparticles.kernels.trajectory import integrate_trajectory

G = 0.4
AXES = np.array([2.0, 1.0, 0.5])
ANGLES = (0.3, 0.2, 0.1)


def _run(t_out, dim=3, rtol=1e-10, atol=1e-12, h_fixed=0.0, max_steps=10**7, y0=None,
         l0=SHEAR, G=G):
    frame = frame_from_angles(ANGLES) if dim == 3 else frame_from_angles((0.3, 0.0, 0.0))
    axes = AXES if dim == 3 else AXES[:2]
    y_init, mu0 = initial_state(dim, axes, frame)
    if y0 is not None:
        y_init = y0
    m = len(t_out)
    n = y_init.size
    y_out = np.full((m, n), np.nan)
    frame_out = np.full((m, 3, 3), np.nan)
    mu_out = np.full((m, 3), np.nan)
    xi_out = np.full((m, 3, 3), np.nan)
    theta_out = np.full(m, np.nan)
    stats = np.zeros(4, dtype=np.int64)
    status = integrate_trajectory(dim, l0, 2.0 / G, 0, y_init, frame, mu0, np.asarray(t_out, float),
                                  rtol, atol, np.inf, max_steps, h_fixed, y_out, frame_out, mu_out,
                                  xi_out, theta_out, stats)
    return status, y_out, stats


@pytest.mark.parametrize("dim", [2, 3])
def test_observed_order_is_five(dim):
    # G = 2 keeps h * (relaxation rate) small: at small G the stiff stress modes are damped
    # by the stability function and the observed order is pre-asymptotic (higher than 5).
    t_end = 3.0
    _, ref, _ = _run([t_end], dim=dim, rtol=1e-13, atol=1e-14, G=2.0)
    steps = np.array([0.1, 0.05, 0.025, 0.0125])
    errors = []
    for h in steps:
        status, y, _ = _run([t_end], dim=dim, h_fixed=h, G=2.0)
        assert status == STATUS_SUCCESS
        errors.append(np.max(np.abs(y[-1] - ref[-1])))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 4.7 < slope < 5.7, (slope, errors)


def test_dense_output_order_at_step_midpoints():
    # Midpoints of fixed steps are reached through the continuous extension only.
    t_end = 2.0
    errors = []
    for h in (0.1, 0.05, 0.025):
        t_mid = np.arange(0.5 * h, t_end, h)[:5]
        _, ref, _ = _run([*t_mid, t_end], rtol=1e-13, atol=1e-14)
        _, y, _ = _run([*t_mid, t_end], h_fixed=h)
        errors.append(np.max(np.abs(y[:-1] - ref[:-1])))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.8), orders


@pytest.mark.parametrize("dim", [2, 3])
def test_agrees_with_scipy_dop853_on_the_same_model(dim):
    t_out = np.linspace(0.0, 15.0, 16)
    status, y, _ = _run(t_out, dim=dim)
    assert status == STATUS_SUCCESS
    ws = new_workspace()

    def f(t, state):
        out = np.empty_like(state)
        rhs(dim, state, out, SHEAR, 2.0 / G, 0, ws)
        return out

    sol = solve_ivp(f, (0.0, 15.0), y[0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t_out)
    np.testing.assert_allclose(y, sol.y.T, rtol=0, atol=1e-8)


def test_fsal_costs_six_evaluations_per_attempted_step():
    status, _, stats = _run([10.0])
    assert status == STATUS_SUCCESS
    n_acc, n_rej, n_rhs, _ = stats
    assert n_rhs == 6 * (n_acc + n_rej) + 2  # + f(y0) + the initial-step probe


def test_trace_of_log_shape_is_conserved():
    # tr Psi = log det A is linear in the state, so RK methods conserve it to rounding.
    status, y, _ = _run(np.linspace(0, 30, 61))
    assert status == STATUS_SUCCESS
    trace = y[:, 0] + y[:, 1] + y[:, 2]
    np.testing.assert_allclose(trace, trace[0], atol=1e-13)


def test_status_codes():
    status, _, stats = _run([50.0], max_steps=10)
    assert status == STATUS_MAX_STEPS
    assert stats[0] + stats[1] == 10
    status, _, _ = _run([1.0], rtol=1e-300, atol=1e-300)
    assert status == STATUS_STEP_UNDERFLOW
    y_bad = np.full(12, np.nan)
    status, _, _ = _run([1.0], y0=y_bad)
    assert status == STATUS_NON_FINITE
    status, _, _ = _run([1.0], y0=y_bad, h_fixed=0.1)
    assert status == STATUS_NON_FINITE
