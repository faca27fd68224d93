"""Integrate one particle and sample it at output times: the kernel behind ``simulate``."""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from .dopri5 import (
    ERR_OLD_FLOOR,
    STATUS_MAX_STEPS,
    STATUS_NON_FINITE,
    STATUS_STEP_UNDERFLOW,
    STATUS_SUCCESS,
    all_finite,
    dense_output,
    dopri5_step,
    initial_step,
    next_step_size,
    retry_step_size,
)
from .linalg import from_frame
from .model import new_workspace, rhs, unpack_sym2, unpack_sym3
from .tracking import (
    follow_labels,
    match_frame,
    new_tracking_workspace,
    update_established,
)

_EPS = 2.220446049250313e-16


@jit
def _record(dim, ws, y_at, e_row, mu_row, theta, row, y_out, frame_out, mu_out, xi_out,
            theta_out):
    """Write one output row: state ``y_at`` (whose RHS is in ws) with its labelled frame."""
    q = ws[0]
    d_p = ws[2]
    tmp = ws[4]
    tau = ws[5]
    for r in range(3):
        mu_out[row, r] = mu_row[r]
        for c in range(3):
            frame_out[row, r, c] = e_row[r, c]
    theta_out[row] = theta
    for i in range(y_at.shape[0]):
        y_out[row, i] = y_at[i]
    # Stress polarization (3.18) in the lab frame: Xi = tau - 2 D^p.
    from_frame(q, d_p, tmp, 3)
    if dim == 2:
        for r in range(3):
            for c in range(3):
                tau[r, c] = 0.0
        unpack_sym2(y_at, 3, tau)
    else:
        unpack_sym3(y_at, 6, tau)
    for r in range(3):
        for c in range(3):
            xi_out[row, r, c] = tau[r, c] - 2.0 * tmp[r, c]


@jit
def integrate_trajectory(dim, l0, two_over_g, pr_method, y0, e0, mu0, t_out, rtol, atol, h_max,
                         max_steps, h_fixed, y_out, frame_out, mu_out, xi_out, theta_out, stats):
    """Integrate from t = 0 to ``t_out[-1]`` and fill one output row per time in ``t_out``.

    Parameters
    ----------
    dim, l0, two_over_g, pr_method
        Model, see :func:`softparticles.kernels.model.rhs`.
    y0 : float64[n]
        Initial state (n = 6 in 2-D, 12 in 3-D).
    e0 : float64[3, 3]
        Initial labelled frame (columns: directions of axes a, b, c).
    mu0 : float64[3]
        Initial log squared semi-axes in label order.
    t_out : float64[m]
        Non-decreasing output times, ``t_out[0] >= 0``.
    rtol, atol, h_max : float
        Tolerances and largest step.
    max_steps : int
        Budget of attempted steps.
    h_fixed : float
        If positive, take fixed steps of this size without error control (for order tests).
    y_out : float64[m, n]
    frame_out : float64[m, 3, 3]
    mu_out : float64[m, 3]
    xi_out : float64[m, 3, 3]
    theta_out : float64[m]
        Outputs; rows after a failure are left untouched.
    stats : int64[4]
        Output ``(accepted steps, rejected steps, RHS evaluations, rows written)``.

    Returns
    -------
    int
        Status code (``STATUS_*`` in :mod:`softparticles.kernels.dopri5`).
    """
    n = y0.shape[0]
    n_out = t_out.shape[0]
    ws = new_workspace()
    k = np.empty((7, n))
    y = y0.copy()
    y_new = np.empty(n)
    y_tmp = np.empty(n)
    f_tmp = np.empty(n)
    e = e0.copy()
    mu_lab = mu0.copy()
    e_tmp = np.empty((3, 3))
    mu_tmp = np.empty(3)
    q_save = np.empty((3, 3))
    mu_save = np.empty(3)
    tws = new_tracking_workspace()

    rhs(dim, y, k[0], l0, two_over_g, pr_method, ws)
    n_rhs = 1
    established = np.zeros(3, dtype=np.int64)
    update_established(dim, mu_lab, established)
    match_frame(dim, e, mu_lab, established, ws[0], ws[1], e_tmp, mu_tmp)
    e[:, :] = e_tmp
    mu_lab[:] = mu_tmp
    update_established(dim, mu_lab, established)
    theta = np.array([math.atan2(e[1, 0], e[0, 0])])

    i_out = 0
    while i_out < n_out and t_out[i_out] <= 0.0:
        _record(dim, ws, y, e, mu_lab, theta[0], i_out, y_out, frame_out, mu_out, xi_out,
                theta_out)
        i_out += 1

    t = 0.0
    t_end = t_out[n_out - 1]
    if h_fixed > 0.0:
        h = h_fixed
    else:
        h = initial_step(dim, l0, two_over_g, pr_method, ws, y, k[0], t_end, rtol, atol, y_tmp,
                         f_tmp)
        n_rhs += 1
    err_old = ERR_OLD_FLOOR
    rejected_last = False
    non_finite_last = False
    status = STATUS_SUCCESS
    n_acc = 0
    n_rej = 0
    while t < t_end:
        if n_acc + n_rej >= max_steps:
            status = STATUS_MAX_STEPS
            break
        h = min(h, h_max)
        last = False
        # Land exactly on t_end, stretching the step rather than leaving a sliver.
        if t + h >= t_end - 64.0 * _EPS * max(abs(t_end), 1.0):
            h = t_end - t
            last = True
        if not h > 16.0 * _EPS * max(abs(t), 1.0):  # also catches a NaN step
            status = STATUS_NON_FINITE if non_finite_last else STATUS_STEP_UNDERFLOW
            break
        err = dopri5_step(dim, l0, two_over_g, pr_method, ws, y, h, k, y_new, y_tmp, rtol, atol)
        n_rhs += 6
        # A non-finite state is a failure; an overflowing error norm is merely a rejection.
        finite = all_finite(y_new)
        if h_fixed > 0.0:
            if not finite:
                status = STATUS_NON_FINITE
                break
        elif not finite or not err <= 1.0:
            n_rej += 1
            rejected_last = True
            non_finite_last = not finite
            h = retry_step_size(h, err)
            continue

        t_new = t_end if last else t + h
        q_save[:, :] = ws[0]
        mu_save[:] = ws[1]
        s_done = 0.0
        while i_out < n_out and t_out[i_out] <= t_new:
            s = min(1.0, (t_out[i_out] - t) / h)
            dense_output(s, h, y, k, y_tmp)
            rhs(dim, y_tmp, f_tmp, l0, two_over_g, pr_method, ws)
            if s > s_done:
                follow_labels(dim, h, y, k, s_done, s, e, mu_lab, established, ws[0], ws[1],
                              theta, tws)
                s_done = s
            _record(dim, ws, y_tmp, e, mu_lab, theta[0], i_out, y_out, frame_out, mu_out,
                    xi_out, theta_out)
            i_out += 1
        if s_done < 1.0:
            follow_labels(dim, h, y, k, s_done, 1.0, e, mu_lab, established, q_save, mu_save,
                          theta, tws)
        y[:] = y_new
        k[0, :] = k[6, :]
        t = t_new
        n_acc += 1
        if h_fixed <= 0.0:
            h = next_step_size(h, err, err_old, rejected_last)
            err_old = max(err, ERR_OLD_FLOOR)
            rejected_last = False
            non_finite_last = False

    stats[0] = n_acc
    stats[1] = n_rej
    stats[2] = n_rhs
    stats[3] = i_out
    if status == STATUS_SUCCESS and not all_finite(y):
        status = STATUS_NON_FINITE
    return status
