"""DOP853: its tables, single steps and dense output against scipy's, its controller.

The orders, cost and statuses every stepper shares are in test_steppers.py.

References are independent of the kernels: scipy's tables (``dop853_coefficients``, from the
same source, Hairer's ``dop853.f``) and its own ``DOP853`` solver, closed-form quadrature
conditions, scipy integrations of the same numba right-hand side through a Python wrapper at
tight tolerance (rtol 1e-13), and the linear invariant ``tr Psi = log det A``. Run with ``-s``
to see the measured orders and costs.
"""

import functools
import math

import numpy as np
import pytest
from scipy.integrate import DOP853, solve_ivp
from scipy.integrate._ivp import dop853_coefficients as hairer

from helpers import SHEAR, bind_model, frame_from_angles, initial_state, model_rhs, unpack_state
from softparticles.api import simulate
from softparticles.kernels.model.layout import new_workspace
from softparticles.kernels.model.params import pack_params
from softparticles.kernels.ode import control, dop853
from softparticles.kernels.ode.dense import N_DENSE, dense_eval, dense_rate

WS = new_workspace()
G = 1.0  # non-stiff: h * (relaxation rate) stays small for the steps used below
AXES = {2: (1.6, 1.0 / 1.6), 3: (2.0, 1.0, 0.5)}  # unit determinant
ANGLES = {2: (0.3,), 3: (0.3, 0.2, 0.1)}  # see checks.rotation_from_angles
PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
TIGHT = {"rtol": 1e-13, "atol": 1e-15}


def ellipsoid_state(dim):
    """Psi = log A of a rotated unit-determinant ellipse/ellipsoid, tau = 0; and the frame."""
    frame = frame_from_angles(ANGLES[dim] + (0.0,) * (3 - len(ANGLES[dim])))
    y0, mu0 = initial_state(dim, np.array(AXES[dim]), frame)
    return y0, frame, mu0


@functools.cache
def _rhs(dim, g):
    return model_rhs(dim, g)


def f(dim, y, g=G):
    return _rhs(dim, g)(y)


@functools.cache
def reference(dim, t_end, g=G):
    """Dense tight-tolerance scipy DOP853 solution from ellipsoid_state(dim) on [0, t_end]."""
    sol = solve_ivp(lambda t, y: f(dim, y, g), (0.0, t_end), ellipsoid_state(dim)[0],
                    method="DOP853", dense_output=True, **TIGHT)
    assert sol.success
    return sol


def orders(hs, errors):
    return np.log(np.asarray(errors[:-1]) / np.asarray(errors[1:])) / np.log(
        np.asarray(hs[:-1]) / np.asarray(hs[1:]))


def hairer_error_norm(k13, h, scale):
    """Hairer's DOP853 error norm from the 13 stages, with scipy's (independent) E5, E3."""
    err5 = hairer.E5 @ k13 / scale
    err3 = hairer.E3 @ k13 / scale
    e5, e3 = np.sum(err5**2), np.sum(err3**2)
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / np.sqrt(scale.size * (e5 + 0.01 * e3))


def shape_and_stress(dim, y):
    """Lab components (A_ij, tau_ij), i <= j, of kernel states y[..., n] (reference side)."""
    pairs = [(i, j) for i, j in PAIRS if i < dim and j < dim]
    rows = []
    for state in np.atleast_2d(y):
        a, tau = unpack_state(dim, state)
        rows.append([a[i, j] for i, j in pairs] + [tau[i, j] for i, j in pairs])
    return np.array(rows)


def frame_columns(dim):
    """The simulate() columns matching shape_and_stress."""
    pairs = [(i, j) for i, j in PAIRS if i < dim and j < dim]
    return ([f"A_{i + 1}{j + 1}" for i, j in pairs]
            + [f"tau_{i + 1}{j + 1}" for i, j in pairs])


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------


def test_stage_rows_sum_to_their_nodes():
    a, c = dop853.A, dop853.C
    assert a.shape == (16, 16) and c.shape == (16,)
    assert dop853.N_STAGES == 12 and dop853.N_STAGES_EXTENDED == 16
    # Explicit: strictly lower triangular; every stage (the 12 main ones, the weights row 12 at
    # c = 1 and the 3 dense-output stages) is taken at the time its row sums to.
    np.testing.assert_array_equal(np.triu(a), 0.0)
    np.testing.assert_allclose(a.sum(axis=1), c, rtol=0, atol=1e-14)
    assert c[0] == 0.0 and c[11] == 1.0 and c[12] == 1.0


def test_weights_integrate_polynomials_to_order_eight():
    a, c = dop853.A, dop853.C
    b, c12 = a[12, :12], c[:12]
    assert b.sum() == pytest.approx(1.0, abs=1e-14)
    # Quadrature conditions sum_i b_i c_i^(q-1) = 1/q hold up to q = 8 and fail at q = 9.
    for q in range(1, 9):
        assert b @ c12 ** (q - 1) == pytest.approx(1.0 / q, abs=1e-14), q
    assert abs(b @ c12**8 - 1.0 / 9.0) > 1e-6
    # A few tree conditions beyond quadrature (order 3, 4, 5).
    a12 = a[:12, :12]
    assert b @ a12 @ c12 == pytest.approx(1.0 / 6.0, abs=1e-14)
    assert b @ (c12 * (a12 @ c12)) == pytest.approx(1.0 / 8.0, abs=1e-14)
    assert b @ a12 @ a12 @ c12 == pytest.approx(1.0 / 24.0, abs=1e-14)
    assert b @ a12 @ a12 @ a12 @ c12 == pytest.approx(1.0 / 120.0, abs=1e-14)


def test_error_estimators_annihilate_low_degree_polynomials():
    c13 = dop853.C[:13]
    for e, order in ((dop853.E5, 5), (dop853.E3, 3)):
        assert e.shape == (13,)
        assert e.sum() == pytest.approx(0.0, abs=1e-14)  # constants: no error on y' = const
        # The difference of two order-p quadratures vanishes on polynomials of degree < p ...
        for q in range(1, order + 1):
            assert e @ c13 ** (q - 1) == pytest.approx(0.0, abs=1e-14), (order, q)
        # ... but not beyond: it estimates an order-p error.
        assert abs(e @ c13**order) > 1e-5, order


def test_tables_match_scipy():
    np.testing.assert_allclose(dop853.A, hairer.A, rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(dop853.C, hairer.C, rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(dop853.A[12, :12], hairer.B, rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(dop853.E3, hairer.E3, rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(dop853.E5, hairer.E5, rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(dop853.D, hairer.D, rtol=1e-15, atol=1e-16)
    assert hairer.INTERPOLATOR_POWER == 7 <= N_DENSE


def test_power_basis_expands_hairers_nested_form():
    rng = np.random.default_rng(853)
    basis = dop853.POWER_BASIS
    assert basis.shape == (7, 7)
    for _ in range(20):
        big_f = rng.normal(size=7)
        x = rng.uniform(-0.5, 1.5)
        f0, f1, f2, f3, f4, f5, f6 = big_f
        nested = x * (f0 + (1 - x) * (f1 + x * (f2 + (1 - x) * (f3 + x * (
            f4 + (1 - x) * (f5 + x * f6))))))
        power = sum(x ** (m + 1) * (basis[m] @ big_f) for m in range(7))
        assert power == pytest.approx(nested, rel=1e-12, abs=1e-12)


# --------------------------------------------------------------------------------------------
# Single steps: the kernels against scipy's DOP853 and against a tight reference
# --------------------------------------------------------------------------------------------


class Step:
    """One DOP853 step of size h from y0 with its Hermite and 7th-order dense outputs."""

    def __init__(self, dim, y0, h, rtol, atol):
        n = y0.size
        self.dim, self.h, self.y = dim, h, y0
        self.k = np.full((16, n), np.nan)
        self.k[0] = f(dim, y0)
        self.y_new, y_tmp, f_stage = np.empty(n), np.empty(n), np.empty(n)
        params = pack_params(G, SHEAR)
        self.err = bind_model(dop853.dop853_step, dim)(params, WS, 0.0, y0, h, self.k,
                                                       self.y_new, y_tmp, f_stage, rtol, atol)
        self.f_new = f_stage.copy()
        self.hermite = np.full((N_DENSE, n), np.nan)
        dop853.hermite_dense(h, y0, self.y_new, self.k, self.hermite)
        self.dense = np.full((N_DENSE, n), np.nan)
        bind_model(dop853.dop853_dense, dim)(params, WS, 0.0, y0, self.y_new, h, self.k, y_tmp,
                                             f_stage, self.dense)

    def value(self, dense, s):
        out = np.empty_like(self.y)
        dense_eval(s, self.h, self.y, dense, out)
        return out

    def rate(self, dense, s):
        out = np.empty_like(self.y)
        dense_rate(s, dense, out)
        return out


@pytest.fixture(scope="module", params=[2, 3])
def single_steps(request):
    dim = request.param
    hs = [0.8, 0.4, 0.2]
    y0 = ellipsoid_state(dim)[0]
    return dim, hs, [Step(dim, y0, h, rtol=0.0, atol=1.0) for h in hs]  # err = plain norm


def test_single_step_matches_scipys_dop853(single_steps):
    dim, hs, steps = single_steps
    rtol, atol = 1e-6, 1e-8
    for h, st in zip(hs, steps, strict=True):
        # Huge tolerances: scipy accepts its first step, of exactly the given size.
        solver = DOP853(lambda t, y: f(dim, y), 0.0, st.y, 10.0, first_step=h, rtol=1.0,
                        atol=1.0)
        solver.step()
        assert solver.status == "running" and solver.t == h
        np.testing.assert_allclose(st.y_new, solver.y, rtol=0, atol=1e-13)
        np.testing.assert_allclose(st.k[:13], solver.K, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(st.f_new, solver.f, rtol=0, atol=1e-12)
        np.testing.assert_allclose(st.k[12], st.f_new, rtol=0, atol=0)
        # Error norm at ordinary tolerances, Hairer's formula with scipy's E5, E3.
        err = dop853.dop853_error_norm(st.y, st.y_new, st.k, h, rtol, atol)
        scale = atol + rtol * np.maximum(np.abs(st.y), np.abs(st.y_new))
        assert err == pytest.approx(hairer_error_norm(st.k[:13], h, scale), rel=1e-10)
        # From scipy's own stages: the estimate cancels ~10 digits, so rounding shows.
        assert err == pytest.approx(hairer_error_norm(solver.K, h, scale), rel=1e-5)
        # Continuous extension: the same polynomial as scipy's Dop853DenseOutput.
        interpolant = solver.dense_output()
        for s in (0.1, 0.37, 0.5, 0.9):
            np.testing.assert_allclose(st.value(st.dense, s), interpolant(s * h), rtol=0,
                                       atol=1e-13)


def test_single_step_local_error_and_dense_output_orders(single_steps):
    dim, hs, steps = single_steps
    ref = reference(dim, 0.8)
    local, dense, hermite, estimate, local_rms = [], [], [], [], []
    for h, st in zip(hs, steps, strict=True):
        exact = ref.sol(h)
        local.append(np.max(np.abs(st.y_new - exact)))
        local_rms.append(np.sqrt(np.mean((st.y_new - exact) ** 2)))
        estimate.append(st.err)
        s_inside = (0.25, 0.5, 0.8)
        dense.append(max(np.max(np.abs(st.value(st.dense, s) - ref.sol(s * h)))
                         for s in s_inside))
        hermite.append(max(np.max(np.abs(st.value(st.hermite, s) - ref.sol(s * h)))
                           for s in s_inside))
    p_local, p_dense = orders(hs, local), orders(hs, dense)
    p_hermite, p_est = orders(hs, hermite), orders(hs, estimate)
    print(f"\n[{dim}-D] local error orders {p_local}, dense {p_dense}, Hermite {p_hermite}, "
          f"estimate {p_est}")
    assert min(local + dense) > 1e-13  # above the reference's own error
    assert np.all(p_local > 7.5), p_local  # O(h^9)
    assert np.all(p_dense > 6.5), p_dense  # O(h^8)
    assert np.all((p_hermite > 2.5) & (p_hermite < 4.6)), p_hermite  # O(h^4)
    assert np.all(np.array(dense) < 0.1 * np.array(hermite))
    # Hairer's estimate goes from O(h^6) (large h) to O(h^8) (small h) and is pessimistic.
    assert np.all((p_est > 5.5) & (p_est < 9.0)), p_est
    assert np.all(np.array(estimate) > np.array(local_rms))


def test_dense_outputs_hit_the_step_ends_with_the_right_slopes(single_steps):
    dim, hs, steps = single_steps
    for h, st in zip(hs, steps, strict=True):
        scale = 1e-14 * max(1.0, np.max(np.abs(st.k[0])), np.max(np.abs(st.k[12])))
        for dense in (st.hermite, st.dense):
            np.testing.assert_array_equal(st.value(dense, 0.0), st.y)
            np.testing.assert_allclose(st.value(dense, 1.0), st.y_new, rtol=0, atol=1e-14)
            np.testing.assert_allclose(st.rate(dense, 0.0), st.k[0], rtol=0, atol=100 * scale)
            np.testing.assert_allclose(st.rate(dense, 1.0), st.k[12], rtol=0,
                                       atol=100 * scale / h)
        # The cubic's higher coefficients are zero; every row is finite.
        np.testing.assert_array_equal(st.hermite[3:], 0.0)
        assert np.all(np.isfinite(st.dense))
        # The three extra stages are f at their stage states (nodes 0.1, 0.2, 7/9).
        for row in (13, 14, 15):
            stage_state = st.y + h * (hairer.A[row, :row] @ st.k[:row])
            np.testing.assert_allclose(st.k[row], f(dim, stage_state), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Adaptive integration through simulate()
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_adaptive_accuracy_and_cost_track_scipys_dop853(dim):
    t_end = 20.0
    t_eval = np.linspace(0.0, t_end, 21)  # mostly inside steps: the dense output is used
    expected = shape_and_stress(dim, reference(dim, t_end).sol(t_eval).T)
    y0 = ellipsoid_state(dim)[0]
    errors, scipy_errors = [], []
    for rtol in (1e-6, 1e-8, 1e-10):
        atol = 1e-2 * rtol
        df = simulate(G, velocity_gradient=SHEAR, axes=AXES[dim], orientation=ANGLES[dim],
                      t_end=t_end, t_eval=t_eval, rtol=rtol, atol=atol, dim=dim,
                      method="dop853")
        assert df.attrs["status"] == "ok" and df.attrs["method"] == "dop853"
        sp = solve_ivp(lambda t, y: f(dim, y), (0.0, t_end), y0, method="DOP853", rtol=rtol,
                       atol=atol, t_eval=t_eval)
        assert sp.success
        errors.append(np.max(np.abs(df[frame_columns(dim)].to_numpy() - expected)))
        scipy_errors.append(np.max(np.abs(shape_and_stress(dim, sp.y.T) - expected)))
        cost = df.attrs["n_rhs"] / sp.nfev
        print(f"\n[{dim}-D] rtol {rtol:g}: error {errors[-1]:.2e} (scipy {scipy_errors[-1]:.2e})"
              f", {df.attrs['n_rhs']} RHS (scipy {sp.nfev}), {df.attrs['n_steps']} steps + "
              f"{df.attrs['n_rejected']} rejected")
        # Same method, same error norm, Hairer's controller in both: about the same work.
        assert 0.67 < cost < 1.5, cost  # measured 0.97 - 1.02
        assert 0.1 < errors[-1] / scipy_errors[-1] < 10.0, (errors[-1], scipy_errors[-1])
    # Tighter tolerances buy accuracy: two decades of rtol, more than one of error.
    assert errors[0] > 10.0 * errors[1] > 100.0 * errors[2], errors


@pytest.mark.parametrize("dim", [2, 3])
def test_determinant_is_conserved(dim):
    # tr Psi = log det A is linear in the state with d(tr Psi)/dt = 0 at every state, so every
    # stage, the step and both dense outputs keep it to rounding; simulate's outputs show it.
    df = simulate(0.4, velocity_gradient=SHEAR, axes=AXES[dim], orientation=ANGLES[dim],
                  t_end=30.0, n_out=61, rtol=1e-8, atol=1e-10, dim=dim, method="dop853")
    assert df.attrs["status"] == "ok" and len(df) == 61
    volume = df.a * df.b * (df.c if dim == 3 else 1.0)  # sqrt(det A); 1 initially
    np.testing.assert_allclose(volume, 1.0, rtol=0, atol=1e-12)
    shape = np.empty((len(df), dim, dim))
    for i in range(dim):
        for j in range(i, dim):
            shape[:, i, j] = shape[:, j, i] = df[f"A_{i + 1}{j + 1}"]
    det = np.linalg.det(shape)
    np.testing.assert_allclose(det, 1.0, rtol=0, atol=1e-11)


@pytest.mark.parametrize("dim", [2, 3])
def test_agrees_with_dopri5_at_tight_tolerance(dim):
    kwargs = {"velocity_gradient": SHEAR, "axes": AXES[dim], "orientation": ANGLES[dim],
              "t_end": 15.0, "n_out": 31, "rtol": 1e-10, "atol": 1e-12, "dim": dim}
    eighth = simulate(0.4, method="dop853", **kwargs)
    fifth = simulate(0.4, method="dopri5", **kwargs)
    assert eighth.attrs["status"] == fifth.attrs["status"] == "ok"
    columns = [*frame_columns(dim), "a", "b", "theta", "Xi_12"]
    np.testing.assert_allclose(eighth[columns].to_numpy(), fifth[columns].to_numpy(), rtol=0,
                               atol=1e-7)
    # The higher order pays off at tight tolerance.
    assert eighth.attrs["n_rhs"] < fifth.attrs["n_rhs"], (eighth.attrs, fifth.attrs)


# --------------------------------------------------------------------------------------------
# Error control, cost and failures
# --------------------------------------------------------------------------------------------


def test_error_norm_is_hairers():
    rng = np.random.default_rng(1)
    n, h, rtol, atol = 12, 0.3, 1e-6, 1e-9
    y, y_new = rng.normal(size=(2, n))
    scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
    k = np.zeros((16, n))
    assert dop853.dop853_error_norm(y, y_new, k, h, rtol, atol) == 0.0
    # Constant stages (y' = const): both estimators vanish (to rounding, relative to |k|).
    k[:13] = rng.normal(size=n)
    assert dop853.dop853_error_norm(y, y_new, k, h, 0.0, 1.0) < 1e-14
    for _ in range(5):
        k = rng.normal(size=(16, n))
        expected = hairer_error_norm(k[:13], h, scale)
        assert dop853.dop853_error_norm(y, y_new, k, h, rtol, atol) == pytest.approx(
            expected, rel=1e-13)
        # Rows 13-15 (dense-output stages) do not enter the estimate.
        k[13:] = 1e30
        assert dop853.dop853_error_norm(y, y_new, k, h, rtol, atol) == pytest.approx(
            expected, rel=1e-13)
        assert dop853.dop853_error_norm(y, y_new, k, -h, rtol, atol) == pytest.approx(
            expected, rel=1e-13)


def dop853_next_step(h, err, rejected_last):
    """The next step size after an accepted step, as dop853.attempt computes it."""
    return control.next_step_size(h, err, 1.0, rejected_last, dop853.EXPONENT, 0.0,
                                  dop853.SAFETY, dop853.FAC_MIN, dop853.FAC_MAX)


def dop853_retry_step(h, err):
    """The retry step size after a rejection, as dop853.attempt computes it."""
    return control.retry_step_size(h, err, dop853.EXPONENT, dop853.SAFETY, dop853.FAC_MIN)


def test_step_size_controller():
    # dop853.f defaults: WORK(2) = 0.9, WORK(3) = 0.333, WORK(4) = 6; exponent 1/8 (BETA = 0).
    assert (dop853.SAFETY, dop853.FAC_MIN, dop853.FAC_MAX) == (0.9, 0.333, 6.0)
    assert dop853.EXPONENT == pytest.approx(1.0 / 8.0)
    h = 0.7
    for err in (0.0, 1e-30, 1e-12, 1e-6, 0.01, 0.3, 0.9, 1.0):
        factor = 6.0 if err == 0.0 else min(6.0, max(0.333, 0.9 * err ** -0.125))
        assert dop853_next_step(h, err, False) == pytest.approx(h * factor, rel=1e-14)
        h_new = dop853_next_step(h, err, False)
        assert 0.9 * h * (1 - 1e-14) <= h_new <= 6.0 * h * (1 + 1e-14)
        # After a rejection, no growth.
        assert dop853_next_step(h, err, True) == pytest.approx(min(h * factor, h))
    assert dop853_next_step(h, 0.0, False) == pytest.approx(6.0 * h)
    for err in (1.0 + 1e-9, 1.5, 10.0, 1e3, 1e12, 1e300):
        h_new = dop853_retry_step(h, err)
        assert h_new == pytest.approx(h * max(0.333, 0.9 * err ** -0.125), rel=1e-14)
        assert 0.333 * h * (1 - 1e-14) <= h_new < h
    for err in (math.inf, math.nan):
        assert dop853_retry_step(h, err) == pytest.approx(0.333 * h)
