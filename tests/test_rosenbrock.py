"""RODAS4 Rosenbrock stepper: orders, stiff stability, adaptive cost, dense output, LU, Jacobian.

References are scipy integrations of the same numba right-hand side through a Python wrapper
(DOP853 where the problem is not stiff, Radau where it is). Run with ``-s`` to see the
measured orders and the step / RHS counts against DOPRI5.
"""

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import SHEAR, bind_model, frame_from_angles, initial_state, model_rhs
from softparticles.api import simulate
from softparticles.kernels.math.linalg import lu_factor_small, lu_solve_small
from softparticles.kernels.model.layout import new_workspace as new_model_workspace
from softparticles.kernels.model.params import pack_params
from softparticles.kernels.ode.control import error_norm
from softparticles.kernels.ode.dense import dense_eval, dense_rate
from softparticles.kernels.ode.rodas4 import (
    GAMMA,
    jacobian_fd,
    new_workspace,
    rodas4_step,
    rodas4_step_with_jacobian,
    rodas_next_step,
)

WS = new_model_workspace()
AXES = {2: (1.6, 1.0 / 1.6), 3: (2.0, 1.0, 0.5)}  # unit determinant
ANGLES = {2: (0.3,), 3: (0.3, 0.2, 0.1)}  # see checks.rotation_from_angles


def ellipsoid_state(dim):
    """Psi = log A of a rotated unit-determinant ellipse/ellipsoid, tau = 0."""
    y0, _ = initial_state(dim, np.array(AXES[dim]), frame_from_angles(ANGLES[dim]))
    return y0


bound = functools.cache(bind_model)


@functools.cache
def _rhs(dim, G):
    return model_rhs(dim, G)


def f(dim, y, G):
    return _rhs(dim, G)(y)


@functools.cache
def reference(dim, G, t_end, method, tol):
    """Dense scipy solution from ellipsoid_state(dim) on [0, t_end]."""
    sol = solve_ivp(lambda t, y: f(dim, y, G), (0.0, t_end), ellipsoid_state(dim), method=method,
                    rtol=tol, atol=tol, dense_output=True)
    assert sol.success
    return sol


class Rodas:
    """Work arrays of one integration and thin wrappers around the kernels."""

    def __init__(self, dim, G, y0, rtol=1e-6, atol=1e-8):
        self.dim, self.params, self.rtol, self.atol = dim, pack_params(G, SHEAR), rtol, atol
        n = y0.size
        self.rws = new_workspace(n)
        self.y = np.array(y0, dtype=float)
        self.f0 = f(dim, self.y, G)
        self.y_new = np.empty(n)
        self.f_new = np.empty(n)
        self.dense = np.empty((4, n))

    def step(self, h, reuse_jacobian=False):
        kernel = bound(rodas4_step_with_jacobian if reuse_jacobian else rodas4_step, self.dim)
        return kernel(self.params, WS, 0.0, self.y, self.f0, float(h), self.rtol, self.atol,
                      self.rws, self.y_new, self.f_new, self.dense)

    def accept(self):
        self.y[:] = self.y_new
        self.f0[:] = self.f_new


def fixed_steps(dim, G, y0, h, n_steps, t0=0.0, ref=None):
    """n_steps fixed steps of size h; returns the end state (and max error vs ref if given)."""
    r = Rodas(dim, G, y0)
    worst = 0.0
    for i in range(n_steps):
        r.step(h)
        r.accept()
        if ref is not None:
            worst = max(worst, np.max(np.abs(r.y - ref.sol(t0 + (i + 1) * h))))
    return r.y, worst


def adaptive(dim, G, t_end, rtol, atol, h0=1e-4):
    """Error-controlled RODAS4 integration to t_end, reusing J after a rejection."""
    n = ellipsoid_state(dim).size
    r = Rodas(dim, G, ellipsoid_state(dim), rtol, atol)
    control = r.rws[7]
    t, h = 0.0, h0
    accepted = rejected = fresh_jacobians = 0
    n_rhs = 1  # f(y0)
    reuse = False
    while t < t_end:
        last = t + h >= t_end * (1.0 - 1e-14)
        if last:
            h = t_end - t
        err, used = r.step(h, reuse_jacobian=reuse)
        n_rhs += used
        fresh_jacobians += not reuse
        h_next = rodas_next_step(h, err, control)
        if err <= 1.0:
            accepted += 1
            t = t_end if last else t + h
            r.accept()
            reuse = False
        else:
            rejected += 1
            reuse = True  # same y: the Jacobian in the workspace is still f'(y)
        h = h_next
        assert accepted + rejected < 100_000
    # Cost model: n + 6 per step with a fresh Jacobian, 6 when reusing it.
    assert n_rhs == 1 + (n + 6) * fresh_jacobians + 6 * (accepted + rejected - fresh_jacobians)
    return r.y, accepted, rejected, n_rhs


def orders(hs, errors):
    return np.log(np.asarray(errors[:-1]) / np.asarray(errors[1:])) / np.log(
        np.asarray(hs[:-1]) / np.asarray(hs[1:]))


# --------------------------------------------------------------------------------------------
# Single steps (non-stiff, G = 0.5); the global order is in test_steppers.py
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=[2, 3])
def single_steps(request):
    """One step of each size h from ellipsoid_state(dim) at G = 0.5, with a dense reference."""
    dim = request.param
    G = 0.5
    ref = reference(dim, G, 0.2, "DOP853", 1e-13)
    hs = [0.2, 0.1, 0.05]
    steps = []
    for h in hs:
        r = Rodas(dim, G, ellipsoid_state(dim), rtol=0.0, atol=1.0)  # err = RMS of k6
        err, n_rhs = r.step(h)
        steps.append((h, err, n_rhs, r))
    return dim, G, ref, hs, steps


def test_local_error_and_embedded_estimate_orders(single_steps):
    dim, _, ref, hs, steps = single_steps
    local = [np.max(np.abs(r.y_new - ref.sol(h))) for h, _, _, r in steps]
    estimate = [err for _, err, _, _ in steps]
    p_local, p_est = orders(hs, local), orders(hs, estimate)
    print(f"\n[{dim}-D] local error orders {p_local}, embedded estimate orders {p_est}")
    assert np.all(p_local > 4.6), p_local  # O(h^5)
    assert np.all((p_est > 3.6) & (p_est < 4.4)), p_est  # O(h^4): the 3rd-order embedded pair
    # The estimate is a sensible size: of the order of the embedded method's own error.
    assert np.all(np.array(estimate) > np.array(local))


def test_rhs_evaluations_per_step(single_steps):
    dim, _, _, _, steps = single_steps
    n = 6 if dim == 2 else 12
    assert all(n_rhs == n + 6 for _, _, n_rhs, _ in steps)


def test_dense_output_is_third_order_and_hits_the_end_points(single_steps):
    dim, G, ref, hs, steps = single_steps
    n = 6 if dim == 2 else 12
    out = np.empty(n)
    value_errors, slope_errors = [], []
    for h, _, _, r in steps:
        worst_value = worst_slope = 0.0
        for s in (0.3, 0.5, 0.8):
            dense_eval(s, h, r.y, r.dense, out)
            worst_value = max(worst_value, np.max(np.abs(out - ref.sol(s * h))))
            dense_rate(s, r.dense, out)
            worst_slope = max(worst_slope, np.max(np.abs(out - f(dim, ref.sol(s * h), G))))
        value_errors.append(worst_value)
        slope_errors.append(worst_slope)
        dense_eval(0.0, h, r.y, r.dense, out)
        np.testing.assert_array_equal(out, r.y)
        dense_eval(1.0, h, r.y, r.dense, out)
        np.testing.assert_allclose(out, r.y_new, rtol=0, atol=1e-14)
        assert r.dense[3].tolist() == [0.0] * n  # RODAS4's polynomial is cubic
    p_value, p_slope = orders(hs, value_errors), orders(hs, slope_errors)
    print(f"\n[{dim}-D] dense output orders {p_value}, its derivative {p_slope}")
    assert np.all((p_value > 3.5) & (p_value < 4.6)), p_value  # local error O(h^4)
    assert np.all(p_slope > 2.5), p_slope  # derivative O(h^3)


def test_dense_helpers_follow_the_common_convention():
    # Any stepper's coefficients, including a 4th-degree term (DOPRI5 will fill it).
    rng = np.random.default_rng(5)
    n, h, s = 7, 0.3, 0.65
    y, dense = rng.normal(size=n), rng.normal(size=(4, n))
    out = np.empty(n)
    dense_eval(s, h, y, dense, out)
    expected = y + h * sum(dense[m] * s ** (m + 1) for m in range(4))
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-14)
    dense_rate(s, dense, out)
    expected = sum((m + 1) * dense[m] * s**m for m in range(4))
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-14)


# --------------------------------------------------------------------------------------------
# Stiff regime
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_stiff_large_steps_are_stable_and_accurate(dim):
    # G = 1e-3: relaxation rates ~ (2/G) P/(1-2P) ~ 1e3, so DOPRI5 is limited to h ~ 1.5e-3.
    G, t_end, t0 = 1e-3, 10.0, 0.05
    ref = reference(dim, G, t_end, "Radau", 1e-11)
    # From tau = 0 the first step crosses the initial stress layer (width ~ G) unresolved:
    # the estimate flags it, so error control would reject it.
    err_layer, _ = Rodas(dim, G, ellipsoid_state(dim)).step(0.5)
    assert err_layer > 1e3, err_layer
    # Past the layer (t0 >> G), on the slow manifold:
    y_start = ref.sol(t0)
    errors = {}
    for h in (0.5, 0.25):
        y, worst = fixed_steps(dim, G, y_start, h, round((t_end - t0) / h), t0=t0, ref=ref)
        assert np.all(np.isfinite(y))
        errors[h] = worst
    print(f"\n[{dim}-D] G = 1e-3, max error over t in [0.05, 10]: {errors}")
    assert errors[0.5] < 0.3  # stable; near the fast 2-D flip h = 0.5 is merely coarse
    assert errors[0.25] < 5e-3
    assert errors[0.25] < errors[0.5] / 8.0


# --------------------------------------------------------------------------------------------
# Adaptive integration: accuracy and cost
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("G", [0.01, 0.1, 1.0])
@pytest.mark.parametrize("dim", [2, 3])
def test_adaptive_integration_meets_tolerance(dim, G):
    t_end, rtol, atol = 20.0, 1e-6, 1e-8
    ref = reference(dim, G, t_end, "DOP853", 1e-12).y[:, -1]  # agrees with Radau to 1e-11
    y, accepted, rejected, n_rhs = adaptive(dim, G, t_end, rtol, atol)
    scaled_error = np.max(np.abs(y - ref) / (atol + rtol * np.abs(ref)))
    # DOPRI5 through the public API, same problem and tolerances.
    dp = simulate(G, velocity_gradient=SHEAR, axes=AXES[dim], orientation=ANGLES[dim],
                  t_end=t_end, n_out=2, rtol=rtol, atol=atol, dim=dim).attrs
    print(f"\n[{dim}-D] G = {G}: RODAS4 {accepted} steps + {rejected} rejected, {n_rhs} RHS, "
          f"error / tol = {scaled_error:.2f} | DOPRI5 {dp['n_steps']} + {dp['n_rejected']}, "
          f"{dp['n_rhs']} RHS")
    assert scaled_error < 10.0, scaled_error  # measured 0.06 - 2.5


# --------------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------------


def central_difference_jacobian(dim, y, G, rel=1e-4):
    n = y.size
    jac = np.empty((n, n))
    for j in range(n):
        d = rel * max(abs(y[j]), 1.0)
        yp, ym = y.copy(), y.copy()
        yp[j] += d
        ym[j] -= d
        jac[:, j] = (f(dim, yp, G) - f(dim, ym, G)) / (2.0 * d)
    return jac


@pytest.mark.parametrize("stress", ["zero", "random"])
@pytest.mark.parametrize("G", [0.5, 1e-3])
@pytest.mark.parametrize("dim", [2, 3])
def test_jacobian_matches_central_differences(dim, G, stress):
    y = ellipsoid_state(dim)
    n = y.size
    if stress == "random":
        y[n // 2:] = 0.3 * np.random.default_rng(3).normal(size=n // 2)
    rws = new_workspace(n)
    jac = rws[0]
    assert bound(jacobian_fd, dim)(pack_params(G, SHEAR), WS, 0.0, y, f(dim, y, G), jac, rws[4],
                                   rws[5]) == n
    expected = central_difference_jacobian(dim, y, G)
    scale = np.max(np.abs(expected))
    assert np.max(np.abs(jac - expected)) < 1e-6 * scale  # measured 1e-8 - 1e-7
    # d(tr Psi)/dt = 0 for every state, so the Jacobian's tr-Psi row sum vanishes.
    assert np.max(np.abs(jac[:dim].sum(axis=0))) < 1e-14 * scale


@pytest.mark.parametrize(("G", "h"), [(0.5, 0.1), (1e-3, 0.5)])
@pytest.mark.parametrize("dim", [2, 3])
def test_trace_of_log_shape_is_conserved(dim, G, h):
    # tr Psi = log det A is a linear invariant; conserved because J's tr-Psi rows sum to 0.
    r = Rodas(dim, G, ellipsoid_state(dim))
    trace0 = r.y[:dim].sum()
    for _ in range(10):
        r.step(h)
        r.accept()
        assert abs(r.y[:dim].sum() - trace0) < 1e-13


@pytest.mark.parametrize("n", [6, 12])
def test_lu_solves_like_numpy(n):
    rng = np.random.default_rng(n)
    piv = np.zeros(n, dtype=np.int64)
    for _ in range(5):
        a = rng.normal(size=(n, n))
        a[0, 0] = 0.0  # forces a row interchange
        b = rng.normal(size=n)
        lu = a.copy()
        assert lu_factor_small(lu, piv) == 0
        x = b.copy()
        lu_solve_small(lu, piv, x)
        expected = np.linalg.solve(a, b)
        tol = 1e-13 * np.linalg.cond(a) * np.max(np.abs(expected))
        np.testing.assert_allclose(x, expected, rtol=0, atol=tol)
        np.testing.assert_allclose(a @ x, b, rtol=0, atol=1e-12 * np.max(np.abs(a)) * n)


def test_lu_flags_singular_and_non_finite_matrices():
    rng = np.random.default_rng(0)
    n = 6
    piv = np.zeros(n, dtype=np.int64)
    rank_deficient = rng.normal(size=(n, n - 1)) @ rng.normal(size=(n - 1, n))
    assert lu_factor_small(rank_deficient.copy(), piv) > 0
    assert lu_factor_small(np.zeros((n, n)), piv) == 1
    with_nan = rng.normal(size=(n, n))
    with_nan[2, 3] = np.nan
    assert lu_factor_small(with_nan, piv) > 0


def test_singular_matrix_or_non_finite_state_gives_infinite_error():
    dim, G, h = 3, 0.5, 0.1
    r = Rodas(dim, G, ellipsoid_state(dim))
    r.step(h)
    # A Jacobian with eigenvalue 1/(gamma h) makes I/(gamma h) - J singular.
    r.rws[0][:] = np.eye(12) / (GAMMA * h)
    err, n_rhs = r.step(h, reuse_jacobian=True)
    assert err == math.inf and n_rhs == 0
    r = Rodas(dim, G, np.full(12, np.nan))
    err, _ = r.step(h)
    assert err == math.inf
    r = Rodas(dim, G, ellipsoid_state(dim))
    r.f0[4] = np.inf
    err, _ = r.step(h)
    assert err == math.inf


def test_error_norm_is_the_scaled_rms():
    rng = np.random.default_rng(2)
    y, y_new, e = rng.normal(size=(3, 12))
    rtol, atol = 1e-3, 1e-6
    expected = np.sqrt(np.mean((e / (atol + rtol * np.maximum(abs(y), abs(y_new)))) ** 2))
    assert error_norm(y, y_new, e, rtol, atol) == pytest.approx(expected, rel=1e-14)


def test_step_size_controller():
    control = new_workspace(6)[7]
    # First accepted step: standard proposal h * 0.9 err^(-1/4), clamped to [0.2, 6].
    assert rodas_next_step(1.0, 0.0625, control) == pytest.approx(1.8)
    assert control.tolist()[:3] == [1.0, 0.0625, 0.0]
    # Error growing between accepted steps: Gustafsson's prediction is the smaller one.
    h_std = 2.0 * 0.9 * 0.5**-0.25
    h_pred = 2.0 * (2.0 / 1.0) * 0.9 * (0.0625 / 0.25) ** 0.25
    assert rodas_next_step(2.0, 0.5, control) == pytest.approx(min(h_std, h_pred))
    # Rejection, then no growth on the next accepted step.
    assert rodas_next_step(2.0, 1e8, control) == pytest.approx(0.4)
    assert control[2] == 1.0
    assert rodas_next_step(0.4, 1e-6, control) == pytest.approx(0.4)
    assert control[2] == 0.0
    assert rodas_next_step(0.4, 0.0, control) == pytest.approx(0.4 * 6.0)  # growth cap
    assert rodas_next_step(1.0, math.inf, control) == pytest.approx(0.2)
    assert rodas_next_step(1.0, math.nan, control) == pytest.approx(0.2)
