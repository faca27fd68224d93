"""Orientation signals on the dense output, and root finding for event location.

Two kinds of events are located inside an accepted step, on its continuous extension rather
than on sampled output:

* half-turns: the unwrapped azimuth theta of axis a crosses ``-pi/2 + j pi`` (axis a along the
  gradient direction x2);
* orientation maxima: ``d theta/dt`` changes sign from + to -.
"""

from __future__ import annotations

import math

from ..._jit import jit
from ..model.layout import eig_log_shape
from ..ode.dense import dense_eval, dense_rate
from .tracking import unwrap_angle

# Root-finding tolerance on the step fraction s, and iteration cap.
S_TOL = 1e-10
MAX_ITER = 60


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
def theta_rate_from_eig(dim, q, mu, ydot, e_ref, theta_ref, m):
    """As :func:`theta_and_rate` with the eigen-decomposition of log A given (q, mu).

    ``d theta/dt`` follows from ``de_a/dt = sum_j (e_j . dPsi/dt e_a) / (mu_a - mu_j) e_j``,
    first-order perturbation of the eigenvector of Psi = log A.
    """
    a, sign = _axis_a(q, mu, e_ref)
    ex = sign * q[0, a]
    ey = sign * q[1, a]
    theta = unwrap_angle(math.atan2(ey, ex), theta_ref)
    # dPsi/dt in the lab frame (symmetric), from the packed derivative.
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
