"""Core performance benchmarks of ``softparticles``, all measured in one run on this machine.

Sections (see ``benchmarks/README.md`` for how to read them):

1. Shape tensors P, R: nanoseconds per evaluation of the 3-D closed form, the 3-D quadrature and
   the 2-D closed form, timed inside a numba loop over pre-generated random axes.
2. Right-hand side: nanoseconds per evaluation of ``rhs_2d``/``rhs_3d`` on random realistic
   states, with a breakdown of the 3-D cost into its parts, against the plain-numpy reference
   right-hand side of ``tests/naive.py`` per Python call.
3. Trajectories: wall time, right-hand-side count and accuracy of ``softparticles.simulate``
   versus ``scipy.integrate.solve_ivp(method="RK45")`` on the numpy right-hand side, both
   against a tight DOP853 reference.
4. Compilation: a cold start (empty numba cache) and a cached start, each in a fresh process.

Usage::

    .venv/bin/python benchmarks/bench_core.py           # full run, a few minutes
    .venv/bin/python benchmarks/bench_core.py --quick   # smoke run, fewer repeats

The Markdown report is printed and written to ``benchmarks/output/core.md``. Nothing is
asserted: this script measures, the tests check.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from _common import ROOT, _sig, load_average, load_naive, machine_line, spread, table
from scipy.integrate import solve_ivp

from softparticles import checks
from softparticles.api import initial_state, simulate
from softparticles.codes import STEPPER_DOP853, model_code
from softparticles.flows import named_velocity_gradient
from softparticles.kernels.drivers.trajectory import (
    N_OBSERVABLES,
    integrate_trajectory,
    trajectory_kernel,
)
from softparticles.kernels.math.linalg import eigh3_fast, sym_from_frame3, sym_to_frame3
from softparticles.kernels.math.shape_tensors import (
    NEAR_EQUAL,
    shape_coefficients_2d,
    shape_coefficients_3d,
    shape_coefficients_quadrature_3d,
)
from softparticles.kernels.model.flow import velocity_gradient_in_frame
from softparticles.kernels.model.layout import new_workspace, pack_sym3, unpack_sym3
from softparticles.kernels.model.params import pack_params
from softparticles.kernels.model.rhs import rhs, rhs_2d, rhs_3d

OUTPUT = ROOT / "benchmarks" / "output" / "core.md"
SYM3 = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
SHEAR = named_velocity_gradient("shear")
SEED = 20240601


@dataclass(frozen=True)
class Settings:
    """Sizes and repeat counts of one run.

    Attributes
    ----------
    repeat : int
        Repetitions of every micro-benchmark (median and min-max are reported).
    target_seconds : float
        Each micro-benchmark repetition loops over its inputs until it lasts about this long.
    n_inputs : int
        Random inputs (axis triples or states) per cheap kernel.
    n_quadrature : int
        Random axis triples for the quadrature and the quadrature right-hand side.
    n_naive_rhs : int
        States for the per-call timing of the numpy right-hand side.
    repeat_simulate : int
        Repetitions of each ``simulate`` trajectory.
    repeat_scipy : int
        Repetitions of each ``solve_ivp`` trajectory.
    """

    repeat: int
    target_seconds: float
    n_inputs: int
    n_quadrature: int
    n_naive_rhs: int
    repeat_simulate: int
    repeat_scipy: int


FULL = Settings(repeat=7, target_seconds=0.2, n_inputs=20_000, n_quadrature=400,
                n_naive_rhs=300, repeat_simulate=15, repeat_scipy=5)
QUICK = Settings(repeat=3, target_seconds=0.03, n_inputs=5_000, n_quadrature=100,
                 n_naive_rhs=60, repeat_simulate=5, repeat_scipy=1)


# --------------------------------------------------------------------------------------------
# Timing helpers
# --------------------------------------------------------------------------------------------


def time_compiled_loop(loop, args, n_inputs, settings):
    """Nanoseconds per kernel evaluation of a compiled benchmark loop.

    ``loop(*args, n_sweeps)`` must evaluate the kernel once per input for ``n_sweeps`` passes
    over ``n_inputs`` inputs and return a checksum (which keeps the compiler from removing the
    work). The first call compiles; a one-sweep call then calibrates ``n_sweeps`` so that one
    repetition lasts about ``settings.target_seconds``.

    Parameters
    ----------
    loop : numba dispatcher
        The benchmark loop.
    args : tuple
        Its arguments before ``n_sweeps``.
    n_inputs : int
        Kernel evaluations per sweep.
    settings : Settings

    Returns
    -------
    list of float
        ns per evaluation, one value per repetition.
    """
    loop(*args, 1)  # compile
    t0 = time.perf_counter()
    loop(*args, 1)
    one = time.perf_counter() - t0
    n_sweeps = max(1, round(settings.target_seconds / max(one, 1e-9)))
    out = []
    for _ in range(settings.repeat):
        t0 = time.perf_counter()
        loop(*args, n_sweeps)
        out.append((time.perf_counter() - t0) / (n_sweeps * n_inputs) * 1e9)
    return out


def time_calls(func, repeat):
    """Wall times in seconds of ``repeat`` calls of ``func()``, and its last result."""
    times = []
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - t0)
    return times, result


# --------------------------------------------------------------------------------------------
# Compiled benchmark loops. Not cached on purpose: numba's cache does not notice changes in the
# kernels they call (which live in other files), so a cached loop could time stale code.
# --------------------------------------------------------------------------------------------


@numba.njit
def _loop_closed_form_3d(xs, n_sweeps):
    p = np.empty((3, 3))
    ps = np.empty(3)
    rs = np.empty(3)
    s1 = np.empty(3)
    s2 = np.empty(3)
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(xs.shape[0]):
            shape_coefficients_3d(xs[n], p, ps, rs, s1, s2)
            acc += p[0, 0] + ps[1] + rs[2]
    return acc


@numba.njit
def _loop_quadrature_3d(xs, n_sweeps):
    p = np.empty((3, 3))
    ps = np.empty(3)
    rs = np.empty(3)
    xi = np.empty(3)
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(xs.shape[0]):
            shape_coefficients_quadrature_3d(xs[n], p, ps, rs, xi)
            acc += p[0, 0] + ps[1] + rs[2]
    return acc


@numba.njit
def _loop_closed_form_2d(vs, n_sweeps):
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(vs.shape[0]):
            p11, p66, r66 = shape_coefficients_2d(vs[n])
            acc += p11 + p66 + r66
    return acc


MODEL_2D = model_code(2)
MODEL_3D = model_code(3)
MODEL_3D_QUADRATURE = model_code(3, shape_tensors=1)


@numba.njit
def _loop_rhs_3d(states, params, n_sweeps):
    ws = new_workspace()
    dydt = np.empty(12)
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(states.shape[0]):
            rhs(MODEL_3D, 0.0, states[n], dydt, params, ws)
            acc += dydt[0] + dydt[11]
    return acc


@numba.njit
def _loop_rhs_3d_quadrature(states, params, n_sweeps):
    ws = new_workspace()
    dydt = np.empty(12)
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(states.shape[0]):
            rhs(MODEL_3D_QUADRATURE, 0.0, states[n], dydt, params, ws)
            acc += dydt[0] + dydt[11]
    return acc


@numba.njit
def _loop_rhs_2d(states, params, n_sweeps):
    ws = new_workspace()
    dydt = np.empty(6)
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(states.shape[0]):
            rhs(MODEL_2D, 0.0, states[n], dydt, params, ws)
            acc += dydt[0] + dydt[5]
    return acc


@numba.njit
def _loop_unpack_eigh3(states, n_sweeps):
    m = np.empty((3, 3))
    w = np.empty(3)
    v = np.empty((3, 3))
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(states.shape[0]):
            unpack_sym3(states[n], 0, m)  # eigh3 overwrites its input
            eigh3_fast(m, w, v)
            acc += w[0] + v[0, 0]
    return acc


@numba.njit
def _loop_frames(states, frames, params, n_sweeps):
    tau = np.empty((3, 3))
    a = np.empty((3, 3))
    b = np.empty((3, 3))
    c = np.empty((3, 3))
    out = np.empty(12)
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(states.shape[0]):
            q = frames[n]
            # The four frame changes of rhs_3d: L0 and tau in, dPsi and dtau out (packed).
            unpack_sym3(states[n], 6, tau)
            velocity_gradient_in_frame(q, params, 1.0, a)
            sym_to_frame3(q, tau, b)
            sym_from_frame3(q, a, c)
            pack_sym3(c, out, 0)
            sym_from_frame3(q, b, c)
            pack_sym3(c, out, 6)
            acc += out[3] + out[11]
    return acc


@numba.njit
def _loop_exp_axes(mus, n_sweeps):
    s = np.empty(3)
    acc = 0.0
    for _ in range(n_sweeps):
        for n in range(mus.shape[0]):
            mean = (mus[n, 0] + mus[n, 1] + mus[n, 2]) / 3.0
            for i in range(3):
                s[i] = math.exp(mus[n, i] - mean)
            acc += s[0] + s[2]
    return acc


# --------------------------------------------------------------------------------------------
# Random inputs
# --------------------------------------------------------------------------------------------


def random_rotation(rng):
    """Draw a random proper rotation (Haar measure) as a 3x3 array."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0.0:
        q[:, 0] = -q[:, 0]
    return q


def normalised_squares(axes):
    """Squared semi-axes scaled to unit geometric mean, as ``rhs_3d`` passes them to P, R."""
    x = np.asarray(axes, dtype=float) ** 2
    return x / np.exp(np.mean(np.log(x), axis=-1, keepdims=True))


def random_axes(rng, n, max_ratio):
    """Semi-axes ``(1, 1/r1, 1/r2)``, r log-uniform in ``[1, max_ratio]``, randomly ordered."""
    axes = np.ones((n, 3))
    axes[:, 1:] = np.exp(-rng.uniform(0.0, math.log(max_ratio), size=(n, 2)))
    return rng.permuted(axes, axis=1)


def near_equal_axes(rng, n, gap, all_three):
    """Semi-axes with a relative gap ``gap`` between two (or all three) of them.

    With ``all_three`` the shape is a near-sphere (``exp(gap * (0, 1, 2))``, permuted); otherwise
    ``(1, 1 + gap, 1/r)`` with r log-uniform in ``[2, 100]``, so exactly one pair is nearly equal.
    """
    if all_three:
        axes = np.tile(np.exp(gap * np.arange(3.0)), (n, 1))
    else:
        axes = np.empty((n, 3))
        axes[:, 0] = 1.0
        axes[:, 1] = 1.0 + gap
        axes[:, 2] = np.exp(-rng.uniform(math.log(2.0), math.log(100.0), size=n))
    return rng.permuted(axes, axis=1)


@dataclass
class States3D:
    """Random 3-D kernel states and what they are built from.

    Attributes
    ----------
    y : float64[n, 12]
        ``(Psi, tau)`` unique components, ``Psi = log A``.
    frames : float64[n, 3, 3]
        Principal axes of A (columns).
    mu : float64[n, 3]
        Log squared semi-axes.
    axes : float64[n, 3]
        Semi-axes (unit volume).
    """

    y: np.ndarray
    frames: np.ndarray
    mu: np.ndarray
    axes: np.ndarray


def random_states_3d(rng, n, max_ratio=10.0):
    """Randomly rotated ellipsoids (axis ratios up to ``max_ratio``) with random stress.

    ``tau`` has independent standard normal upper-triangle entries (order one).
    """
    axes = random_axes(rng, n, max_ratio)
    axes /= np.cbrt(np.prod(axes, axis=1, keepdims=True))
    mu = 2.0 * np.log(axes)
    frames = np.array([random_rotation(rng) for _ in range(n)])
    y = np.empty((n, 12))
    for k in range(n):
        psi = frames[k] @ np.diag(mu[k]) @ frames[k].T
        tau = rng.normal(size=(3, 3))
        tau = np.triu(tau) + np.triu(tau, 1).T
        y[k, :6] = [psi[i, j] for i, j in SYM3]
        y[k, 6:] = [tau[i, j] for i, j in SYM3]
    return States3D(y=y, frames=frames, mu=mu, axes=axes)


def random_states_2d(rng, n, max_ratio=10.0):
    """Randomly rotated ellipses (ratio log-uniform up to ``max_ratio``), random stress."""
    half_log = 0.5 * rng.uniform(0.0, math.log(max_ratio), size=n)
    mu = np.stack([2.0 * half_log, -2.0 * half_log], axis=1)  # unit area
    angle = rng.uniform(0.0, math.pi, size=n)
    c, s = np.cos(angle), np.sin(angle)
    y = np.empty((n, 6))
    y[:, 0] = c * c * mu[:, 0] + s * s * mu[:, 1]
    y[:, 1] = s * s * mu[:, 0] + c * c * mu[:, 1]
    y[:, 2] = c * s * (mu[:, 0] - mu[:, 1])
    y[:, 3:] = rng.normal(size=(n, 3))
    return y


# --------------------------------------------------------------------------------------------
# Benchmarks
# --------------------------------------------------------------------------------------------


def bench_first_call():
    """Time the first ``simulate`` call of this process (cache load, or compile if stale)."""
    t0 = time.perf_counter()
    simulate(0.4, t_end=1.0)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate(0.4, t_end=1.0)
    second = time.perf_counter() - t0
    stats = trajectory_kernel(MODEL_3D, STEPPER_DOP853).stats  # the kernel simulate calls
    return {
        "first": first,
        "second": second,
        "hits": sum(stats.cache_hits.values()),
        "misses": sum(stats.cache_misses.values()),
    }


def bench_shape_tensors(rng, settings):
    """Section 1: ns per P/R evaluation (rows of name, description, timings)."""
    n = settings.n_inputs
    x_random = normalised_squares(random_axes(rng, n, 100.0))
    x_one_pair = normalised_squares(near_equal_axes(rng, n, 1e-5, all_three=False))
    x_sphere = normalised_squares(near_equal_axes(rng, n, 1e-5, all_three=True))
    x_quad = np.ascontiguousarray(x_random[: settings.n_quadrature])
    v_2d = 0.5 * rng.uniform(-math.log(100.0), math.log(100.0), size=n)
    rows = [
        ("3-D closed form (Carlson R_D)", "ratios 1-100, log-uniform",
         time_compiled_loop(_loop_closed_form_3d, (x_random,), n, settings)),
        ("3-D closed form, one pair nearly equal", "gap 1e-5: one dR_D/dx call",
         time_compiled_loop(_loop_closed_form_3d, (x_one_pair,), n, settings)),
        ("3-D closed form, near-sphere", "all gaps ~1e-5: three dR_D/dx calls",
         time_compiled_loop(_loop_closed_form_3d, (x_sphere,), n, settings)),
        ("3-D quadrature of (3.17), 96 x 96 nodes", "ratios 1-100, log-uniform",
         time_compiled_loop(_loop_quadrature_3d, (x_quad,), x_quad.shape[0], settings)),
        ("2-D closed form (A7)", "ratios 1-100, log-uniform",
         time_compiled_loop(_loop_closed_form_2d, (v_2d,), n, settings)),
    ]
    return rows


def bench_rhs(rng, settings, naive):
    """Section 2: ns per right-hand side, 3-D breakdown, and the numpy RHS per Python call."""
    n = settings.n_inputs
    params = pack_params(0.4, SHEAR)
    states = random_states_3d(rng, n)
    states_2d = random_states_2d(rng, n)
    quad_states = np.ascontiguousarray(states.y[: settings.n_quadrature])
    rows = [
        ("rhs_3d, closed-form P/R", time_compiled_loop(
            _loop_rhs_3d, (states.y, params), n, settings)),
        ("rhs_2d", time_compiled_loop(_loop_rhs_2d, (states_2d, params), n, settings)),
        ("rhs_3d, quadrature P/R", time_compiled_loop(
            _loop_rhs_3d_quadrature, (quad_states, params), quad_states.shape[0], settings)),
    ]

    # Breakdown of rhs_3d: its parts timed alone on the same states.
    x_states = normalised_squares(states.axes)
    total = rows[0][1]
    parts = [
        ("unpack Psi + eigh3_fast (closed form, Jacobi fallback)",
         time_compiled_loop(_loop_unpack_eigh3, (states.y,), n, settings)),
        ("exp of the 3 eigenvalues",
         time_compiled_loop(_loop_exp_axes, (states.mu,), n, settings)),
        ("shape_coefficients_3d at the states' axes",
         time_compiled_loop(_loop_closed_form_3d, (x_states,), n, settings)),
        ("4 frame changes (to_frame3, sym_to_frame3, sym_from_frame3 + pack_sym3 x2)",
         time_compiled_loop(_loop_frames, (states.y, states.frames, params), n, settings)),
    ]
    near = np.zeros(n, dtype=bool)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        xi, xj = x_states[:, i], x_states[:, j]
        near |= np.abs(xi - xj) <= NEAR_EQUAL * 0.5 * (xi + xj)

    # The plain numpy right-hand side of tests/naive.py, one Python call per state. Its fast
    # (Carlson) path needs distinct axes; states with a pair within 1e-3 take scipy quad.
    far = [k for k in range(n) if not _nearly_equal(states.axes[k], naive.NEAR_EQUAL_AXES_RTOL)]
    picks = far[: settings.n_naive_rhs]
    f_list = [states.frames[k] @ np.diag(states.axes[k]) @ states.frames[k].T for k in picks]
    b0 = np.eye(3)

    def run_naive():
        for f in f_list:
            naive.rhs_deformation_gradient(0.0, f.ravel(), SHEAR, 0.4, b0, b0, 3)

    naive_times, _ = time_calls(run_naive, settings.repeat)
    naive_ns = [t / len(f_list) * 1e9 for t in naive_times]
    return rows, total, parts, float(np.mean(near)), naive_ns


def _nearly_equal(axes, rtol):
    a2 = np.asarray(axes) ** 2
    return any(abs(a2[i] - a2[j]) < rtol * max(a2[i], a2[j])
               for i in range(3) for j in range(i + 1, 3))


@dataclass(frozen=True)
class Case:
    """One trajectory benchmark (simple shear, 3-D)."""

    name: str
    G: float
    axes: tuple
    angles: tuple | None
    t_end: float


CASES = (
    Case("sphere, G = 0.4, t_end = 20", 0.4, (1.0, 1.0, 1.0), None, 20.0),
    Case("triaxial (2, 1, 0.5), G = 0.1, t_end = 50", 0.1, (2.0, 1.0, 0.5), (0.3, 0.2, 0.1),
         50.0),
)
TOLERANCES = ((1e-8, 1e-10), (1e-6, 1e-8))
REFERENCE_TOL = (1e-12, 1e-12)
N_OUT = 501


def shape_tensor_from_frame(df):
    """Lab-frame A (n, 3, 3) from ``simulate``'s columns A_11 ... A_23."""
    a = np.empty((len(df), 3, 3))
    for i, j in SYM3:
        a[:, i, j] = a[:, j, i] = df[f"A_{i + 1}{j + 1}"].to_numpy()
    return a


def kernel_runner(case, rtol, atol, t_out):
    """Return a callable that runs only the compiled integrator, as ``simulate`` calls it.

    This mirrors the call in :func:`softparticles.api.simulate` with its defaults (closed-form
    P/R, ``h_max = inf``, ``max_steps = 2_000_000``) so that simulate's wall time can be split
    into the compiled kernel and the Python wrapper (argument checks and the DataFrame). Keep it
    in step with ``simulate`` if the kernel's signature changes.
    """
    frame = np.ascontiguousarray(checks.orientation(case.angles, 3))
    y0, mu0 = initial_state(3, np.asarray(case.axes, dtype=float), frame)
    params = pack_params(case.G, SHEAR)
    m = t_out.size

    def run():
        stats = np.zeros(4, dtype=np.int64)
        integrate_trajectory(
            MODEL_3D, STEPPER_DOP853, params, y0, frame, mu0, t_out, rtol, atol, math.inf,
            2_000_000, 0.0, np.empty((m, 12)), np.empty((m, 3, 3)), np.empty((m, 3)),
            np.empty((m, 3, 3)), np.empty(m), np.empty((m, N_OBSERVABLES)), stats,
        )
        return stats

    return run


def bench_trajectories(settings, naive):
    """Section 3: simulate vs solve_ivp(RK45) on the numpy RHS, both against DOP853 at 1e-12."""
    results = []
    for case in CASES:
        r0 = checks.orientation(case.angles, 3)
        axes = np.asarray(case.axes)
        a0 = r0 @ np.diag(axes**2) @ r0.T
        b0 = np.eye(3)
        t_eval = np.linspace(0.0, case.t_end, N_OUT)
        t0 = time.perf_counter()
        ref = naive.solve_reference(case.G, SHEAR, axes, r0, t_eval, dim=3,
                                    rtol=REFERENCE_TOL[0], atol=REFERENCE_TOL[1])
        t_ref = time.perf_counter() - t0
        a_ref = ref["A"]
        # Independent check of the reference: simulate (log-A state, own DOPRI5) at 1e-12.
        tight = simulate(case.G, "shear", axes=case.axes, orientation=case.angles,
                         t_end=case.t_end, n_out=N_OUT, rtol=1e-12, atol=1e-14)
        ref_check = float(np.max(np.abs(shape_tensor_from_frame(tight) - a_ref)))
        for rtol, atol in TOLERANCES:
            def run_simulate(case=case, rtol=rtol, atol=atol):
                return simulate(case.G, "shear", axes=case.axes, orientation=case.angles,
                                t_end=case.t_end, n_out=N_OUT, rtol=rtol, atol=atol)

            def run_scipy(case=case, rtol=rtol, atol=atol, a0=a0, b0=b0, t_eval=t_eval):
                sol = solve_ivp(naive.rhs_deformation_gradient, (0.0, case.t_end),
                                np.eye(3).ravel(), method="RK45", t_eval=t_eval,
                                args=(SHEAR, case.G, a0, b0, 3), rtol=rtol, atol=atol)
                f = sol.y.T.reshape(-1, 3, 3)
                return f @ a0 @ np.transpose(f, (0, 2, 1)), sol

            # Alternate simulate and the bare kernel so that machine noise hits both alike.
            run_kernel = kernel_runner(case, rtol, atol, t_eval)
            sim_times, kernel_times = [], []
            for _ in range(settings.repeat_simulate):
                (t_sim,), df = time_calls(run_simulate, 1)
                (t_kernel,), stats = time_calls(run_kernel, 1)
                sim_times.append(t_sim)
                kernel_times.append(t_kernel)
            sp_times, (a_sp, sol) = time_calls(run_scipy, settings.repeat_scipy)
            results.append({
                "case": case.name,
                "tol": f"{rtol:.0e} / {atol:.0e}",
                "sim_times": sim_times,
                "kernel_times": kernel_times,
                "kernel_nrhs": int(stats[2]),
                "sp_times": sp_times,
                "sim_nrhs": df.attrs["n_rhs"],
                "sim_steps": df.attrs["n_steps"] + df.attrs["n_rejected"],
                "sp_nfev": int(sol.nfev),
                "sim_err": float(np.max(np.abs(shape_tensor_from_frame(df) - a_ref))),
                "sp_err": float(np.max(np.abs(a_sp - a_ref))),
                "ref_check": ref_check,
                "t_ref": t_ref,
                "status": df.attrs["status"] + ("" if sol.success else f", scipy: {sol.message}"),
            })
    return results


CHILD = """
import json, time
t0 = time.perf_counter()
from softparticles import simulate
t1 = time.perf_counter()
simulate(0.4, t_end=1.0)
t2 = time.perf_counter()
simulate(0.4, t_end=1.0)
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first": t2 - t1, "second": t3 - t2}))
"""


def bench_compile(child=CHILD, labels=("cold (empty NUMBA_CACHE_DIR)",
                                       "cached (same NUMBA_CACHE_DIR)")):
    """Section 4: a fresh process on an empty numba cache, then again on the filled cache.

    Parameters
    ----------
    child : str
        Python source run by ``python -c`` in each process; its last stdout line must be a
        JSON object of timings.
    labels : tuple of str
        One label per process, run in order on the same (initially empty) cache directory.

    Returns
    -------
    list of (str, float, dict)
        Label, wall time of the process (interpreter start-up included), and its JSON.
    """
    out = []
    with tempfile.TemporaryDirectory(prefix="softparticles-numba-cache-") as cache_dir:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
        for label in labels:
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-c", child], env=env, capture_output=True,
                                  text=True, check=True)
            wall = time.perf_counter() - t0
            inner = json.loads(proc.stdout.strip().splitlines()[-1])
            out.append((label, wall, inner))
    return out


# --------------------------------------------------------------------------------------------
# Cache and source checks
# --------------------------------------------------------------------------------------------

# Cached package kernels this run loads, directly or through the benchmark loops.
CACHED_KERNELS = (trajectory_kernel(MODEL_3D, STEPPER_DOP853), rhs_3d, rhs_2d,
                  shape_coefficients_3d,
                  shape_coefficients_quadrature_3d, shape_coefficients_2d, eigh3_fast)


def source_stamps():
    """Modification times of the loaded ``softparticles`` modules' files, keyed by path."""
    stamps = {}
    for name, module in list(sys.modules.items()):
        if name.split(".")[0] == "softparticles" and getattr(module, "__file__", None):
            path = Path(module.__file__).resolve()
            stamps[str(path)] = path.stat().st_mtime
    return stamps


def kernel_sources(dispatcher):
    """Source files whose compiled code a cached kernel may contain.

    Its own module, and transitively the modules of every jitted function visible in the
    globals of those modules, plus ``_jit.py`` (the compilation options).
    """
    seen = {}
    stack = [sys.modules[dispatcher.py_func.__module__]]
    while stack:
        module = stack.pop()
        if module.__name__ in seen:
            continue
        seen[module.__name__] = str(Path(module.__file__).resolve())
        for value in vars(module).values():
            if isinstance(value, numba.core.dispatcher.Dispatcher):
                stack.append(sys.modules[value.py_func.__module__])
    jit_options = Path(sys.modules["softparticles._jit"].__file__).resolve()
    return sorted({*seen.values(), str(jit_options)})


def consistency_warnings(start_time):
    """Warnings about results that may not reflect the current sources.

    Two cases: the file of a loaded ``softparticles`` module changed after ``start_time`` (the
    wall-clock start of the run: another process edited the package meanwhile), or a source
    file is newer than the cache index of a kernel this run loaded. Numba rechecks only the
    kernel's own file, so a kernel cached before an edit of a file it calls may still run the
    old code (numba issue #1833).
    """
    stamps = source_stamps()
    out = []
    changed = sorted(_short(k) for k, t in stamps.items() if t > start_time)
    if changed:
        out.append("sources changed during this run (" + ", ".join(changed) + "): the numbers "
                   "may mix code versions; re-run.")
    for disp in CACHED_KERNELS:
        f = disp.py_func
        stem = f"{f.__module__.rsplit('.', 1)[-1]}.{f.__qualname__}-{f.__code__.co_firstlineno}"
        for index in Path(disp.stats.cache_path).glob(stem + ".*nbi"):
            newer = [_short(k) for k in kernel_sources(disp)
                     if k in stamps and stamps[k] > index.stat().st_mtime]
            if newer:
                out.append(f"the cache of {stem} is older than {', '.join(newer)}: it may hold "
                           "code compiled from older sources; run `softparticles cache-clear` "
                           "and re-run.")
    return out


def _short(path):
    """``path`` relative to the repository when inside it."""
    try:
        return Path(path).relative_to(ROOT).as_posix()
    except ValueError:
        return str(path)


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def render_kernels(shape_rows, rhs_out, settings, heading="##", number=("1.", "2.")):
    """Markdown of sections 1 (shape tensors) and 2 (right-hand side with its breakdown)."""
    rhs_rows, rhs_total, parts, near_fraction, naive_ns = rhs_out
    med = float(np.median(rhs_total))
    lines = [
        f"{heading} {number[0]} Shape tensors P, R (ns per evaluation)",
        "",
        table(("kernel", "inputs", "ns / eval"),
              [(name, desc, spread(t)) for name, desc, t in shape_rows]),
        "",
        f"{heading} {number[1]} Right-hand side (ns per evaluation)",
        "",
        "Random states: Psi = log A of randomly rotated unit-volume ellipsoids (ratios "
        "log-uniform up to 10), tau symmetric N(0, 1), L0 = simple shear, 2/G = 5.",
        "",
        table(("kernel", "ns / eval", "vs rhs_3d"),
              [(name, spread(t), _sig(float(np.median(t)) / med) + "x")
               for name, t in rhs_rows]
              + [("naive.rhs_deformation_gradient (numpy, per Python call)",
                  spread(naive_ns, 1e-3) + " us", _sig(float(np.median(naive_ns)) / med) + "x")]),
        "",
        f"{heading}# Where rhs_3d spends its time (parts timed alone on the same states)",
        "",
    ]
    part_rows = []
    accounted = 0.0
    for name, t in parts:
        m = float(np.median(t))
        accounted += m
        part_rows.append((name, spread(t), f"{100.0 * m / med:.0f} %"))
    part_rows.append(("rest (3x3 solve, D', W', dPsi, dtau, packing; by difference)",
                      _sig(med - accounted), f"{100.0 * (med - accounted) / med:.0f} %"))
    part_rows.append(("**rhs_3d total**", spread(rhs_total), "100 %"))
    lines += [
        table(("part", "ns / eval", "share"), part_rows),
        "",
        f"{100.0 * near_fraction:.1f} % of these states have a pair of squared axes within "
        f"NEAR_EQUAL = {NEAR_EQUAL:g} (the dR_D/dx path).",
        "",
    ]
    return "\n".join(lines)


def render_trajectories(traj, settings, heading="##", number="3."):
    """Markdown of section 3: simulate vs scipy solve_ivp(RK45) on the numpy RHS."""
    lines = [
        f"{heading} {number} Trajectories: simulate vs scipy solve_ivp(RK45) on the numpy RHS",
        "",
        f"3-D simple shear, {N_OUT} output times. Wall time: median [min, max] of "
        f"{settings.repeat_simulate} (simulate, warm) / {settings.repeat_scipy} (scipy) runs. "
        "Error: max |A - A_ref| over all output times and components, A_ref from "
        "naive.solve_reference (DOP853, rtol = atol = 1e-12). simulate n_rhs is "
        "df.attrs['n_rhs'], which counts the integration only: each output row costs one more, "
        f"uncounted RHS (for D^p), so 'kernel ns / RHS' divides by n_rhs + {N_OUT}. scipy's nfev "
        "counts the integration only too (its output is interpolated).",
        "",
    ]
    rows = []
    for r in traj:
        sim_med = float(np.median(r["sim_times"]))
        kernel_med = float(np.median(r["kernel_times"]))
        sp_med = float(np.median(r["sp_times"]))
        rows.append((
            r["case"], r["tol"], spread(r["sim_times"], 1e3) + " ms",
            spread(r["kernel_times"], 1e3) + " ms", spread(r["sp_times"], 1e3) + " ms",
            f"{sp_med / sim_med:.0f}x", f"{r['sim_nrhs']} ({r['sim_steps']} steps)",
            r["sp_nfev"], _sig(kernel_med / (r["kernel_nrhs"] + N_OUT) * 1e9),
            _sig(sp_med / r["sp_nfev"] * 1e6), f"{r['sim_err']:.1e}", f"{r['sp_err']:.1e}",
        ))
    lines += [
        table(("case", "rtol / atol", "simulate", "of which kernel", "solve_ivp", "speed-up",
               "simulate n_rhs", "solve_ivp nfev", "kernel ns / RHS", "solve_ivp us / RHS",
               "simulate err", "solve_ivp err"), rows),
        "",
        "\"of which kernel\": integrate_trajectory called directly with the arrays simulate "
        "builds; the rest of simulate's time is argument checking and the DataFrame.",
        "",
    ]
    seen = set()
    for r in traj:
        if r["case"] not in seen:
            seen.add(r["case"])
            lines.append(f"- {r['case']}: the reference took {r['t_ref']:.1f} s and agrees "
                         f"with simulate at rtol 1e-12 (an independent formulation and "
                         f"integrator) to {r['ref_check']:.1e}, so its own error is of that "
                         "order, far below the errors above.")
    lines.append("")
    return "\n".join(lines)


def render_compile(first, compile_out, heading="##", number="4."):
    """Markdown of section 4: first call in this process, cold and cached fresh processes."""
    lines = [
        f"{heading} {number} Compilation and start-up",
        "",
        f"- This process: first simulate call {first['first']:.2f} s "
        f"(integrate_trajectory cache hits {first['hits']}, misses {first['misses']}; a miss "
        f"means it compiled), second call {1e3 * first['second']:.1f} ms.",
        "",
        table(("fresh process", "wall (incl. interpreter)", "import softparticles.simulate",
               "first simulate call", "second call"),
              [(label, f"{wall:.2f} s", f"{inner['import']:.2f} s", f"{inner['first']:.2f} s",
                f"{1e3 * inner['second']:.1f} ms") for label, wall, inner in compile_out]),
        "",
    ]
    return "\n".join(lines)


def report(mode, first, shape_rows, rhs_out, traj, compile_out, elapsed, settings, load_start,
           warnings):
    """Assemble the Markdown report."""
    lines = [
        f"# softparticles core benchmarks ({mode})",
        "",
        machine_line(load_start),
        "",
    ]
    lines += [f"**Warning**: {w}" for w in warnings] + ([""] if warnings else [])
    lines += [
        f"Timings: median [min, max] over {settings.repeat} repetitions unless stated; "
        "kernels timed inside a numba loop over pre-generated random inputs.",
        "",
        render_kernels(shape_rows, rhs_out, settings),
        render_trajectories(traj, settings),
        render_compile(first, compile_out),
        f"Whole benchmark run: {elapsed:.0f} s.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None):
    """Run all benchmarks, print the Markdown report and write it to benchmarks/output."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke run (~30 s): fewer inputs and repeats")
    args = parser.parse_args(argv)
    settings = QUICK if args.quick else FULL
    load_start = load_average()
    start_time = time.time()
    start = time.perf_counter()
    naive = load_naive()
    rng = np.random.default_rng(SEED)

    def log(msg):
        print(f"[{time.perf_counter() - start:6.1f} s] {msg}", file=sys.stderr, flush=True)

    log("first simulate call")
    first = bench_first_call()
    log("shape tensors")
    shape_rows = bench_shape_tensors(rng, settings)
    log("right-hand sides")
    rhs_out = bench_rhs(rng, settings, naive)
    log("trajectories")
    traj = bench_trajectories(settings, naive)
    log("compilation (two fresh processes)")
    compile_out = bench_compile()
    elapsed = time.perf_counter() - start
    warnings = consistency_warnings(start_time)
    for w in warnings:
        log(f"WARNING: {w}")
    text = report("quick" if args.quick else "full", first, shape_rows, rhs_out, traj,
                  compile_out, elapsed, settings, load_start, warnings)
    print(text)
    OUTPUT.parent.mkdir(parents=True, exist_ok=True)
    OUTPUT.write_text(text)
    log(f"wrote {OUTPUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
