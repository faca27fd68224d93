"""Orientation signals on the dense output, and root finding for event location.

Two kinds of events are located inside an accepted step, on its continuous extension rather
than on sampled output:

* half-turns: the unwrapped azimuth theta of axis a crosses ``-pi/2 + j pi`` (axis a along the
  gradient direction x2);
* orientation maxima: ``d theta/dt`` changes sign from + to -.

and the extremes of theta, b/a and c/a inside a step (:func:`interior_extremum`), so that the
ranges of these signals, and the amplitudes the studies report, are those of the continuous
solution rather than of the step ends.
"""

from __future__ import annotations

import math

from ..._jit import jit
from ..model.layout import eig_log_shape
from ..model.observables import shape_ratios
from ..ode.dense import dense_eval, dense_rate
from .tracking import match_frame, unwrap_angle

# Root-finding tolerance on the step fraction s, and iteration cap.
S_TOL = 1e-10
MAX_ITER = 60
# For an extremum's value the location needs less: the value's error is quadratic in it.
EXTREMUM_S_TOL = 1e-7


@jit
def _axis_a(q, mu, e_ref):
    """Index of the eigenvector closest to the reference axis a, and the sign aligning it."""
    best = 0
    best_dot = 0.0
    for j in range(3):
        d = q[0, j] * e_ref[0, 0] + q[1, j] * e_ref[1, 0] + q[2, j] * e_ref[2, 0]
        if abs(d) > abs(best_dot):
            best_dot = d
            best = j
    return best, (1.0 if best_dot >= 0.0 else -1.0)


@jit
def theta_and_rate(dim, y, ydot, e_ref, theta_ref, m, q, mu):
    """Azimuth theta of axis a (unwrapped near ``theta_ref``) and its rate, from a state.

    Parameters
    ----------
    dim : int
    y, ydot : float64[n]
        State and its time derivative.
    e_ref : float64[3, 3]
        A nearby labelled frame (column 0: axis a), to identify axis a and its sign.
    theta_ref : float
        Nearby unwrapped theta.
    m, q, mu : scratch (3x3, 3x3, 3).

    Returns
    -------
    theta, rate : float
    """
    eig_log_shape(dim, y, m, q, mu)
    return theta_rate_from_eig(dim, q, mu, ydot, e_ref, theta_ref, m)


@jit
def log_shape_rate(dim, ydot, m):
    """``m = dPsi/dt`` in the lab frame (symmetric 3x3), from the packed derivative ``ydot``."""
    if dim == 2:
        for r in range(3):
            for c in range(3):
                m[r, c] = 0.0
        m[0, 0] = ydot[0]
        m[1, 1] = ydot[1]
        m[0, 1] = ydot[2]
        m[1, 0] = ydot[2]
    else:
        m[0, 0] = ydot[0]
        m[1, 1] = ydot[1]
        m[2, 2] = ydot[2]
        m[0, 1] = ydot[3]
        m[1, 0] = ydot[3]
        m[0, 2] = ydot[4]
        m[2, 0] = ydot[4]
        m[1, 2] = ydot[5]
        m[2, 1] = ydot[5]


@jit
def axis_ratio_rates(dim, e, m):
    """Rates of ``ln(b/a)`` and ``ln(c/a)`` (0 in 2-D): signs of those of omega1, omega2.

    ``e`` is the labelled frame (its columns the principal axes a, b, c) and ``m`` is
    ``dPsi/dt`` (:func:`log_shape_rate`); ``d mu_k/dt = e_k . (dPsi/dt) e_k`` (first-order
    perturbation of the eigenvalue mu_k = ln(k^2)), and ``ln(b/a) = (mu_b - mu_a)/2``.
    """
    if dim == 2:  # the in-plane block: axes a, b lie in the x1-x2 plane
        ra = e[0, 0] * (m[0, 0] * e[0, 0] + 2.0 * m[0, 1] * e[1, 0]) + e[1, 0] * m[1, 1] * e[1, 0]
        rb = e[0, 1] * (m[0, 0] * e[0, 1] + 2.0 * m[0, 1] * e[1, 1]) + e[1, 1] * m[1, 1] * e[1, 1]
        return 0.5 * (rb - ra), 0.0
    ra = 0.0
    rb = 0.0
    rc = 0.0
    for r in range(3):
        for c in range(3):
            ra += e[r, 0] * m[r, c] * e[c, 0]
            rb += e[r, 1] * m[r, c] * e[c, 1]
            rc += e[r, 2] * m[r, c] * e[c, 2]
    return 0.5 * (rb - ra), 0.5 * (rc - ra)


@jit
def theta_rate_from_eig(dim, q, mu, ydot, e_ref, theta_ref, m):
    """As :func:`theta_and_rate` with the eigen-decomposition of log A given (q, mu).

    ``d theta/dt`` follows from ``de_a/dt = sum_j (e_j . dPsi/dt e_a) / (mu_a - mu_j) e_j``,
    first-order perturbation of the eigenvector of Psi = log A.
    """
    a, sign = _axis_a(q, mu, e_ref)
    ex = sign * q[0, a]
    ey = sign * q[1, a]
    theta = unwrap_angle(math.atan2(ey, ex), theta_ref)
    log_shape_rate(dim, ydot, m)
    dex = 0.0
    dey = 0.0
    for j in range(dim):
        if j == a:
            continue
        gap = mu[a] - mu[j]
        if abs(gap) < 1e-12:
            continue
        coupling = 0.0
        for r in range(3):
            for c in range(3):
                coupling += q[r, j] * m[r, c] * q[c, a]
        coupling *= sign / gap
        dex += coupling * q[0, j]
        dey += coupling * q[1, j]
    norm2 = ex * ex + ey * ey
    rate = (ex * dey - ey * dex) / norm2 if norm2 > 0.0 else 0.0
    return theta, rate


@jit
def theta_on_step(dim, s, h, y, dense, e_ref, theta_ref, y_tmp, yd_tmp, m, q, mu):
    """``theta`` and ``d theta/dt`` at fraction s of the last step (dense output)."""
    dense_eval(s, h, y, dense, y_tmp)
    dense_rate(s, dense, yd_tmp)
    return theta_and_rate(dim, y_tmp, yd_tmp, e_ref, theta_ref, m, q, mu)


# What an event root-finder zeroes: theta minus a level, or d theta/dt.
_THETA_LEVEL = 0
_THETA_RATE = 1


@jit
def _locate(kind, dim, level, h, y, dense, e_ref, theta0, theta1, f0, f1, y_tmp, yd_tmp, m, q, mu):
    """Illinois (modified regula falsi) on the step's dense output; returns (s, theta at s).

    ``kind`` selects the function: ``theta(s) - level`` or ``d theta/dt (s)``; ``f0``, ``f1``
    are its values at the step's ends (of opposite signs), ``theta0``, ``theta1`` theta there.
    """
    s_lo = 0.0
    s_hi = 1.0
    f_lo = f0
    f_hi = f1
    side = 0
    s = 0.5
    th = theta0
    for _ in range(MAX_ITER):
        s = (s_lo * f_hi - s_hi * f_lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (s_lo + s_hi)
        if not s_lo < s < s_hi:
            s = 0.5 * (s_lo + s_hi)
        th, rate = theta_on_step(dim, s, h, y, dense, e_ref, theta0 + s * (theta1 - theta0), y_tmp,
                                 yd_tmp, m, q, mu)
        f = th - level if kind == _THETA_LEVEL else rate
        if f == 0.0 or s_hi - s_lo < S_TOL:
            break
        if (f > 0.0) == (f_lo > 0.0):
            s_lo = s
            f_lo = f
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            s_hi = s
            f_hi = f
            if side == 1:
                f_lo *= 0.5
            side = 1
    return s, th


@jit
def locate_theta_level(dim, level, h, y, dense, e_ref, theta0, theta1, y_tmp, yd_tmp, m, q, mu):
    """Step fraction where theta crosses ``level`` (theta0, theta1 bracket it)."""
    s, _ = _locate(_THETA_LEVEL, dim, level, h, y, dense, e_ref, theta0, theta1, theta0 - level,
                   theta1 - level, y_tmp, yd_tmp, m, q, mu)
    return s


@jit
def locate_theta_maximum(dim, h, y, dense, e_ref, theta0, rate0, rate1, y_tmp, yd_tmp, m, q, mu):
    """Step fraction where ``d theta/dt`` changes sign (rate0 > 0 >= rate1); returns (s, theta)."""
    return _locate(_THETA_RATE, dim, 0.0, h, y, dense, e_ref, theta0, theta0, rate0, rate1, y_tmp,
                   yd_tmp, m, q, mu)



@jit
def axis_ratio_on_step(j, dim, s, h, y, dense, e_ref, mu_ref, established, y_tmp, yd_tmp, m, q,
                       mu, e_tmp, mu_tmp):
    """``omega_j`` (1: b/a, 2: c/a) and the rate of ``ln omega_j`` at fraction s of the step.

    On the dense output; the eigen-pairs at s are labelled by continuity from the frame
    ``e_ref``, ``mu_ref`` at the step's start (``tracking.match_frame``: within an accepted
    step the labelled axes turn by less than its limit).
    """
    dense_eval(s, h, y, dense, y_tmp)
    dense_rate(s, dense, yd_tmp)
    eig_log_shape(dim, y_tmp, m, q, mu)
    match_frame(dim, e_ref, mu_ref, established, q, mu, e_tmp, mu_tmp)
    log_shape_rate(dim, yd_tmp, m)
    rate1, rate2 = axis_ratio_rates(dim, e_tmp, m)
    omega1, omega2, _ = shape_ratios(dim, mu_tmp)
    return (omega1, rate1) if j == 1 else (omega2, rate2)


@jit
def locate_axis_ratio_extremum(j, dim, h, y, dense, e_ref, mu_ref, established, rate0, rate1,
                               y_tmp, yd_tmp, m, q, mu, e_tmp, mu_tmp):
    """``(s, omega_j)`` at the extremum of omega_j inside the step, on the dense output.

    The rate of ``ln omega_j`` changes sign from ``rate0`` at the start of the step to
    ``rate1`` at its end; Illinois on it, as for theta's maxima.
    """
    s_lo = 0.0
    s_hi = 1.0
    f_lo = rate0
    f_hi = rate1
    side = 0
    s = 0.5
    s_last = -1.0
    value = math.nan
    for _ in range(MAX_ITER):
        s = (s_lo * f_hi - s_hi * f_lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (s_lo + s_hi)
        if not s_lo < s < s_hi:
            s = 0.5 * (s_lo + s_hi)
        value, f = axis_ratio_on_step(j, dim, s, h, y, dense, e_ref, mu_ref, established, y_tmp,
                                      yd_tmp, m, q, mu, e_tmp, mu_tmp)
        if f == 0.0 or s_hi - s_lo < EXTREMUM_S_TOL or abs(s - s_last) < EXTREMUM_S_TOL:
            break
        s_last = s
        if (f > 0.0) == (f_lo > 0.0):
            s_lo = s
            f_lo = f
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            s_hi = s
            f_hi = f
            if side == 1:
                f_lo *= 0.5
            side = 1
    return s, value


@jit
def locate_theta_minimum(dim, h, y, dense, e_ref, theta0, rate0, rate1, y_tmp, yd_tmp, m, q, mu):
    """Step fraction where ``d theta/dt`` changes sign (rate0 < 0 <= rate1); returns (s, theta)."""
    return _locate(_THETA_RATE, dim, 0.0, h, y, dense, e_ref, theta0, theta0, rate0, rate1, y_tmp,
                   yd_tmp, m, q, mu)
