"""``simulate``'s observer: the trajectory sampled at given output times.

Each output time inside an accepted step is evaluated on the step's continuous extension
(raised to the method's full order first, for DOP853), its right-hand side evaluated for
``D^p``, the labels carried there (:mod:`.tracking`), and a row written: the state, the labelled
frame and log squared axes, theta, the stress polarization ``Xi`` and the observables of
:data:`OBSERVABLES` (:mod:`..model.observables`, the same kernels as the studies' signals),
with the applied rate ``g(t)`` and strain ``int_0^t g`` of the flow protocol (:mod:`..model.flow`).

The observer's arrays, ``obs`` (:func:`new_state`, with the caller's output arrays first):
``(t_out, y_out, frame_out, mu_out, xi_out, theta_out, obs_out, rows, scratch...,
stretched)``.

Its settings vector holds ``ln(max_aspect)``: once the aspect ratio a_max/a_min at the end of
a step exceeds it, the observer stops the integration and sets ``obs[STRETCHED][0]``, as a
study stops a case it classifies as stretching.
"""

from __future__ import annotations

import numpy as np

from ..._jit import jit
from ..math.linalg import copy_matrix, copy_vector
from ..model.flow import applied_strain, rate_factor
from ..model.layout import WS_AXES, WS_LOG_AXES, WS_STRAIN_RATE
from ..model.observables import (
    far_shear_rate,
    frame_elevation_roll,
    polarization_lab,
    rheology,
    shape_ratios,
)
from ..model.rhs import rhs
from ..ode.dense import dense_eval
from ..ode.registry import extend_dense
from .observer import CONTINUE, STOP
from .tracking import follow_labels, new_tracking_workspace, start_labels

OBSERVABLES = ("omega1", "omega2", "mu_int", "N1", "N2", "phi", "psi", "rate", "strain")
N_OBSERVABLES = len(OBSERVABLES)
#: Index in ``obs`` of the flag set when the aspect ratio exceeded ``max_aspect``.
STRETCHED = 21


@jit(allocates=True)
def new_state(n, e0, mu0, t_out, y_out, frame_out, mu_out, xi_out, theta_out, obs_out):
    """The observer's arrays: the outputs, then its scratch (the frame starts at ``e0``, ``mu0``).

    ``rows`` (int64[1]) counts the rows written; ``obs[STRETCHED]`` (int64[1]) says whether
    the integration was stopped at ``max_aspect``.
    """
    return (t_out, y_out, frame_out, mu_out, xi_out, theta_out, obs_out,
            np.zeros(1, dtype=np.int64),
            e0.copy(), mu0.copy(), np.empty((3, 3)), np.empty(3),  # e, mu_lab, e_tmp, mu_tmp
            np.empty((3, 3)), np.empty(3),  # q_save, mu_save
            np.zeros(3, dtype=np.int64), np.empty(1),  # established, theta
            np.empty(n), np.empty(n),  # y_tmp, f_tmp
            np.empty((3, 3)), np.empty((3, 3)),  # tau, xi
            new_tracking_workspace(),
            np.zeros(1, dtype=np.int64))  # stretched


@jit
def _record(dim, material, protocol, params, t, q, d_p, y_at, obs):
    """Write the next output row: state ``y_at`` at time t, with its labelled frame.

    ``q`` and ``d_p`` are the principal axes and ``D^p`` of the RHS evaluated at ``y_at``.
    """
    (_, y_out, frame_out, mu_out, xi_out, theta_out, obs_out, rows, e, mu_lab, _, _, _, _, _,
     theta, _, _, tau, xi, _, _) = obs
    row = rows[0]
    for r in range(3):
        mu_out[row, r] = mu_lab[r]
        for c in range(3):
            frame_out[row, r, c] = e[r, c]
    theta_out[row] = theta[0]
    for i in range(y_at.shape[0]):
        y_out[row, i] = y_at[i]
    polarization_lab(dim, material, params, q, d_p, y_at, tau, xi)
    for r in range(3):
        for c in range(3):
            xi_out[row, r, c] = xi[r, c]
    obs_out[row, 0], obs_out[row, 1], _ = shape_ratios(dim, mu_lab)
    obs_out[row, 2], obs_out[row, 3], obs_out[row, 4] = rheology(
        dim, xi, far_shear_rate(protocol, t, params))
    obs_out[row, 5], obs_out[row, 6] = frame_elevation_roll(dim, e)
    obs_out[row, 7] = rate_factor(protocol, t, params)
    obs_out[row, 8] = applied_strain(protocol, t, params)
    rows[0] = row + 1


@jit
def start(dim, material, protocol, params, ws, settings, t_end, y, f, obs):
    """Label the initial state (its RHS just evaluated) and write the rows at t <= 0."""
    (t_out, _, _, _, _, _, _, rows, e, mu_lab, e_tmp, mu_tmp, _, _, established, theta, _, _,
     _, _, _, _) = obs
    theta[0] = start_labels(dim, e, mu_lab, established, ws[WS_AXES], ws[WS_LOG_AXES, 0], e_tmp,
                            mu_tmp)
    while rows[0] < t_out.shape[0] and t_out[rows[0]] <= 0.0:
        _record(dim, material, protocol, params, 0.0, ws[WS_AXES], ws[WS_STRAIN_RATE], y, obs)


@jit(inline="always")
def step(dim, material, protocol, model, stepper, params, ws, sws, settings, t, t_new, h, last, y,
         y_new, f_new, dense, counts, obs):
    """Write the rows of the output times in ``(t, t_new]`` and carry the labels to t_new."""
    (t_out, _, _, _, _, _, _, rows, e, mu_lab, _, _, q_save, mu_save, established, theta,
     y_tmp, f_tmp, _, _, tws, stretched) = obs
    n_out = t_out.shape[0]
    copy_matrix(ws[WS_AXES], q_save)
    copy_vector(ws[WS_LOG_AXES, 0], mu_save)
    if rows[0] < n_out and t_out[rows[0]] < t_new:
        # An output inside the step: DOP853's full-order extension instead of its Hermite cubic
        # (which is exact at the step's end).
        extend_dense(stepper, model, params, ws, sws, t, y, y_new, h, dense, counts)
    s_done = 0.0
    while rows[0] < n_out and t_out[rows[0]] <= t_new:
        s = min(1.0, (t_out[rows[0]] - t) / h)
        dense_eval(s, h, y, dense, y_tmp)
        rhs(model, t + s * h, y_tmp, f_tmp, params, ws)
        if s > s_done:
            follow_labels(dim, h, y, dense, s_done, s, e, mu_lab, established, ws[WS_AXES],
                          ws[WS_LOG_AXES, 0], theta, tws)
            s_done = s
        _record(dim, material, protocol, params, t_out[rows[0]], ws[WS_AXES],
                ws[WS_STRAIN_RATE], y_tmp, obs)
    if s_done < 1.0:
        follow_labels(dim, h, y, dense, s_done, 1.0, e, mu_lab, established, q_save, mu_save,
                      theta, tws)
    # mu_lab now holds the log squared semi-axes at t_new.
    lo = min(mu_lab[0], mu_lab[1])
    hi = max(mu_lab[0], mu_lab[1])
    if dim == 3:
        lo = min(lo, mu_lab[2])
        hi = max(hi, mu_lab[2])
    if 0.5 * (hi - lo) > settings[0]:
        stretched[0] = 1
        return STOP
    return CONTINUE


@jit
def finish(dim, material, protocol, stepper, status, t, y, settings, counts, obs):
    """Nothing to add: the rows are written."""
