"""The baselines of the benchmark suite, run on the same cases as the package.

1. scipy ``solve_ivp(method="RK45")`` in a Python loop with the plain numpy right-hand side of
   ``tests/naive.py`` (state: the deformation gradient F): what a Python user writes first.
2. scipy ``solve_ivp`` (RK45 and LSODA) with the package's own njit right-hand side
   (``softparticles.kernels.model.rhs.compiled_rhs``) behind a thin Python wrapper (one
   preallocated workspace).
3. numbalsoda's ``dop853`` and ``lsoda`` with a numba ``cfunc`` right-hand side that calls the
   same ``rhs`` kernel, so the right-hand-side cost is identical and the comparison is about
   the integrator and the engine around it; run inside a ``numba.prange`` over the cases.
   In 3-D also on the straightforward numba right-hand side of ``prototype.py`` (state A, tau),
   the "prototype" against which issue 7 states numbalsoda's speed: what a user who picks
   numbalsoda instead of this package would run.

Also here: case geometry from an engine case table, the tight reference solution (scipy
DOP853 on the njit right-hand side) and the conversion of every method's final state to the
same observables (lab-frame shape tensor A and extra stress tau) so errors can be compared.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time

import numba
import numpy as np
import prototype
from numba import types
from scipy.integrate import solve_ivp

from softparticles.api import initial_state
from softparticles.codes import model_code
from softparticles.kernels.model.layout import new_workspace
from softparticles.kernels.model.params import N_PARAMS, P_L0, P_TWO_OVER_G, pack_params
from softparticles.kernels.model.rhs import compiled_rhs, rhs

try:  # optional: builds from source, needs gfortran (see benchmarks/README.md)
    import numbalsoda
except ImportError as exc:  # pragma: no cover - depends on the machine
    numbalsoda = None
    NUMBALSODA_ERROR = f"numbalsoda is not importable ({exc})"
else:
    NUMBALSODA_ERROR = None

SYM3 = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
SYM2 = ((0, 0), (1, 1), (0, 1))
MAX_STEPS = 500_000


# --------------------------------------------------------------------------------------------
# Cases, states and observables
# --------------------------------------------------------------------------------------------


def rotation(theta, phi, psi):
    """``Rz(theta) Ry(-phi) Rx(psi)``: columns are the directions of axes a, b, c.

    The same frame as the batch kernel's ``initial_case_state`` and ``simulate``'s angles.
    """
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(phi), math.sin(phi)
    cs, ss = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cp, -ct * sp * ss - st * cs, -ct * sp * cs + st * ss],
        [st * cp, -st * sp * ss + ct * cs, -st * sp * cs - ct * ss],
        [sp, cp * ss, cp * cs],
    ])


def case_geometry(row, dim):
    """G, velocity gradient, semi-axes and frame of one engine case-table row.

    The engine's convention: unit volume (area in 2-D), ``b = aspect_b a``, ``c = aspect_c a``.

    Returns
    -------
    dict
        ``G``, ``l0`` (3x3), ``axes`` (dim,), ``frame`` (3x3) and ``angles`` (radians: theta
        in 2-D, (theta, phi, psi) in 3-D, as ``simulate`` takes them).
    """
    wb = float(row["aspect_b"])
    if dim == 2:
        a = wb ** -0.5
        axes = np.array([a, wb * a])
    else:
        wc = float(row["aspect_c"])
        a = (wb * wc) ** (-1.0 / 3.0)
        axes = np.array([a, wb * a, wc * a])
    angles = [math.radians(float(row[k])) for k in ("theta0_deg", "phi0_deg", "psi0_deg")]
    l0 = np.array([[float(row[f"L0_{i}{j}"]) for j in (1, 2, 3)] for i in (1, 2, 3)])
    return {"G": float(row["G"]), "l0": l0, "axes": axes, "frame": rotation(*angles),
            "angles": tuple(angles[:1]) if dim == 2 else tuple(angles)}


def initial_y(dim, geom):
    """Initial ``(Psi, tau)`` state of the package's kernels for a case."""
    y0, _ = initial_state(dim, geom["axes"], geom["frame"])
    return y0


def _unpack_state(dim, y):
    """The two symmetric tensors of a state vector (``(Psi, tau)`` or ``(A, tau)``)."""
    pairs = SYM2 if dim == 2 else SYM3
    half = len(pairs)
    first = np.zeros((dim, dim))
    tau = np.zeros((dim, dim))
    for k, (i, j) in enumerate(pairs):
        first[i, j] = first[j, i] = y[k]
        tau[i, j] = tau[j, i] = y[half + k]
    return first, tau


def _pack_state(a, tau):
    """A 3-D ``(A, tau)`` state vector of ``prototype.py`` from its two tensors."""
    return np.array([a[i, j] for i, j in SYM3] + [tau[i, j] for i, j in SYM3])


def observables_from_y(dim, y):
    """Lab-frame A (from Psi = log A) and tau of a kernel state, as ``(dim, dim)`` arrays."""
    psi, tau = _unpack_state(dim, y)
    w, v = np.linalg.eigh(psi)
    return v @ np.diag(np.exp(w)) @ v.T, tau


def observables_from_prototype(y):
    """Lab-frame A and tau of a ``prototype.py`` state (3-D), as 3x3 arrays."""
    return _unpack_state(3, y)


def prototype_initial_y(geom):
    """Initial ``(A, tau)`` state of ``prototype.py`` for a case: tau = 0."""
    frame = geom["frame"]
    return _pack_state(frame @ np.diag(geom["axes"] ** 2) @ frame.T, np.zeros((3, 3)))


def prototype_state_from_y(y):
    """The ``(A, tau)`` state of ``prototype.py`` for a 3-D kernel state ``(Psi, tau)``."""
    return _pack_state(*observables_from_y(3, y))


def observables_from_f(dim, f, geom):
    """A and tau from the deformation gradient F of ``tests/naive.py`` (stress-free start)."""
    f = np.asarray(f).reshape(dim, dim)
    r0 = geom["frame"][:dim, :dim]
    a0 = r0 @ np.diag(geom["axes"] ** 2) @ r0.T
    return f @ a0 @ f.T, (f @ f.T - np.eye(dim)) / geom["G"]


def observables_from_summary(dim, row):
    """A and tau at ``t_stop`` rebuilt from an engine summary row.

    The row gives b/a, c/a, the angles of the labelled frame and tau in the particle axes;
    the volume (area) is one, as ``tr log A`` is conserved exactly.
    """
    w1 = float(row["omega1_final"])
    if dim == 2:
        a = w1 ** -0.5
        axes = np.array([a, w1 * a])
        e = rotation(float(row["theta_final"]), 0.0, 0.0)[:2, :2]
        body = np.array([[row["tau_aa_final"], row["tau_ab_final"]],
                         [row["tau_ab_final"], row["tau_bb_final"]]], dtype=float)
    else:
        w2 = float(row["omega2_final"])
        a = (w1 * w2) ** (-1.0 / 3.0)
        axes = np.array([a, w1 * a, w2 * a])
        e = rotation(float(row["theta_final"]), float(row["phi_final"]),
                     float(row["psi_final"]))
        t = {k: float(row[f"tau_{k}_final"]) for k in ("aa", "bb", "cc", "ab", "ac", "bc")}
        body = np.array([[t["aa"], t["ab"], t["ac"]], [t["ab"], t["bb"], t["bc"]],
                         [t["ac"], t["bc"], t["cc"]]])
    return e @ np.diag(axes**2) @ e.T, e @ body @ e.T


def observables_from_simulate(dim, df):
    """A and tau at the last row of a ``simulate`` DataFrame (lab-frame columns)."""
    last = df.iloc[-1]
    pairs = SYM2 if dim == 2 else SYM3
    a = np.zeros((dim, dim))
    tau = np.zeros((dim, dim))
    for i, j in pairs:
        a[i, j] = a[j, i] = last[f"A_{i + 1}{j + 1}"]
        tau[i, j] = tau[j, i] = last[f"tau_{i + 1}{j + 1}"]
    return a, tau


def relative_error(obs, ref):
    """Error of one case's final state: ``max(|dA| / |A_ref|, |dtau| / max(|tau_ref|, 1))``.

    Frobenius norms; the floor 1 on the stress scale keeps a nearly stress-free state from
    turning round-off into a large relative error.
    """
    (a, tau), (a_ref, tau_ref) = obs, ref
    e_a = np.linalg.norm(a - a_ref) / np.linalg.norm(a_ref)
    e_tau = np.linalg.norm(tau - tau_ref) / max(np.linalg.norm(tau_ref), 1.0)
    return float(max(e_a, e_tau))


# --------------------------------------------------------------------------------------------
# Baselines 1 and 2: scipy solve_ivp
# --------------------------------------------------------------------------------------------


class NjitRhs:
    """``fun(t, y)`` for ``solve_ivp`` calling the package's njit ``rhs`` (counts calls).

    One workspace is allocated once and reused; each call returns a fresh array because the
    integrators keep references to returned derivatives.
    """

    def __init__(self, dim, geom):
        self.kernel = compiled_rhs(model_code(dim))
        self.params = pack_params(geom["G"], geom["l0"])
        self.ws = new_workspace()
        self.n = 6 if dim == 2 else 12
        self.calls = 0

    def __call__(self, t, y):
        """dy/dt at ``(t, y)``."""
        self.calls += 1
        out = np.empty(self.n)
        self.kernel(float(t), y, out, self.params, self.ws)
        return out


def solve_scipy_njit(dim, geom, t_end, rtol, atol, method="RK45"):
    """Integrate one case with ``solve_ivp(method)`` on the njit right-hand side.

    Returns
    -------
    obs : tuple of ndarray
        Final (A, tau).
    nfev : int
        Right-hand-side calls (including LSODA's finite-difference Jacobians).
    ok : bool
    """
    fun = NjitRhs(dim, geom)
    sol = solve_ivp(fun, (0.0, t_end), initial_y(dim, geom), method=method, rtol=rtol,
                    atol=atol)
    return observables_from_y(dim, sol.y[:, -1]), fun.calls, bool(sol.success)


def solve_scipy_naive(naive, dim, geom, t_end, rtol, atol):
    """Integrate one case with ``solve_ivp(RK45)`` on ``naive.rhs_deformation_gradient``.

    The numpy right-hand side integrates F from the identity; A0 carries the initial shape.
    """
    r0 = geom["frame"][:dim, :dim]
    a0 = r0 @ np.diag(geom["axes"] ** 2) @ r0.T
    b0 = np.eye(dim)
    sol = solve_ivp(naive.rhs_deformation_gradient, (0.0, t_end), np.eye(dim).ravel(),
                    method="RK45", args=(geom["l0"], geom["G"], a0, b0, dim), rtol=rtol,
                    atol=atol)
    return observables_from_f(dim, sol.y[:, -1], geom), int(sol.nfev), bool(sol.success)


def reference(dim, geom, t_end, rtol=1e-13):
    """Tight reference: scipy DOP853 on the njit right-hand side, atol = rtol * 1e-3."""
    fun = NjitRhs(dim, geom)
    sol = solve_ivp(fun, (0.0, t_end), initial_y(dim, geom), method="DOP853", rtol=rtol,
                    atol=rtol * 1e-3)
    if not sol.success:
        raise RuntimeError(f"reference failed: {sol.message}")
    return observables_from_y(dim, sol.y[:, -1]), fun.calls


# --------------------------------------------------------------------------------------------
# Baseline 3: numbalsoda with a cfunc right-hand side
# --------------------------------------------------------------------------------------------

# Layout of the per-case ``data`` array handed to the cfunc: the package's parameter vector
# (``kernels.model.params``: G, 2/G, L0 row-major), the RHS call counter, then scratch space that
# the cfunc views as the package's workspace (no allocation per call).
D_TWO_OVER_G = P_TWO_OVER_G
D_L0 = P_L0
D_COUNTER = N_PARAMS
D_WORKSPACE = 16


@numba.extending.intrinsic
def _offset(typingctx, ptr, k):
    """``ptr + k`` for a typed C pointer (pointer arithmetic that numba does not expose)."""
    if not isinstance(ptr, types.CPointer):
        return None
    sig = ptr(ptr, k)

    def codegen(context, builder, signature, args):
        return builder.gep(args[0], [args[1]])

    return sig, codegen


def workspace_shape():
    """Shape of the package's workspace (``new_workspace()``, one float64 array).

    Read from ``new_workspace()`` itself, so that a change of the workspace in the kernels is
    followed (or refused) here.

    Returns
    -------
    shape : tuple
    data_len : int
        Length of one case's data array (header plus workspace).
    """
    ws = new_workspace()
    if not (isinstance(ws, np.ndarray) and ws.dtype == np.float64 and ws.flags.c_contiguous):
        raise TypeError("the workspace must be one C-contiguous float64 array for the cfunc view")
    return ws.shape, D_WORKSPACE + ws.size


def make_cfunc(dim, allocate=False):
    """Compile the numbalsoda right-hand side ``void(t, u*, du*, data*)`` for ``dim``.

    Parameters
    ----------
    dim : int
    allocate : bool
        False: the workspace is a view into the case's data array (no allocation).
        True: ``new_workspace()`` is allocated in every call (kept to measure that cost).

    Returns
    -------
    numba cfunc
    """
    n = 6 if dim == 2 else 12
    ws_shape, data_len = workspace_shape()

    def rhs_cfunc(t, u, du, data):
        y = numba.carray(u, (n,))
        dydt = numba.carray(du, (n,))
        d = numba.carray(data, (data_len,))
        d[D_COUNTER] += 1.0
        params = numba.carray(data, (N_PARAMS,))
        if allocate:
            ws = new_workspace()
        else:
            ws = numba.carray(_offset(data, D_WORKSPACE), ws_shape)
        rhs(dim, t, y, dydt, params, ws)

    return numba.cfunc(numbalsoda.lsoda_sig)(rhs_cfunc)


def make_prototype_cfunc():
    """The numbalsoda right-hand side on :func:`prototype.prototype_rhs` (3-D, state A, tau).

    Same data layout as :func:`make_cfunc` (2/G, L0, the call counter); the workspace part of
    the data array is unused, the prototype allocates its own arrays in every call.
    """

    def rhs_cfunc(t, u, du, data):
        y = numba.carray(u, (12,))
        dydt = numba.carray(du, (12,))
        d = numba.carray(data, (D_WORKSPACE,))
        d[D_COUNTER] += 1.0
        l0 = numba.carray(_offset(data, D_L0), (3, 3))
        prototype.prototype_rhs(y, dydt, l0, d[D_TWO_OVER_G])

    return numba.cfunc(numbalsoda.lsoda_sig)(rhs_cfunc)


def case_data(geoms):
    """Data arrays (one row per case) for the cfunc: the parameters, a zero counter, scratch."""
    _, data_len = workspace_shape()
    data = np.zeros((len(geoms), data_len))
    for i, geom in enumerate(geoms):
        data[i, :N_PARAMS] = pack_params(geom["G"], geom["l0"])
    return data


def _make_driver(solver, parallel):
    """A compiled loop running one numbalsoda solver over the cases, each to its t_end."""

    @numba.njit(parallel=parallel)
    def drive(funcptr, y0s, data, t_ends, rtol, atol, mxstep, y_out, ok):
        for i in numba.prange(y0s.shape[0]):
            t_eval = np.array([0.0, t_ends[i]])
            usol, success = solver(funcptr, y0s[i].copy(), t_eval, data[i], rtol, atol, mxstep)
            for j in range(y0s.shape[1]):
                y_out[i, j] = usol[1, j]
            ok[i] = success

    return drive


_DRIVERS = {}


@contextlib.contextmanager
def quiet_stdout():
    """Send file descriptor 1 to /dev/null: dop853's Fortran prints stiffness notes there."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def run_numbalsoda(solver_name, dim, geoms, t_end, rtol, atol, threads=1, cfunc=None,
                   state="package"):
    """Integrate every case with numbalsoda's ``dop853`` or ``lsoda`` to ``t_end``.

    Parameters
    ----------
    solver_name : {"dop853", "lsoda"}
    dim : int
    geoms : list of dict
        From :func:`case_geometry`.
    t_end : float or array_like
        Final time, one for all cases or one per case.
    rtol, atol : float
    threads : int
        1 runs a serial compiled loop; more runs the ``prange`` loop on that many threads,
        handing out one case at a time (as the package's batch kernel does).
    cfunc : numba cfunc, optional
        From :func:`make_cfunc` (or :func:`make_prototype_cfunc` with ``state="prototype"``);
        compiled here if not given.
    state : {"package", "prototype"}
        The state vector the cfunc integrates: the package's ``(Psi, tau)`` or the
        prototype's ``(A, tau)`` (3-D only). Turn the final states into observables with
        :func:`observables_from_y` or :func:`observables_from_prototype` accordingly.

    Returns
    -------
    dict
        ``wall`` (s, the compiled loop only), ``y`` (final states), ``ok`` (bool per case),
        ``nfev`` (RHS calls per case), ``cfunc``.
    """
    if cfunc is None:
        cfunc = make_prototype_cfunc() if state == "prototype" else make_cfunc(dim)
    parallel = threads > 1
    key = (solver_name, parallel)
    if key not in _DRIVERS:
        _DRIVERS[key] = _make_driver(getattr(numbalsoda, solver_name), parallel)
    drive = _DRIVERS[key]
    if state == "prototype":
        if dim != 3:
            raise ValueError("the prototype right-hand side is 3-D only")
        y0s = np.array([prototype_initial_y(g) for g in geoms])
    else:
        y0s = np.array([initial_y(dim, g) for g in geoms])
    t_ends = np.broadcast_to(np.asarray(t_end, dtype=np.float64), (len(geoms),)).copy()
    y_out = np.empty_like(y0s)
    ok = np.zeros(len(geoms), dtype=np.bool_)
    data = case_data(geoms)
    previous = numba.get_num_threads()
    previous_chunk = numba.set_parallel_chunksize(1)
    numba.set_num_threads(max(1, threads))
    try:
        with quiet_stdout():
            # Compile and warm up on the first case over a short span, then time the set.
            drive(cfunc.address, y0s[:1], case_data(geoms[:1]), np.array([1e-3]), float(rtol),
                  float(atol), MAX_STEPS, y_out[:1], ok[:1])
            t0 = time.perf_counter()
            drive(cfunc.address, y0s, data, t_ends, float(rtol), float(atol), MAX_STEPS, y_out,
                  ok)
            wall = time.perf_counter() - t0
    finally:
        numba.set_num_threads(previous)
        numba.set_parallel_chunksize(previous_chunk)
    return {"wall": wall, "y": y_out, "ok": ok, "nfev": data[:, D_COUNTER].copy(),
            "cfunc": cfunc}


def cfunc_call_loop(cfunc, n):
    """A compiled loop that calls ``cfunc`` through its C address, as numbalsoda does."""
    fn = cfunc.ctypes

    @numba.njit
    def loop(states, data, n_sweeps):
        du = np.empty(n)
        acc = 0.0
        for _ in range(n_sweeps):
            for i in range(states.shape[0]):
                fn(0.0, states[i].ctypes, du.ctypes, data.ctypes)
                acc += du[0]
        return acc

    return loop
