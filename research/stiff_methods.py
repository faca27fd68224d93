"""Would a stiff-capable stepper pay at small G? Two IMEX prototypes against the engine's DOP853.

Issue 7's W2 target (1e6 cases in 5 minutes) is missed because the stiff decades
G in [0.01, 0.1] take about 80 % of the cost: the stress relaxes at the rate
``lambda = ((b/a) + (a/b)) / (2 G)`` (the largest eigenvalue of the 2-D Jacobian, real; checked
by finite differences), so DOP853, whose stability interval on the negative real axis is
[-6.39, 0], takes steps of 0.35-1.0 x 6.39 / lambda there. Both prototypes here treat only
the stiff term implicitly: with ``f = f_E + f_I``,

* ``f_I(y) = (2/G) D^p(tau; Psi)``, the relaxation term of (4.4) (zero in the Psi rows),
* ``f_E(y)`` everything else, i.e. the package's ``rhs`` with 2/G set to 0.

``D^p`` is affine in tau for a fixed shape (3.19), so the implicit stage equation
``tau = x + c D^p(tau; Psi)`` has a closed-form solution in the principal frame of Psi
(:func:`solve_relaxation_2d`): a stage costs one right-hand side and one such solve.

Methods (2-D only, the stiff solve is written for the ellipse):

* ``ark5``: the additive Runge-Kutta pair ARK5(4)8L[2]SA of Kennedy & Carpenter (2003),
  explicit / L-stable ESDIRK tableaux with shared weights; the PI controller of the engine's
  DOPRI5 (exponents 0.7/5 and 0.4/5).
* ``extrapolation``: IMEX Euler (explicit in f_E, implicit in f_I) with Aitken-Neville
  extrapolation of the harmonic sequence 1, 2, ..., k at fixed order k; error estimate from the
  last two diagonal entries, step factor ``0.9 err^(-1/k)``.
* ``engine dop853``: the package's batch engine (``method="dop853"``, early termination off),
  also on as many cases over G in [0.1, 10], the rest of W2, for its error where the step is
  bound by accuracy rather than stability.

A last table (:func:`dense_output_check`) asks whether Hermite interpolants from the ends of
the extrapolation method's steps would do as its continuous extension in the engine.

Every method integrates every case to ``t_end`` and is scored with ``baselines.relative_error``
against scipy DOP853 at rtol 1e-13 (the work-precision section's error and reference). Times:
one thread; the prototypes in a compiled loop over the cases, the engine through
``evaluate_chunk``; minimum of ``--repeat`` runs.

Run: ``.venv/bin/python research/stiff_methods.py`` (about 2 minutes); writes
``research/output/stiff_methods.md``. It reuses the benchmark suite's helpers (``baselines``,
``bench_throughput``, ``_common`` in ``benchmarks/``).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numba
import numpy as np

# The benchmark suite's modules (baselines, bench_throughput, _common) are imported as scripts.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import baselines
import bench_throughput as bt

from softparticles.kernels.math.shape_tensors import shape_coefficients_2d_from_ratio
from softparticles.kernels.model.layout import new_workspace, principal_frame_2d
from softparticles.kernels.model.params import (
    N_PARAMS,
    P_G,
    P_JM,
    P_L0,
    P_TWO_OVER_G,
    P_VISCOUS_CONTRAST,
)
from softparticles.kernels.model.rhs import rhs

OUTPUT_DIR = Path(__file__).resolve().parent / "output"

# ARK5(4)8L[2]SA, Kennedy & Carpenter, Appl. Numer. Math. 44 (2003) 139-181 (coefficients as in
# SUNDIALS ARKODE's ARK548L2SA_ERK_8_4_5 / ARK548L2SA_DIRK_8_4_5; checked by the order conditions in
# research/tests/test_stiff_prototypes.py).
ARK_GAMMA = 41.0 / 200.0
ARK_EXPLICIT = np.zeros((8, 8))
ARK_IMPLICIT = np.zeros((8, 8))
_E = ARK_EXPLICIT
_E[1, 0] = 41.0 / 100.0
_E[2, :2] = [367902744464.0 / 2072280473677.0, 677623207551.0 / 8224143866563.0]
_E[3, [0, 2]] = [1268023523408.0 / 10340822734521.0, 1029933939417.0 / 13636558850479.0]
_E[4, [0, 2, 3]] = [14463281900351.0 / 6315353703477.0, 66114435211212.0 / 5879490589093.0,
                    -54053170152839.0 / 4284798021562.0]
_E[5, [0, 2, 3, 4]] = [14090043504691.0 / 34967701212078.0, 15191511035443.0 / 11219624916014.0,
                       -18461159152457.0 / 12425892160975.0, -281667163811.0 / 9011619295870.0]
_E[6, [0, 2, 3, 4, 5]] = [19230459214898.0 / 13134317526959.0,
                          21275331358303.0 / 2942455364971.0,
                          -38145345988419.0 / 4862620318723.0, -1.0 / 8.0, -1.0 / 8.0]
_E[7, [0, 2, 3, 4, 5, 6]] = [-19977161125411.0 / 11928030595625.0,
                             -40795976796054.0 / 6384907823539.0,
                             177454434618887.0 / 12078138498510.0,
                             782672205425.0 / 8267701900261.0,
                             -69563011059811.0 / 9646580694205.0,
                             7356628210526.0 / 4942186776405.0]
_I = ARK_IMPLICIT
_I[1, :2] = [ARK_GAMMA, ARK_GAMMA]
_I[2, :3] = [41.0 / 400.0, -567603406766.0 / 11931857230679.0, ARK_GAMMA]
_I[3, [0, 2, 3]] = [683785636431.0 / 9252920307686.0, -110385047103.0 / 1367015193373.0,
                    ARK_GAMMA]
_I[4, [0, 2, 3, 4]] = [3016520224154.0 / 10081342136671.0, 30586259806659.0 / 12414158314087.0,
                       -22760509404356.0 / 11113319521817.0, ARK_GAMMA]
_I[5, [0, 2, 3, 4, 5]] = [218866479029.0 / 1489978393911.0, 638256894668.0 / 5436446318841.0,
                          -1179710474555.0 / 5321154724896.0, -60928119172.0 / 8023461067671.0,
                          ARK_GAMMA]
_I[6, [0, 2, 3, 4, 5, 6]] = [1020004230633.0 / 5715676835656.0,
                             25762820946817.0 / 25263940353407.0,
                             -2161375909145.0 / 9755907335909.0,
                             -211217309593.0 / 5846859502534.0,
                             -4269925059573.0 / 7827059040749.0, ARK_GAMMA]
_I[7, [0, 3, 4, 5, 6, 7]] = [-872700587467.0 / 9133579230613.0,
                             22348218063261.0 / 9555858737531.0,
                             -1143369518992.0 / 8141816002931.0,
                             -39379526789629.0 / 19018526304540.0,
                             32727382324388.0 / 42900044865799.0, ARK_GAMMA]
ARK_WEIGHTS = ARK_IMPLICIT[7].copy()  # stiffly accurate; both tableaux share b
_EMBEDDED = np.zeros(8)
_EMBEDDED[[0, 3, 4, 5, 6, 7]] = [-975461918565.0 / 9796059967033.0,
                                 78070527104295.0 / 32432590147079.0,
                                 -548382580838.0 / 3424219808633.0,
                                 -33438840321285.0 / 15594753105479.0,
                                 3629800801594.0 / 4656183773603.0,
                                 4035322873751.0 / 18575991585200.0]
ARK_ERROR = ARK_WEIGHTS - _EMBEDDED
ARK_NODES = ARK_EXPLICIT.sum(axis=1)

N_STATE = 6
MAX_STEPS = 2_000_000
STIFF_G = (0.01, 0.1)
NON_STIFF_G = (0.1, 10.0)  # the rest of W2, for the engine's accuracy there


@numba.njit  # not cached: numba would not see changes of the package kernels it calls
def solve_relaxation_2d(x, c, l0, ws):
    """Overwrite the stress of ``x`` with the solution of ``tau = x_tau + c D^p(tau; Psi_x)``.

    In the principal frame of Psi (angle phi, ``cos 2 phi``, ``sin 2 phi``), (3.19) gives
    ``D'_00 - D'_11 = (d0_diff - 2 P_1111 s) / (1 - 4 P_1111)`` with ``s = tau'_00 - tau'_11``
    and ``D'_01 = (d0_01 - 2 P_1212 tau'_01) / (1 - 4 P_1212)``, so s and tau'_01 follow from
    one scalar equation each; the trace moves with ``tr D0`` only.
    """
    c2, s2, radius = principal_frame_2d(x[0], x[1], x[2], ws[0], ws[1, 0])
    p11, p66, _ = shape_coefficients_2d_from_ratio(math.exp(-radius))
    d0_half = 0.5 * (l0[0, 0] - l0[1, 1])
    d0_01 = 0.5 * (l0[0, 1] + l0[1, 0])
    diag = 1.0 / (1.0 - 4.0 * p11)
    off = 1.0 / (1.0 - 4.0 * p66)
    t_half = 0.5 * (x[3] - x[4])
    trace = x[3] + x[4] + c * (l0[0, 0] + l0[1, 1]) * diag
    s = 2.0 * (c2 * t_half + s2 * x[5])
    t01 = -s2 * t_half + c2 * x[5]
    s = (s + 2.0 * c * diag * (c2 * d0_half + s2 * d0_01)) / (1.0 + 2.0 * c * p11 * diag)
    t01 = (t01 + c * off * (-s2 * d0_half + c2 * d0_01)) / (1.0 + 2.0 * c * p66 * off)
    half = 0.5 * c2 * s - s2 * t01
    x[5] = 0.5 * s2 * s + c2 * t01
    x[3] = 0.5 * trace + half
    x[4] = 0.5 * trace - half


@numba.njit  # not cached: numba would not see changes of the package kernels it calls
def _params(g, l0, two_over_g):
    """The package's parameter vector of G and L0, with the relaxation rate 2/G set apart.

    The seed's particle: viscosity ratio 0 (``2 (kappa - 1) = -2``), no extensibility limit.
    """
    out = np.zeros(N_PARAMS)
    out[P_G] = g
    out[P_TWO_OVER_G] = two_over_g
    out[P_VISCOUS_CONTRAST] = -2.0
    out[P_JM] = np.inf
    for i in range(3):
        for j in range(3):
            out[P_L0 + 3 * i + j] = l0[i, j]
    return out


@numba.njit  # not cached: numba would not see changes of the package kernels it calls
def _scaled_rms(y, y_new, err, rtol, atol):
    total = 0.0
    for i in range(y.size):
        total += (err[i] / (atol + rtol * max(abs(y[i]), abs(y_new[i])))) ** 2
    return math.sqrt(total / y.size)


@numba.njit  # not cached: numba would not see changes of the package kernels it calls
def ark5_integrate(y0, l0, g, t_end, rtol, atol, a_exp, a_imp, weights, err_weights):
    """ARK5(4)8L[2]SA from ``y0`` to ``t_end``.

    Returns ``(y, accepted, rejected, rhs, solves, ok)``; ``ok`` is False when the step count
    reaches ``MAX_STEPS`` or the step underflows (no progress).

    Stage i: ``x = y + h sum_{j<i} (aE_ij fE_j + aI_ij fI_j)``, then the closed-form solve with
    ``c = h aI_ii 2/G``; ``fI_i = (Y_i - x) / (h aI_ii)`` and ``fE_i = rhs(Y_i; 2/G = 0)``.
    """
    n = y0.size
    ws = new_workspace()
    two_over_g = 2.0 / g
    explicit = _params(g, l0, 0.0)  # f_E: the right-hand side without the relaxation
    full = _params(g, l0, two_over_g)
    fe = np.zeros((8, n))
    fi = np.zeros((8, n))
    y = y0.copy()
    x = np.zeros(n)
    stage = np.zeros(n)
    f = np.zeros(n)
    y_new = np.zeros(n)
    est = np.zeros(n)
    t = 0.0
    h = 1e-3
    accepted = rejected = n_rhs = n_solve = 0
    err_old = 1e-4
    ok = True
    rhs(2, 0.0, y, fe[0], explicit, ws)
    rhs(2, 0.0, y, f, full, ws)
    n_rhs += 2
    for j in range(n):
        fi[0, j] = f[j] - fe[0, j]
    while t < t_end:
        h = min(h, t_end - t)
        if accepted + rejected >= MAX_STEPS or t + h == t:
            ok = False
            break
        for i in range(1, 8):
            for j in range(n):
                acc = y[j]
                for m in range(i):
                    acc += h * (a_exp[i, m] * fe[m, j] + a_imp[i, m] * fi[m, j])
                x[j] = acc
                stage[j] = acc
            solve_relaxation_2d(stage, h * a_imp[i, i] * two_over_g, l0, ws)
            n_solve += 1
            for j in range(n):
                fi[i, j] = (stage[j] - x[j]) / (h * a_imp[i, i])
            rhs(2, 0.0, stage, fe[i], explicit, ws)
            n_rhs += 1
        for j in range(n):
            acc = y[j]
            e = 0.0
            for m in range(8):
                acc += h * weights[m] * (fe[m, j] + fi[m, j])
                e += h * err_weights[m] * (fe[m, j] + fi[m, j])
            y_new[j] = acc
            est[j] = e
        err = _scaled_rms(y, y_new, est, rtol, atol)
        if err <= 1.0:
            t += h
            accepted += 1
            y[:] = y_new
            rhs(2, 0.0, y, fe[0], explicit, ws)
            rhs(2, 0.0, y, f, full, ws)
            n_rhs += 2
            for j in range(n):
                fi[0, j] = f[j] - fe[0, j]
            fac = 0.9 * err ** (-0.7 / 5.0) * err_old ** (0.4 / 5.0) if err > 0.0 else 5.0
            err_old = max(err, 1e-4)
            h *= min(5.0, max(0.2, fac))
        else:
            rejected += 1
            h *= max(0.2, 0.9 * err ** -0.2) if math.isfinite(err) else 0.2
    return y, accepted, rejected, n_rhs, n_solve, ok


@numba.njit  # not cached: numba would not see changes of the package kernels it calls
def extrapolation_integrate(y0, l0, g, t_end, rtol, atol, order, nodes):
    """IMEX Euler with extrapolation of order ``order``; returns like :func:`ark5_integrate`.

    ``nodes`` (float64[m, 1 + n]) receives ``(t, y)`` of the start and of each accepted step
    while rows last (pass ``np.empty((0, 1 + n))`` for none); the count of rows written is
    ``accepted + 1`` capped at m.

    A substep of size d: ``x = z + d fE(z)``, then the closed-form solve with ``c = 2 d / G``.
    Row j (0-based) of the tableau takes j + 1 substeps; Aitken-Neville for an error expansion
    in powers of d: ``T[j, m] = T[j, m-1] + (T[j, m-1] - T[j-1, m-1]) / ((j+1)/(j+1-m) - 1)``.
    The result is ``T[k-1, k-1]``, the error estimate its difference from ``T[k-1, k-2]``.
    """
    n = y0.size
    ws = new_workspace()
    two_over_g = 2.0 / g
    explicit = _params(g, l0, 0.0)  # f_E: the right-hand side without the relaxation
    tab = np.zeros((order, order, n))
    y = y0.copy()
    z = np.zeros(n)
    f = np.zeros(n)
    f0 = np.zeros(n)
    est = np.zeros(n)
    t = 0.0
    h = 1e-2
    accepted = rejected = n_rhs = n_solve = 0
    ok = True
    if nodes.shape[0] > 0:
        nodes[0, 0] = t
        nodes[0, 1:] = y
    while t < t_end:
        h = min(h, t_end - t)
        if accepted + rejected >= MAX_STEPS or t + h == t:
            ok = False
            break
        rhs(2, 0.0, y, f0, explicit, ws)
        n_rhs += 1
        for j in range(order):
            d = h / (j + 1)
            for i in range(n):
                z[i] = y[i] + d * f0[i]
            solve_relaxation_2d(z, d * two_over_g, l0, ws)
            n_solve += 1
            for _ in range(j):
                rhs(2, 0.0, z, f, explicit, ws)
                n_rhs += 1
                for i in range(n):
                    z[i] += d * f[i]
                solve_relaxation_2d(z, d * two_over_g, l0, ws)
                n_solve += 1
            for i in range(n):
                tab[j, 0, i] = z[i]
            for m in range(1, j + 1):
                ratio = (j + 1) / (j + 1 - m) - 1.0
                for i in range(n):
                    here = tab[j, m - 1, i]
                    tab[j, m, i] = here + (here - tab[j - 1, m - 1, i]) / ratio
        last = tab[order - 1, order - 1]
        for i in range(n):
            est[i] = last[i] - tab[order - 1, order - 2, i]
        err = _scaled_rms(y, last, est, rtol, atol)
        finite = math.isfinite(err)
        if finite and err <= 1.0:
            t += h
            accepted += 1
            y[:] = last
            if accepted < nodes.shape[0]:
                nodes[accepted, 0] = t
                nodes[accepted, 1:] = y
            h *= min(4.0, max(0.2, 0.9 * err ** (-1.0 / order))) if err > 0.0 else 4.0
        else:
            rejected += 1
            h *= max(0.2, 0.9 * err ** (-1.0 / order)) if finite else 0.2
    return y, accepted, rejected, n_rhs, n_solve, ok


# --------------------------------------------------------------------------------------------
# The comparison
# --------------------------------------------------------------------------------------------


def stiff_cases(m, seed=7, g_range=STIFF_G):
    """``m`` W2 cases, G log-spaced (bin midpoints) over ``g_range``, b/a and angle drawn."""
    rng = np.random.default_rng(seed)
    lo, hi = np.log10(g_range)
    g = 10.0 ** (lo + (hi - lo) * (np.arange(m) + 0.5) / m)
    return bt.case_table(g, rng.uniform(0.1, 1.0, m), np.full(m, np.nan),
                         rng.choice([0.0, 45.0], m), np.zeros(m))


def run_prototype(name, geoms, t_end, rtol, repeat, order=8):
    """Time one prototype over all cases; per-case final observables and counts."""
    from _common import time_min

    atol = rtol * 1e-3
    inputs = [(baselines.initial_y(2, g), np.ascontiguousarray(g["l0"]), g["G"]) for g in geoms]

    def call():
        out = []
        for y0, l0, g in inputs:
            if name == "ark5":
                out.append(ark5_integrate(y0, l0, g, t_end, rtol, atol, ARK_EXPLICIT,
                                          ARK_IMPLICIT, ARK_WEIGHTS, ARK_ERROR))
            else:
                out.append(extrapolation_integrate(y0, l0, g, t_end, rtol, atol, order,
                                                   np.empty((0, N_STATE + 1))))
        return out

    seconds, out = time_min(call, repeat)
    obs = [baselines.observables_from_y(2, r[0]) if r[5] else None for r in out]
    return seconds, obs, sum(r[3] for r in out), sum(r[4] for r in out)


def run_engine(cases, t_end, rtol, repeat, replicate=4):
    """The engine's DOP853 on the cases (early termination off), one thread."""
    import pandas as pd
    from _common import time_min

    from softparticles.settings import CLASSIFICATION_DEFAULTS
    from softparticles.study.evaluate import evaluate_chunk

    integration = bt.integration_settings(2, t_end=t_end, rtol=rtol, atol=rtol * 1e-3,
                                          method="dop853")
    classification = {**CLASSIFICATION_DEFAULTS, "early_stop": False}
    many = pd.concat([cases] * replicate, ignore_index=True)
    many["case_id"] = np.arange(len(many))
    evaluate_chunk(cases.iloc[:1], 2, integration, classification, 1)  # compile / warm up
    seconds, res = time_min(lambda: evaluate_chunk(many, 2, integration, classification, 1),
                             repeat)
    res = res.iloc[:len(cases)]
    obs = [baselines.observables_from_summary(2, row) for _, row in res.iterrows()]
    return seconds / replicate, obs, int(res["n_rhs"].sum()), 0


def _hermite(y0, y1, d1_0, d1_1, d2_0, d2_1, h, s, quintic):
    """Hermite interpolant at fraction s of a step from end values, slopes (and curvatures)."""
    m0, m1 = h * d1_0, h * d1_1
    if not quintic:
        return ((2 * s**3 - 3 * s**2 + 1) * y0 + (s**3 - 2 * s**2 + s) * m0
                + (3 * s**2 - 2 * s**3) * y1 + (s**3 - s**2) * m1)
    a0, a1 = h * h * d2_0, h * h * d2_1
    return ((1 - 10 * s**3 + 15 * s**4 - 6 * s**5) * y0
            + (s - 6 * s**3 + 8 * s**4 - 3 * s**5) * m0
            + (0.5 * s**2 - 1.5 * s**3 + 1.5 * s**4 - 0.5 * s**5) * a0
            + (0.5 * s**3 - s**4 + 0.5 * s**5) * a1
            + (-4 * s**3 + 7 * s**4 - 3 * s**5) * m1
            + (10 * s**3 - 15 * s**4 + 6 * s**5) * y1)


def _interpolation_errors(geom, t_end, rtol):
    """Max errors of one case's extrapolation run: at the nodes, and inside its steps."""
    from scipy.integrate import solve_ivp

    y0 = baselines.initial_y(2, geom)
    l0 = np.ascontiguousarray(geom["l0"])
    fun = baselines.NjitRhs(2, geom)
    ref = solve_ivp(fun, (0.0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-15,
                    dense_output=True)
    nodes = np.zeros((200_000, N_STATE + 1))
    _, accepted, *_ = extrapolation_integrate(y0, l0, geom["G"], t_end, rtol, rtol * 1e-3, 8,
                                              nodes)
    nodes = nodes[:accepted + 1]

    def err(y, t):
        return baselines.relative_error(baselines.observables_from_y(2, y),
                                        baselines.observables_from_y(2, ref.sol(t)))

    eps = 1e-6
    ends = []
    for node in nodes:
        y = node[1:]
        fy = fun(0.0, y)
        ends.append((node[0], y, fy, (fun(0.0, y + eps * fy) - fun(0.0, y - eps * fy))
                     / (2.0 * eps)))
    worst = {"node": 0.0, "cubic": 0.0, "quintic": 0.0}
    for (t0, ya, fa, ca), (t1, yb, fb, cb) in itertools.pairwise(ends):
        worst["node"] = max(worst["node"], err(yb, t1))
        for s in (0.25, 0.5, 0.75):
            for kind in ("cubic", "quintic"):
                y = _hermite(ya, yb, fa, fb, ca, cb, t1 - t0, s, kind == "quintic")
                worst[kind] = max(worst[kind], err(y, t0 + s * (t1 - t0)))
    return worst, accepted, float(np.median(np.diff(nodes[:, 0])))


def dense_output_check(cases, t_end, rtol):
    """How well Hermite interpolants between the extrapolation method's steps follow the solution.

    The engine locates events and takes midpoint integrals on a step's continuous extension, so a
    stepper built on this method needs one. Candidates from the step's ends: the cubic (values,
    f) and the quintic (also ``d2y/dt2 = J f``, by a central difference of f along f). Errors
    (``baselines.relative_error``) against scipy DOP853 (rtol 1e-12) with dense output, at the
    nodes and at s = 1/4, 1/2, 3/4 of every step; maxima over the steps. One table row per case.
    """
    from _common import sig

    rows = []
    for _, row in cases.iterrows():
        worst, accepted, median_step = _interpolation_errors(baselines.case_geometry(row, 2),
                                                             t_end, rtol)
        rows.append((sig(float(row["G"])), sig(float(row["aspect_b"])), f"{accepted}",
                     sig(median_step), f"{worst['node']:.1e}", f"{worst['cubic']:.1e}",
                     f"{worst['quintic']:.1e}"))
    return rows


def main(argv=None) -> int:
    """Run the comparison and write ``research/output/stiff_methods.md``."""
    # Here, not at the top: the test suite imports this module, and studies/ has its own
    # _common module that a cached benchmarks/_common would shadow.
    from _common import sig, table

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=64)
    parser.add_argument("--t-end", type=float, default=100.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)

    cases = stiff_cases(args.cases)
    geoms = [baselines.case_geometry(row, 2) for _, row in cases.iterrows()]
    refs = [baselines.reference(2, g, args.t_end)[0] for g in geoms]
    n = len(geoms)
    plan = [("engine dop853", r) for r in (1e-5, 1e-6, 1e-7, 1e-8)]
    plan += [("ark5", r) for r in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9)]
    plan += [("extrapolation k=8", r) for r in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)]
    for name in ("ark5", "extrapolation"):  # compile outside the timings
        run_prototype(name, geoms[:1], 1.0, 1e-6, 1)

    points = []
    for name, rtol in plan:
        if name == "engine dop853":
            seconds, obs, n_rhs, n_solve = run_engine(cases, args.t_end, rtol, args.repeat)
        else:
            seconds, obs, n_rhs, n_solve = run_prototype(name.split()[0], geoms, args.t_end,
                                                         rtol, args.repeat)
        errs = np.array([baselines.relative_error(o, r) if o is not None else math.inf
                         for o, r in zip(obs, refs, strict=True)])
        points.append({"method": name, "rtol": rtol, "ms": 1e3 * seconds / n,
                       "rhs": n_rhs / n, "solves": n_solve / n,
                       "err_median": float(np.median(errs)), "err_max": float(errs.max())})
        print(f"{name} rtol {rtol:.0e}: {points[-1]['ms']:.2f} ms/case, "
              f"err max {points[-1]['err_max']:.1e}", file=sys.stderr)

    # The engine where W2 is not stiff: what its rtol means for the error elsewhere.
    other = stiff_cases(args.cases, g_range=NON_STIFF_G)
    other_refs = [baselines.reference(2, baselines.case_geometry(row, 2), args.t_end)[0]
                  for _, row in other.iterrows()]
    other_rows = []
    for rtol in (1e-5, 1e-6, 1e-7):
        seconds, obs, n_rhs, _ = run_engine(other, args.t_end, rtol, args.repeat)
        errs = np.array([baselines.relative_error(o, r)
                         for o, r in zip(obs, other_refs, strict=True)])
        other_rows.append(("engine dop853", f"{rtol:.0e}", sig(1e3 * seconds / n),
                           f"{n_rhs / n:.0f}", f"{np.median(errs):.1e}", f"{errs.max():.1e}"))

    dense_rows = dense_output_check(stiff_cases(3, seed=5), args.t_end, 1e-6)

    rows = [(p["method"], f"{p['rtol']:.0e}", sig(p["ms"]), f"{p['rhs']:.0f}",
             f"{p['solves']:.0f}", f"{p['err_median']:.1e}", f"{p['err_max']:.1e}")
            for p in points]
    matched = []
    for base_rtol in (1e-6, 1e-5):
        base = next(p for p in points
                    if p["method"] == "engine dop853" and p["rtol"] == base_rtol)
        for name in ("ark5", "extrapolation k=8"):
            ok = [p for p in points if p["method"] == name and p["err_max"] <= base["err_max"]]
            best = min(ok, key=lambda p: p["ms"]) if ok else None
            matched.append(
                f"- {name} against the engine at rtol {base_rtol:.0e} (max error "
                f"{base['err_max']:.1e}, {sig(base['ms'])} ms per case): "
                + (f"cheapest point at least as accurate is rtol {best['rtol']:.0e}, "
                   f"{sig(best['ms'])} ms per case, {sig(best['ms'] / base['ms'])}x the "
                   "engine's time" if best else "no point is as accurate"))
    lo, hi = STIFF_G
    text = "\n".join([
        "# Stiff decades of W2: IMEX prototypes against the engine's DOP853",
        "",
        f"{n} W2 cases, G log-spaced over [{lo}, {hi}], b/a uniform in [0.1, 1], angle 0 or "
        f"45 degrees; every method to t_end = {args.t_end:g} without early termination, "
        "atol = rtol x 1e-3, one thread, minimum of "
        f"{args.repeat} runs. Error of a case as in the work-precision section "
        "(`baselines.relative_error` against scipy DOP853 at rtol 1e-13). Solves: the "
        "closed-form implicit stress solves (each about one right-hand side's frame change and "
        "shape coefficients). The engine's time includes its per-step analysis (labels, "
        "signals, events, running integrals: about a third of its time in 2-D), the "
        "prototypes' does not. See the module docstring of `research/stiff_methods.py`.",
        "",
        table(("method", "rtol", "ms / case", "RHS / case", "solves / case", "err median",
               "err max"), rows),
        "",
        "At matched accuracy:",
        "",
        *matched,
        "",
        f"For comparison, the engine on {n} cases over the rest of W2 (G log-spaced over "
        f"[{NON_STIFF_G[0]}, {NON_STIFF_G[1]}], otherwise as above), where its step is bound by "
        "accuracy:",
        "",
        table(("method", "rtol", "ms / case", "RHS / case", "err median", "err max"),
              other_rows),
        "",
        "Continuous extension for the extrapolation method (rtol 1e-6, 3 stiff cases): max "
        "error at its nodes and inside its steps (s = 1/4, 1/2, 3/4) for Hermite interpolants "
        "from the steps' ends: cubic (values and f), quintic (also d2y/dt2 = J f, a central "
        "difference of f along f). See `dense_output_check`.",
        "",
        table(("G", "b/a", "steps", "median step", "err at nodes", "cubic inside",
               "quintic inside"), dense_rows),
        "",
    ])
    OUTPUT_DIR.mkdir(parents=True, exist_ok=True)
    (OUTPUT_DIR / "stiff_methods.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
