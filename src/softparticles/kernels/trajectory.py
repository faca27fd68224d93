"""Integrate one particle and sample it at output times: the kernel behind ``simulate``."""

from __future__ import annotations

import numba
import numpy as np

from .._jit import call_with_literals, jit
from .dense import N_DENSE, dense_eval
from .dop853 import N_STAGES_EXTENDED
from .dopri5 import (
    STATUS_MAX_STEPS,
    STATUS_NON_FINITE,
    STATUS_SUCCESS,
    STEP_ACCEPTED,
    STEP_REJECTED,
    STEPPER_DOP853,
    STEPPER_DOPRI5,
    all_finite,
    initial_step,
    new_controller,
    store_row,
)
from .linalg import copy_matrix, copy_vector, sym_from_frame3
from .model import new_workspace, rhs, unpack_stress
from .rosenbrock import new_rodas_controller, new_rosenbrock_workspace
from .steppers import attempt_stepper, extend_dense
from .tracking import follow_labels, new_tracking_workspace, start_labels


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
    sym_from_frame3(q, d_p, tmp)
    unpack_stress(dim, y_at, tau)
    for r in range(3):
        for c in range(3):
            xi_out[row, r, c] = tau[r, c] - 2.0 * tmp[r, c]


@jit(allocates=True)
def _integrate_trajectory(dim, l0, two_over_g, pr_method, y0, e0, mu0, t_out, rtol, atol, h_max,
                          max_steps, h_fixed, y_out, frame_out, mu_out, xi_out, theta_out, stats,
                          stepper):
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
    stepper : int
        ``STEPPER_DOPRI5``, ``STEPPER_RODAS4`` or ``STEPPER_DOP853``
        (:mod:`softparticles.kernels.dopri5`).

    Returns
    -------
    int
        Status code (``STATUS_*`` in :mod:`softparticles.kernels.dopri5`).
    """
    numba.literally(stepper)  # only this stepper's code is compiled (.steppers)
    n = y0.shape[0]
    n_out = t_out.shape[0]
    ws = new_workspace()
    k = np.empty((N_STAGES_EXTENDED, n))  # rows for DOP853's stages; DOPRI5 uses the first 7
    y = y0.copy()
    y_new = np.empty(n)
    y_tmp = np.empty(n)
    f_tmp = np.empty(n)
    f_new = np.empty(n)
    dense = np.empty((N_DENSE, n))
    e = e0.copy()
    mu_lab = mu0.copy()
    e_tmp = np.empty((3, 3))
    mu_tmp = np.empty(3)
    q_save = np.empty((3, 3))
    mu_save = np.empty(3)
    tws = new_tracking_workspace()
    eighth = stepper == STEPPER_DOP853
    rws = new_rosenbrock_workspace(n)
    rcontrol = new_rodas_controller()
    f_cur = np.empty(n)  # f(y), the first stage of both steppers

    rhs(dim, y, f_cur, l0, two_over_g, pr_method, ws)
    store_row(f_cur, k, 0)
    established = np.zeros(3, dtype=np.int64)
    theta = np.array([start_labels(dim, e, mu_lab, established, ws[0], ws[1, 0], e_tmp, mu_tmp)])

    i_out = 0
    while i_out < n_out and t_out[i_out] <= 0.0:
        _record(dim, ws, y, e, mu_lab, theta[0], i_out, y_out, frame_out, mu_out, xi_out,
                theta_out)
        i_out += 1

    t = 0.0
    t_end = t_out[n_out - 1]
    control, counts = new_controller()
    counts[2] = 1  # f(y0)
    if h_fixed > 0.0:
        h = h_fixed
    else:
        h = initial_step(dim, l0, two_over_g, pr_method, ws, y, f_cur, t_end, rtol, atol, y_tmp,
                         f_tmp, 8 if eighth else 5)
        counts[2] += 1
    status = STATUS_SUCCESS
    while t < t_end:
        if counts[0] + counts[1] >= max_steps:
            status = STATUS_MAX_STEPS
            break
        code, h, h_next, last = attempt_stepper(
            stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws, y_new, y_tmp, f_new,
            dense, t, t_end, h, h_max, h_fixed, rtol, atol, control, rcontrol, counts)
        if code == STEP_REJECTED:
            h = h_next
            continue
        if code != STEP_ACCEPTED:
            status = code
            break

        t_new = t_end if last else t + h
        copy_matrix(ws[0], q_save)
        copy_vector(ws[1, 0], mu_save)
        if i_out < n_out and t_out[i_out] < t_new:
            # Output inside the step: DOP853's 7th-order extension instead of its Hermite cubic
            # (which is exact at the step's end).
            extend_dense(stepper, dim, l0, two_over_g, pr_method, ws, y, y_new, h, k, y_tmp,
                         f_tmp, dense, counts)
        s_done = 0.0
        while i_out < n_out and t_out[i_out] <= t_new:
            s = min(1.0, (t_out[i_out] - t) / h)
            dense_eval(s, h, y, dense, y_tmp)
            rhs(dim, y_tmp, f_tmp, l0, two_over_g, pr_method, ws)
            if s > s_done:
                follow_labels(dim, h, y, dense, s_done, s, e, mu_lab, established, ws[0], ws[1, 0],
                              theta, tws)
                s_done = s
            _record(dim, ws, y_tmp, e, mu_lab, theta[0], i_out, y_out, frame_out, mu_out,
                    xi_out, theta_out)
            i_out += 1
        if s_done < 1.0:
            follow_labels(dim, h, y, dense, s_done, 1.0, e, mu_lab, established, q_save, mu_save,
                          theta, tws)
        copy_vector(y_new, y)
        copy_vector(f_new, f_cur)
        store_row(f_new, k, 0)
        t = t_new
        h = h_next

    stats[0] = counts[0]
    stats[1] = counts[1]
    stats[2] = counts[2]
    stats[3] = i_out
    if status == STATUS_SUCCESS and not all_finite(y):
        status = STATUS_NON_FINITE
    return status


def integrate_trajectory(dim, l0, two_over_g, pr_method, y0, e0, mu0, t_out, rtol, atol, h_max,
                         max_steps, h_fixed, y_out, frame_out, mu_out, xi_out, theta_out, stats,
                         stepper=STEPPER_DOPRI5):
    """Integrate from t = 0 to ``t_out[-1]`` and fill one output row per time in ``t_out``.

    The arguments are those of :func:`_integrate_trajectory`, whose docstring documents them.
    Returns the status code. Unlike the batch kernels, this one takes ``dim`` at run time: one
    compile serves both dimensions, and it has no wrapper level (each level re-emits the whole
    module). Measured against per-dimension entry points with a literal dim, in the same
    session: the first cold ``simulate`` 28 s instead of 36 s (and the other dimension then
    costs nothing instead of 3 s); integration time the same within the noise (a long 3-D /
    2-D trajectory 24 / 11 ms either way). The price: a 3-D batch kernel compiled afterwards
    in the same process no longer reuses simulate's literal-dim callees (45 s instead of 40).
    ``stepper`` is a literal (one compile per stepper, of that stepper's code only): the first
    cold ``simulate`` took 25-27 s instead of 30-39 s, alternating runs.
    """
    args = (int(dim), l0, float(two_over_g), int(pr_method), y0, e0, mu0, t_out, float(rtol),
            float(atol), float(h_max), int(max_steps), float(h_fixed), y_out, frame_out, mu_out,
            xi_out, theta_out, stats, int(stepper))
    return call_with_literals(_integrate_trajectory, args, (len(args) - 1,))
