"""The contract every registered stepper keeps, checked on each of them in 2-D and 3-D.

A stepper is a module of ``softparticles.kernels.ode`` listed in ``codes.STEPPER``
(``kernels.ode.registry``). Through the trajectory kernel, on the package's right-hand side:
its observed order of accuracy is the ``ORDER`` it declares, its continuous extension (raised
by ``extend_dense``) the ``DENSE_ORDER`` it declares, an accepted step costs ``rhs_per_step(n)``
evaluations, it reports the failure statuses, agrees with scipy's DOP853 at tight tolerance and
conserves the linear invariant ``tr Psi = log det A``, and keeps its order when the far field
depends on time (an oscillatory flow: the stages' times, and the Rosenbrock method's df/dt
term). References: scipy ``solve_ivp`` on the same compiled right-hand side at rtol 1e-13.
"""

import functools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import frame_from_angles, initial_state, model_rhs, run_trajectory
from softparticles.codes import (
    STATUS_MAX_STEPS,
    STATUS_NON_FINITE,
    STATUS_OK,
    STATUS_STEP_UNDERFLOW,
    STEPPER_LABELS,
)
from softparticles.kernels.ode.registry import METHODS

G = 2.0  # non-stiff: h * (relaxation rate) stays small for the steps used below
AXES = {2: (1.6, 1.0 / 1.6), 3: (2.0, 1.0, 0.5)}
ANGLES = {2: (0.3, 0.0, 0.0), 3: (0.3, 0.2, 0.1)}
T_END = 2.0
STEPPERS = [pytest.param(code, id=label) for code, label in enumerate(STEPPER_LABELS)]
DIMS = [2, 3]


def start(dim):
    frame = frame_from_angles(ANGLES[dim])
    y0, mu0 = initial_state(dim, np.array(AXES[dim]), frame)
    return y0, frame, mu0


def run(dim, stepper, t_out, **kwargs):
    y0, frame, mu0 = start(dim)
    y0 = kwargs.pop("y0", y0)
    return run_trajectory(dim, stepper, kwargs.pop("G", G), y0, frame, mu0, t_out, **kwargs)


@functools.cache
def reference(dim, t_end=T_END, g=G):
    f = model_rhs(dim, g)
    sol = solve_ivp(lambda t, y: f(y), (0.0, t_end), start(dim)[0], method="DOP853",
                    rtol=1e-13, atol=1e-15, dense_output=True)
    assert sol.success
    return sol


def fitted_order(errors):
    """Slope of log error against log h over the five smallest h clear of the rounding floor.

    The floor is taken as the smallest error; the fit keeps errors above 100 times it.
    """
    hs = np.array(sorted(errors))[::-1]
    floor = min(errors.values())
    usable = [h for h in hs if errors[h] > 100.0 * floor][-5:]
    assert len(usable) >= 3, errors
    return np.polyfit(np.log(usable), np.log([errors[h] for h in usable]), 1)[0]


STEP_SIZES = 0.4 * 0.75 ** np.arange(12)  # 0.4 down to 0.017: every order finds its range


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("stepper", STEPPERS)
def test_observed_order_is_the_declared_order(stepper, dim):
    expected = reference(dim).y[:, -1]
    errors = {}
    for h in STEP_SIZES:
        n_steps = round(T_END / h)
        status, y, stats = run(dim, stepper, [T_END], h_fixed=T_END / n_steps)
        assert status == STATUS_OK and stats[0] == n_steps
        errors[T_END / n_steps] = np.max(np.abs(y[-1] - expected))
    # At a given time a method may converge faster than its order (its leading error term can
    # be small there: DOPRI5 shows about 6 in 2-D), never slower.
    # Here too a method may converge faster than its order (DOPRI5 and RODAS4 show about
    # 7 and 6 in 2-D), never slower.
    assert fitted_order(errors) > METHODS[stepper].ORDER - 0.5, errors


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("stepper", STEPPERS)
def test_dense_output_inside_fixed_steps_has_the_declared_order(stepper, dim):
    # Output times strictly inside the steps are reached through the continuous extension
    # alone: its error is the global error plus the interpolant's, O(h^min(p, q + 1)).
    method = METHODS[stepper]
    ref = reference(dim)
    errors = {}
    for h in STEP_SIZES:
        n_steps = round(T_END / h)
        h = T_END / n_steps
        t_in = (np.arange(n_steps) + 0.37) * h
        status, y, stats = run(dim, stepper, [*t_in, T_END], h_fixed=h)
        assert status == STATUS_OK
        n = y.shape[1]
        assert stats[2] == 1 + n_steps * (method.rhs_per_step(n) + method.RHS_PER_DENSE)
        errors[h] = np.max(np.abs(y[:-1] - ref.sol(t_in).T))
    expected = min(method.ORDER, method.DENSE_ORDER + 1)
    assert fitted_order(errors) > expected - 0.7, errors


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("stepper", STEPPERS)
def test_a_step_costs_the_declared_right_hand_sides(stepper, dim):
    # Fixed steps to a single output at the end: f(y0) and each step's own evaluations only
    # (first same as last: the step's last stage is the next one's first).
    status, y, stats = run(dim, stepper, [T_END], h_fixed=0.1)
    assert status == STATUS_OK
    assert stats[2] == 1 + stats[0] * METHODS[stepper].rhs_per_step(y.shape[1])


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("stepper", STEPPERS)
def test_adaptive_steps_meet_a_tight_tolerance(stepper, dim):
    t_out = np.linspace(0.0, T_END, 9)
    status, y, stats = run(dim, stepper, t_out, rtol=1e-10, atol=1e-12)
    assert status == STATUS_OK and stats[3] == len(t_out)
    np.testing.assert_allclose(y, reference(dim).sol(t_out).T, rtol=0, atol=1e-7)
    # and loose tolerances buy fewer evaluations.
    _, _, loose = run(dim, stepper, t_out, rtol=1e-5, atol=1e-7)
    assert loose[2] < stats[2]


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("stepper", STEPPERS)
def test_trace_of_log_shape_is_conserved(stepper, dim):
    # tr Psi = log det A is linear in the state with d(tr Psi)/dt = 0 at every state.
    status, y, _ = run(dim, stepper, np.linspace(0.0, 10.0, 21), rtol=1e-8, atol=1e-10, G=0.4)
    assert status == STATUS_OK
    trace = y[:, :dim].sum(axis=1)
    np.testing.assert_allclose(trace, trace[0], rtol=0, atol=1e-13)


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("stepper", STEPPERS)
def test_failures_end_with_their_status(stepper, dim):
    status, _, stats = run(dim, stepper, [50.0], max_steps=10)
    assert status == STATUS_MAX_STEPS and stats[0] + stats[1] == 10
    status, _, _ = run(dim, stepper, [1.0], rtol=1e-300, atol=1e-300)
    assert status == STATUS_STEP_UNDERFLOW
    y_bad = np.full(start(dim)[0].size, np.nan)
    for h_fixed in (0.0, 0.1):
        status, _, _ = run(dim, stepper, [1.0], y0=y_bad, h_fixed=h_fixed)
        assert status == STATUS_NON_FINITE


OMEGA = 3.0
PERIOD = 2.0 * np.pi / OMEGA
T_OSC = 0.75 * PERIOD  # not a whole period, where errors of a cycle partly cancel


@functools.cache
def oscillatory_reference(dim):
    f = model_rhs(dim, G, protocol="oscillatory", omega=OMEGA)
    sol = solve_ivp(lambda t, y: f(y, t), (0.0, T_OSC), start(dim)[0], method="DOP853",
                    rtol=1e-13, atol=1e-15)
    assert sol.success
    return sol.y[:, -1]


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("stepper", STEPPERS)
def test_observed_order_holds_in_a_time_dependent_flow(stepper, dim):
    # g = cos(omega t) over three quarters of a period in fixed steps of at most an eighth of
    # it (the protocol's longest step). A stage taken at the wrong time, or a Rosenbrock step
    # without its df/dt term, is only first- or second-order accurate here.
    expected = oscillatory_reference(dim)
    errors = {}
    for n_steps in (6, 8, 12, 16, 24, 32, 48, 64, 96, 128):
        h = T_OSC / n_steps
        status, y, stats = run(dim, stepper, [T_OSC], h_fixed=h, protocol="oscillatory",
                               omega=OMEGA)
        assert status == STATUS_OK and stats[0] == n_steps
        errors[h] = np.max(np.abs(y[-1] - expected))
    # Here too a method may converge faster than its order (DOPRI5 and RODAS4 show about
    # 7 and 6 in 2-D), never slower.
    assert fitted_order(errors) > METHODS[stepper].ORDER - 0.5, errors
