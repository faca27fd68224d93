"""The batch kernel: a ``prange`` over the cases of a chunk, each integrated and classified.

Every case is integrated by the same steppers (Dormand-Prince 8(5,3) or 5(4), or RODAS4 for the
stiff cases at small G) and label tracking as ``simulate``, with online analysis instead of
stored output. :func:`run_batch` picks each case's stepper from the settings and runs the cases
of each stepper through one ``prange`` loop (:func:`parallel_runner`), which calls a per-case
kernel compiled for that dimension and stepper alone (:func:`case_kernel`):

* signals at both ends and the midpoint of every accepted step: theta (unwrapped azimuth of
  axis a), omega1 = b/a, omega2 = c/a, mu_int, N1, N2 and ln(a_max/a_min); their running time
  integrals (Simpson's rule on each step, the midpoint state taken from the dense output) give
  window means from differences of snapshots, to fourth order in the step size;
* events located on the dense output (:mod:`.events`): half-turns and maxima of theta;
* snapshots at events and at two checkpoints (start of the steady interval, start of the final
  window at ``transient + (t_end - transient)/2``).

Results are written into preallocated arrays (``FLOAT_FIELDS``, ``INT_FIELDS``); a case's
result depends only on its own inputs, never on the thread count or the chunk it is in.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
from numba.core import types

from .._jit import jit, jit_parallel
from .classify import (
    MIN_OSCILLATIONS,
    REGIME_STEADY,
    REGIME_TREMBLING,
    REGIME_TUMBLING,
    SUSTAINED,
    classify,
)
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
    STEPPER_RODAS4,
    all_finite,
    initial_step,
    new_controller,
    store_row,
)
from .events import locate_theta_level, locate_theta_maximum, theta_rate_from_eig
from .linalg import copy_matrix, copy_vector, sym_from_frame3, sym_to_frame3
from .model import N_STATE_2D, N_STATE_3D, new_workspace, rhs, unpack_stress
from .rosenbrock import new_rodas_controller, new_rosenbrock_workspace
from .steppers import attempt_stepper, extend_dense
from .tracking import (
    follow_labels,
    new_tracking_workspace,
    start_labels,
    turns_in_one_piece,
)

FLOAT_FIELDS = (
    "t_stop", "settling_time", "period", "half_period", "theta_mean", "theta_amp",
    "omega1_mean", "omega1_amp", "omega2_mean", "omega2_amp", "mu_int_mean", "N1_mean",
    "N2_mean", "window_start", "theta_rate", "log_aspect_rate", "aspect_max", "steady_residual",
    "amp_ratio", "mu_int_final", "N1_final", "N2_final", "omega1_final", "omega2_final",
    "theta_final", "phi_final", "psi_final", "tau_aa_final", "tau_bb_final", "tau_cc_final",
    "tau_ab_final", "tau_ac_final", "tau_bc_final",
)
INT_FIELDS = ("status", "regime", "early_stop", "n_half_turns", "n_oscillations", "n_steps",
              "n_rejected", "n_rhs", "stepper")

# Settings vector layout (see softparticles.engine.settings_vector).
_T_END, _RTOL, _ATOL, _MAX_STEPS, _H_MAX = 0, 1, 2, 3, 4
_TRANSIENT, _PERIODS, _STEADY_TOL, _STEADY_HOLD, _MAX_ASPECT, _MIN_AMP, _EARLY = (
    5, 6, 7, 8, 9, 10, 11)
_METHOD, _STIFF_BELOW_G = 12, 13
N_SETTINGS = 14
# Values of settings[_METHOD], in the order of softparticles.engine.METHODS.
METHOD_DOPRI5, METHOD_RODAS4, METHOD_AUTO, METHOD_DOP853 = 0, 1, 2, 3

# Signals: theta, omega1, omega2, mu_int, N1, N2, ln(aspect).
N_SIG = 7
S_THETA, S_OMEGA1, S_OMEGA2, S_MU, S_N1, S_N2, S_LNASP = 0, 1, 2, 3, 4, 5, 6
N_RANGE = 3  # signals with a tracked min/max: theta, omega1, omega2
# A step in which the axes turn too far (or swap length order) is retried at half the size, at
# most this many times in a row: an exact crossing of two lengths never resolves.
MAX_TURN_RETRIES = 4
EVENT_CAPACITY = 64
HALF, OSC = 0, 1

_F = {name: i for i, name in enumerate(FLOAT_FIELDS)}
_I = {name: i for i, name in enumerate(INT_FIELDS)}
F_T_STOP = _F["t_stop"]
F_SETTLING = _F["settling_time"]
F_PERIOD = _F["period"]
F_HALF_PERIOD = _F["half_period"]
F_THETA_MEAN = _F["theta_mean"]
F_WINDOW_START = _F["window_start"]
F_THETA_RATE = _F["theta_rate"]
F_LNASP_RATE = _F["log_aspect_rate"]
F_ASPECT_MAX = _F["aspect_max"]
F_RESIDUAL = _F["steady_residual"]
F_AMP_RATIO = _F["amp_ratio"]
F_MU_FINAL = _F["mu_int_final"]
F_OMEGA1_FINAL = _F["omega1_final"]
F_THETA_FINAL = _F["theta_final"]
F_TAU_FINAL = _F["tau_aa_final"]
I_STATUS, I_REGIME, I_EARLY, I_HALF, I_OSC, I_STEPS, I_REJ, I_RHS, I_STEPPER = range(9)


@jit
def initial_case_state(dim, aspect_b, aspect_c, theta, phi, psi, y0, e0, mu0):
    """Initial state of a case: unit-volume (unit-area in 2-D) stress-free ellipsoid.

    Semi-axes ``a = (aspect_b aspect_c)^(-1/3)``, ``b = aspect_b a``, ``c = aspect_c a`` in 3-D
    (``a = aspect_b^(-1/2)`` in 2-D); frame ``Rz(theta) Ry(-phi) Rx(psi)``.
    """
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(phi), math.sin(phi)
    cs, ss = math.cos(psi), math.sin(psi)
    # Columns of Rz(theta) @ Ry(-phi) @ Rx(psi).
    e0[0, 0] = ct * cp
    e0[1, 0] = st * cp
    e0[2, 0] = sp
    e0[0, 1] = -ct * sp * ss - st * cs
    e0[1, 1] = -st * sp * ss + ct * cs
    e0[2, 1] = cp * ss
    e0[0, 2] = -ct * sp * cs + st * ss
    e0[1, 2] = -st * sp * cs - ct * ss
    e0[2, 2] = cp * cs
    if dim == 2:
        la = -0.5 * math.log(aspect_b)
        mu0[0] = 2.0 * la
        mu0[1] = 2.0 * (la + math.log(aspect_b))
        mu0[2] = 0.0
    else:
        la = -math.log(aspect_b * aspect_c) / 3.0
        mu0[0] = 2.0 * la
        mu0[1] = 2.0 * (la + math.log(aspect_b))
        mu0[2] = 2.0 * (la + math.log(aspect_c))
    # Psi = E diag(mu) E^T, tau = 0.
    for i in range(y0.shape[0]):
        y0[i] = 0.0
    if dim == 2:
        for c in range(2):
            y0[0] += e0[0, c] * e0[0, c] * mu0[c]
            y0[1] += e0[1, c] * e0[1, c] * mu0[c]
            y0[2] += e0[0, c] * e0[1, c] * mu0[c]
    else:
        for c in range(3):
            y0[0] += e0[0, c] * e0[0, c] * mu0[c]
            y0[1] += e0[1, c] * e0[1, c] * mu0[c]
            y0[2] += e0[2, c] * e0[2, c] * mu0[c]
            y0[3] += e0[0, c] * e0[1, c] * mu0[c]
            y0[4] += e0[0, c] * e0[2, c] * mu0[c]
            y0[5] += e0[1, c] * e0[2, c] * mu0[c]


@jit
def _signals(dim, q, d_p, y, mu_lab, theta, d0_12, sig, tau, xi):
    """Signals at a state whose RHS has just been evaluated (principal axes q, D^p there)."""
    sym_from_frame3(q, d_p, xi)  # D^p in the lab frame
    unpack_stress(dim, y, tau)
    for r in range(3):
        for c in range(3):
            xi[r, c] = tau[r, c] - 2.0 * xi[r, c]  # (3.18)
    sig[S_THETA] = theta
    sig[S_OMEGA1] = math.exp(0.5 * (mu_lab[1] - mu_lab[0]))
    sig[S_OMEGA2] = math.exp(0.5 * (mu_lab[2] - mu_lab[0])) if dim == 3 else math.nan
    sig[S_MU] = xi[0, 1] / (2.0 * d0_12) if d0_12 != 0.0 else math.nan
    sig[S_N1] = xi[0, 0] - xi[1, 1]
    sig[S_N2] = xi[1, 1] - xi[2, 2] if dim == 3 else math.nan
    hi = max(mu_lab[0], mu_lab[1])
    lo = min(mu_lab[0], mu_lab[1])
    if dim == 3:
        hi = max(hi, mu_lab[2])
        lo = min(lo, mu_lab[2])
    sig[S_LNASP] = 0.5 * (hi - lo)


@jit
def _residual(y, f):
    """Scaled size of the time derivative, ``max_i |f_i| / (1 + |y_i|)``."""
    r = 0.0
    for i in range(y.shape[0]):
        r = max(r, abs(f[i]) / (1.0 + abs(y[i])))
    return r


@jit
def _quadratic_through(a, m, b, s):
    """Value at ``s`` and integral over ``[0, s]`` of the parabola with q(0)=a, q(1/2)=m, q(1)=b.

    At ``s = 1`` the integral is Simpson's ``(a + 4 m + b) / 6``.
    """
    c1 = -3.0 * a + 4.0 * m - b
    c2 = 2.0 * a - 4.0 * m + 2.0 * b
    return a + s * (c1 + s * c2), s * (a + s * (0.5 * c1 + s * c2 / 3.0))


@jit
def _record_event(kind, t_ev, s, h, cum, sig_prev, sig_mid, sig, theta_ev, count, ev_t, ev_cum,
                  ev_theta, ev_lnasp, ev_min, ev_max, run_min, run_max):
    """Store an event in its ring buffer with the range of the signals since the last one.

    The event lies at fraction ``s`` of the current step of size ``h``: the running integrals
    and ln(aspect) there come from the parabola through the signals at the step's start, middle
    and end (``sig_prev``, ``sig_mid``, ``sig``), the partial-step form of Simpson's rule.
    """
    slot = count % EVENT_CAPACITY
    ev_t[kind, slot] = t_ev
    ev_theta[kind, slot] = theta_ev
    ev_lnasp[kind, slot], _ = _quadratic_through(sig_prev[S_LNASP], sig_mid[S_LNASP],
                                                 sig[S_LNASP], s)
    for j in range(N_SIG):
        _, part = _quadratic_through(sig_prev[j], sig_mid[j], sig[j], s)
        ev_cum[kind, slot, j] = cum[j] + h * part
    for j in range(N_RANGE):
        lo = run_min[kind, j]
        hi = run_max[kind, j]
        if j == S_THETA:  # the event's own theta belongs to the interval it closes
            lo = min(lo, theta_ev)
            hi = max(hi, theta_ev)
        ev_min[kind, slot, j] = lo
        ev_max[kind, slot, j] = hi
        run_min[kind, j] = math.inf
        run_max[kind, j] = -math.inf
    # ... and to the one it opens.
    run_min[kind, S_THETA] = theta_ev
    run_max[kind, S_THETA] = theta_ev


@jit
def _checkpoint(cp, t, sig, cum, cp_t, cp_theta, cp_lnasp, cp_cum, run_min, run_max):
    """Snapshot the running integrals at ``t`` as checkpoint ``cp``.

    ``cp`` is 0 for the start of the final window, 1 for the start of the steady interval; the
    signal range of that window (row ``2 + cp`` of run_min/run_max) restarts at ``sig``.
    """
    cp_t[cp] = t
    cp_theta[cp] = sig[S_THETA]
    cp_lnasp[cp] = sig[S_LNASP]
    for j in range(N_SIG):
        cp_cum[cp, j] = cum[j]
    for j in range(N_RANGE):
        run_min[2 + cp, j] = sig[j]
        run_max[2 + cp, j] = sig[j]


@jit
def _oscillation_amplitudes(count, ev_theta, ev_min):
    """Amplitudes of the last two theta oscillations (between successive maxima)."""
    last = (count - 1) % EVENT_CAPACITY
    prev = (count - 2) % EVENT_CAPACITY
    amp_last = 0.5 * (max(ev_theta[OSC, last], ev_theta[OSC, prev]) - ev_min[OSC, last, 0])
    if count >= 3:
        prev2 = (count - 3) % EVENT_CAPACITY
        amp_prev = 0.5 * (max(ev_theta[OSC, prev], ev_theta[OSC, prev2]) - ev_min[OSC, prev, 0])
    else:
        amp_prev = amp_last
    return amp_last, amp_prev


@jit(allocates=True)
def _new_case_arrays(n):
    """Uninitialised per-case arrays of :func:`integrate_case`, in the order it unpacks them.

    All are scratch or set before use, so two of the same type may trade places harmlessly.
    """
    return (
        np.empty((N_STAGES_EXTENDED, n)),  # k: DOP853's stages; DOPRI5 uses the first 7 rows
        np.empty((N_DENSE, n)),  # dense
        np.empty(n), np.empty(n), np.empty(n), np.empty(n),  # y, y_new, y_tmp, yd_tmp
        np.empty(n), np.empty(n), np.empty(n), np.empty(n),  # f_tmp, f_new, f_cur, y_mid
        np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),  # e, e_start, e_tmp
        np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),  # q_save, dp_save, m3
        np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),  # q3, tau, xi
        np.empty(3), np.empty(3), np.empty(3), np.empty(3),  # mu_lab, mu_tmp, mu_save, v3
        np.empty(1),  # theta
        np.empty(N_SIG), np.empty(N_SIG), np.empty(N_SIG),  # sig, sig_prev, sig_mid
        np.empty(N_SIG), np.empty(N_SIG),  # cum, window_mean
        np.empty((2, EVENT_CAPACITY)), np.empty((2, EVENT_CAPACITY)),  # ev_t, ev_theta
        np.empty((2, EVENT_CAPACITY)),  # ev_lnasp
        np.empty((2, EVENT_CAPACITY, N_SIG)),  # ev_cum
        np.empty((2, EVENT_CAPACITY, N_RANGE)),  # ev_min
        np.empty((2, EVENT_CAPACITY, N_RANGE)),  # ev_max
        np.empty((4, N_RANGE)), np.empty((4, N_RANGE)),  # run_min, run_max
        np.empty((2, N_SIG)),  # cp_cum
        np.empty(2), np.empty(2), np.empty(2),  # cp_t, cp_theta, cp_lnasp
        np.empty(3, dtype=np.int64),  # established
    )


@jit
def integrate_case(dim, stepper, g, aspect_b, aspect_c, theta0, phi0, psi0, l0, settings, fout,
                   iout, ws, tws, rws, rcontrol, controller, arrays):
    """Integrate and classify one case, writing ``FLOAT_FIELDS``/``INT_FIELDS`` into the rows.

    Parameters
    ----------
    dim : int
    stepper : int
        ``STEPPER_DOP853``, ``STEPPER_DOPRI5`` or ``STEPPER_RODAS4``; as a literal, only that
        stepper's code is compiled (:mod:`.steppers`). ``settings`` method and stiff_below_G
        are not read here: :func:`run_batch` has applied them.
    g, aspect_b, aspect_c, theta0, phi0, psi0 : float
        Case inputs (angles in radians).
    l0 : float64[3, 3]
        Velocity gradient.
    settings : float64[N_SETTINGS]
        See ``softparticles.engine.settings_vector``.
    fout : float64[len(FLOAT_FIELDS)]
    iout : int64[len(INT_FIELDS)]
    ws, tws, rws, rcontrol, controller, arrays
        Scratch, fresh for each case (the controllers start from their zeroed state):
        ``new_workspace()``, ``new_tracking_workspace()``, ``new_rosenbrock_workspace(n)``,
        ``new_rodas_controller()``, ``new_controller()``, ``_new_case_arrays(n)`` with n = 6
        in 2-D, 12 in 3-D. Nothing here allocates, so it compiles without reference counting:
        its many array arguments then cost nothing per call of the inlined steppers.
    """
    t_end = settings[_T_END]
    rtol = settings[_RTOL]
    atol = settings[_ATOL]
    max_steps = settings[_MAX_STEPS]
    h_max = settings[_H_MAX]
    transient = settings[_TRANSIENT]
    periods = int(settings[_PERIODS])
    steady_tol = settings[_STEADY_TOL]
    steady_hold = settings[_STEADY_HOLD]
    max_ln_aspect = math.log(settings[_MAX_ASPECT])
    min_amp = settings[_MIN_AMP]
    early = settings[_EARLY] != 0.0
    eighth = stepper == STEPPER_DOP853
    t_final_window = transient + 0.5 * (t_end - transient) if t_end > transient else 0.5 * t_end
    two_over_g = 2.0 / g
    d0_12 = 0.5 * (l0[0, 1] + l0[1, 0])

    (k, dense, y, y_new, y_tmp, yd_tmp, f_tmp, f_new, f_cur, y_mid, e, e_start, e_tmp, q_save,
     dp_save, m3, q3, tau, xi, mu_lab, mu_tmp, mu_save, v3, theta, sig, sig_prev, sig_mid, cum,
     window_mean, ev_t, ev_theta, ev_lnasp, ev_cum, ev_min, ev_max, run_min, run_max, cp_cum,
     cp_t, cp_theta, cp_lnasp, established) = arrays
    control, counts = controller
    # The principal axes, log squared axes and D^p of the last RHS evaluation.
    q_rhs, mu_rhs, dp_rhs = ws[0], ws[1, 0], ws[2]
    cum.fill(0.0)
    run_min.fill(math.inf)  # rows: HALF, OSC, final window, steady
    run_max.fill(-math.inf)
    cp_t.fill(math.nan)  # checkpoints: final window, steady
    cp_cum.fill(0.0)
    cp_theta.fill(0.0)
    cp_lnasp.fill(0.0)
    established.fill(0)

    initial_case_state(dim, aspect_b, aspect_c, theta0, phi0, psi0, y, e, mu_lab)
    rhs(dim, y, f_cur, l0, two_over_g, 0, ws)
    store_row(f_cur, k, 0)
    theta[0] = start_labels(dim, e, mu_lab, established, q_rhs, mu_rhs, e_tmp, mu_tmp)
    _signals(dim, q_rhs, dp_rhs, y, mu_lab, theta[0], d0_12, sig_prev, tau, xi)
    _, rate_prev = theta_rate_from_eig(dim, q_rhs, mu_rhs, f_cur, e, theta[0], m3)
    lnasp_max = sig_prev[S_LNASP]
    # Until the final window opens, its checkpoint is t = 0 (a case may stop before).
    cp_theta[0] = sig_prev[S_THETA]
    cp_lnasp[0] = sig_prev[S_LNASP]
    for j in range(N_RANGE):
        run_min[2, j] = sig_prev[j]
        run_max[2, j] = sig_prev[j]
    final_window_open = False

    counts[2] = 1  # f(y0)
    h = initial_step(dim, l0, two_over_g, 0, ws, y, f_cur, t_end, rtol, atol, y_tmp, f_tmp,
                     8 if eighth else 5)
    counts[2] += 1
    t = 0.0
    status = STATUS_SUCCESS
    n_half = 0
    half_dir = 0
    n_osc = 0
    residual = _residual(y, f_cur)
    steady_since = math.nan
    stretched = False
    stop_early = False
    regime_early = -1
    turn_retries = 0

    while t < t_end:
        if counts[0] + counts[1] >= max_steps:
            status = STATUS_MAX_STEPS
            break
        code, h, h_next, last = attempt_stepper(
            stepper, dim, l0, two_over_g, 0, ws, y, f_cur, k, rws, y_new, y_tmp, f_new, dense, t,
            t_end, h, h_max, 0.0, rtol, atol, control, rcontrol, counts)
        if code == STEP_REJECTED:
            h = h_next
            continue
        if code != STEP_ACCEPTED:
            status = code
            break
        one_piece = turns_in_one_piece(dim, e, mu_lab, established, q_rhs, mu_rhs, tws)
        if turn_retries < MAX_TURN_RETRIES and not one_piece:
            # The axes turn too far in this step (a near-round passage taken in one large
            # step): events inside it could not be located from the start frame. Retry.
            turn_retries += 1
            counts[0] -= 1
            counts[1] += 1
            h = 0.5 * h
            continue
        turn_retries = 0
        t_new = t_end if last else t + h

        # Labels, theta and the signals at the middle and the end of the step. ws holds the
        # decomposition at y_new from the step's last RHS; keep it, the midpoint's overwrites it.
        copy_matrix(q_rhs, q_save)
        copy_vector(mu_rhs, mu_save)
        copy_matrix(dp_rhs, dp_save)
        copy_matrix(e, e_start)
        theta_start = theta[0]
        # DOP853 leaves a Hermite cubic in dense; where the axes still turn fast inside the
        # step (retries exhausted) the label branch depends on the path: take the 7th-order one.
        refined = False
        if not one_piece:
            refined = extend_dense(stepper, dim, l0, two_over_g, 0, ws, y, y_new, h, k, y_tmp,
                                   f_tmp, dense, counts)
        dense_eval(0.5, h, y, dense, y_mid)
        rhs(dim, y_mid, f_tmp, l0, two_over_g, 0, ws)
        counts[2] += 1
        follow_labels(dim, h, y, dense, 0.0, 0.5, e, mu_lab, established, q_rhs, mu_rhs, theta,
                      tws)
        _signals(dim, q_rhs, dp_rhs, y_mid, mu_lab, theta[0], d0_12, sig_mid, tau, xi)
        follow_labels(dim, h, y, dense, 0.5, 1.0, e, mu_lab, established, q_save, mu_save, theta,
                      tws)
        _signals(dim, q_save, dp_save, y_new, mu_lab, theta[0], d0_12, sig, tau, xi)
        _, rate = theta_rate_from_eig(dim, q_save, mu_save, f_new, e, theta[0], m3)

        # Events inside the step, located on the dense output (for DOP853 upgraded from the
        # Hermite cubic to its 7th-order extension first; ws is not needed any more this step).
        lvl_start = math.floor((theta_start + 0.5 * math.pi) / math.pi)
        lvl_end = math.floor((theta[0] + 0.5 * math.pi) / math.pi)
        if not refined and (lvl_end != lvl_start or (rate_prev > 0.0 and rate <= 0.0)):
            extend_dense(stepper, dim, l0, two_over_g, 0, ws, y, y_new, h, k, y_tmp, f_tmp,
                         dense, counts)
        if lvl_end != lvl_start:
            direction = 1 if lvl_end > lvl_start else -1
            level = (max(lvl_start, lvl_end)) * math.pi - 0.5 * math.pi
            s_ev = locate_theta_level(dim, level, h, y, dense, e_start, theta_start, theta[0],
                                      y_tmp, yd_tmp, m3, q3, v3)
            t_ev = t + s_ev * h
            if t_ev >= transient:
                if direction != half_dir:
                    n_half = 0
                    half_dir = direction
                _record_event(HALF, t_ev, s_ev, h, cum, sig_prev, sig_mid, sig, level, n_half,
                              ev_t, ev_cum, ev_theta, ev_lnasp, ev_min, ev_max, run_min, run_max)
                n_half += 1
        if rate_prev > 0.0 and rate <= 0.0:
            s_ev, th_ev = locate_theta_maximum(dim, h, y, dense, e_start, theta_start, rate_prev,
                                               rate, y_tmp, yd_tmp, m3, q3, v3)
            t_ev = t + s_ev * h
            if t_ev >= transient:
                _record_event(OSC, t_ev, s_ev, h, cum, sig_prev, sig_mid, sig, th_ev, n_osc,
                              ev_t, ev_cum, ev_theta, ev_lnasp, ev_min, ev_max, run_min, run_max)
                n_osc += 1

        # Running integrals and ranges.
        for j in range(N_SIG):
            cum[j] += h * (sig_prev[j] + 4.0 * sig_mid[j] + sig[j]) / 6.0
        for row in range(4):
            for j in range(N_RANGE):
                run_min[row, j] = min(run_min[row, j], sig[j])
                run_max[row, j] = max(run_max[row, j], sig[j])
        residual = _residual(y_new, f_new)
        lnasp_max = max(lnasp_max, sig[S_LNASP])

        # Checkpoints: start of the final window; start of the current steady interval.
        if not final_window_open and t_new >= t_final_window:
            final_window_open = True
            _checkpoint(0, t_new, sig, cum, cp_t, cp_theta, cp_lnasp, cp_cum, run_min, run_max)
        # Steady: theta, omega1, omega2 stay within steady_tol (relative) for steady_hold;
        # a range test, because at small G an explicit stepper jitters at its stability limit
        # and the derivative itself never becomes small.
        drifted = math.isnan(steady_since)
        for j in range(N_RANGE):
            if dim == 2 and j == S_OMEGA2:
                continue
            lo = min(run_min[3, j], sig[j])
            hi = max(run_max[3, j], sig[j])
            if hi - lo > steady_tol * (1.0 + abs(sig[j])):
                drifted = True
        if drifted:
            steady_since = t_new
            _checkpoint(1, t_new, sig, cum, cp_t, cp_theta, cp_lnasp, cp_cum, run_min, run_max)

        copy_vector(y_new, y)
        copy_vector(f_new, f_cur)
        store_row(f_new, k, 0)
        t = t_new
        copy_vector(sig, sig_prev)
        rate_prev = rate
        h = h_next

        # Stop as soon as the regime is settled.
        if sig[S_LNASP] > max_ln_aspect:
            stretched = True
            stop_early = not last
            break
        if early and t >= transient:
            if not math.isnan(steady_since) and t - steady_since >= steady_hold:
                regime_early = REGIME_STEADY
            elif n_half >= 2 * periods + 1:
                regime_early = REGIME_TUMBLING
            elif n_half < 3 and n_osc >= max(periods + 1, MIN_OSCILLATIONS):
                amp_last, amp_prev = _oscillation_amplitudes(n_osc, ev_theta, ev_min)
                if amp_last >= min_amp and amp_last >= SUSTAINED * amp_prev:
                    regime_early = REGIME_TREMBLING
            if regime_early >= 0:
                stop_early = not last
                break

    if status == STATUS_SUCCESS and not all_finite(y):
        status = STATUS_NON_FINITE

    # Features of the analysis window.
    steady_held = (not math.isnan(steady_since)) and (t - steady_since >= steady_hold)
    amp_last = 0.0
    amp_prev = 0.0
    if n_osc >= 2:
        amp_last, amp_prev = _oscillation_amplitudes(n_osc, ev_theta, ev_min)
    amp_ratio = amp_last / amp_prev if amp_prev > 0.0 else math.nan

    # Window: events for periodic regimes, checkpoints otherwise.
    kind = -1
    n_int = 0
    if not steady_held and n_half >= 3:
        kind = HALF
        n_int = min(2 * periods, n_half - 1)
    elif not steady_held and n_osc >= 2:
        kind = OSC
        n_int = min(periods, n_osc - 1)
    for j in range(N_SIG):
        window_mean[j] = cum[j]
    if kind >= 0:
        count = n_half if kind == HALF else n_osc
        i_last = (count - 1) % EVENT_CAPACITY
        i_first = (count - 1 - n_int) % EVENT_CAPACITY
        w_start = ev_t[kind, i_first]
        w_end = ev_t[kind, i_last]
        span = w_end - w_start
        for j in range(N_SIG):
            window_mean[j] = (ev_cum[kind, i_last, j] - ev_cum[kind, i_first, j]) / span
        theta_rate = (ev_theta[kind, i_last] - ev_theta[kind, i_first]) / span
        lnasp_rate = (ev_lnasp[kind, i_last] - ev_lnasp[kind, i_first]) / span
        for j in range(N_RANGE):
            lo = math.inf
            hi = -math.inf
            for back in range(n_int):
                slot = (count - 1 - back) % EVENT_CAPACITY
                lo = min(lo, ev_min[kind, slot, j])
                hi = max(hi, ev_max[kind, slot, j])
            run_min[0, j] = lo
            run_max[0, j] = hi
        fout[F_PERIOD] = span / n_int * (2.0 if kind == HALF else 1.0)
        fout[F_HALF_PERIOD] = span / n_int if kind == HALF else math.nan
        fout[F_SETTLING] = w_start
    else:
        cp = 1 if steady_held else 0
        w_start = cp_t[cp] if (steady_held or final_window_open) else 0.0
        span = t - w_start
        for j in range(N_SIG):
            window_mean[j] = (cum[j] - cp_cum[cp, j]) / span if span > 0.0 else sig_prev[j]
        theta_rate = (sig_prev[S_THETA] - cp_theta[cp]) / span if span > 0.0 else 0.0
        lnasp_rate = (sig_prev[S_LNASP] - cp_lnasp[cp]) / span if span > 0.0 else 0.0
        for j in range(N_RANGE):
            run_min[0, j] = run_min[2 + cp, j]
            run_max[0, j] = run_max[2 + cp, j]
        fout[F_PERIOD] = math.nan
        fout[F_HALF_PERIOD] = math.nan
        fout[F_SETTLING] = steady_since if steady_held else math.nan

    regime = classify(status == STATUS_SUCCESS, stretched, steady_held, n_half, n_osc, amp_last,
                      amp_ratio if not math.isnan(amp_ratio) else 0.0, lnasp_rate, min_amp)

    fout[F_T_STOP] = t
    fout[F_WINDOW_START] = w_start
    for j in range(N_RANGE):
        fout[F_THETA_MEAN + 2 * j] = window_mean[j]
        fout[F_THETA_MEAN + 2 * j + 1] = 0.5 * (run_max[0, j] - run_min[0, j])
    if dim == 2:
        fout[F_THETA_MEAN + 4] = math.nan
        fout[F_THETA_MEAN + 5] = math.nan
    for j in range(3):
        fout[F_THETA_MEAN + 6 + j] = window_mean[S_MU + j]
    fout[F_THETA_RATE] = theta_rate
    fout[F_LNASP_RATE] = lnasp_rate
    fout[F_ASPECT_MAX] = math.exp(lnasp_max)
    fout[F_RESIDUAL] = residual
    fout[F_AMP_RATIO] = amp_ratio
    # Final state (the paper's 11 variables and the rheology).
    for j in range(3):
        fout[F_MU_FINAL + j] = sig_prev[S_MU + j]
    fout[F_OMEGA1_FINAL] = sig_prev[S_OMEGA1]
    fout[F_OMEGA1_FINAL + 1] = sig_prev[S_OMEGA2]
    fout[F_THETA_FINAL] = theta[0]
    fout[F_THETA_FINAL + 1] = math.asin(max(-1.0, min(1.0, e[2, 0]))) if dim == 3 else math.nan
    fout[F_THETA_FINAL + 2] = math.atan2(e[2, 1], e[2, 2]) if dim == 3 else math.nan
    unpack_stress(dim, y, tau)
    sym_to_frame3(e, tau, xi)
    fout[F_TAU_FINAL] = xi[0, 0]
    fout[F_TAU_FINAL + 1] = xi[1, 1]
    fout[F_TAU_FINAL + 2] = xi[2, 2] if dim == 3 else math.nan
    fout[F_TAU_FINAL + 3] = xi[0, 1]
    fout[F_TAU_FINAL + 4] = xi[0, 2] if dim == 3 else math.nan
    fout[F_TAU_FINAL + 5] = xi[1, 2] if dim == 3 else math.nan

    iout[I_STATUS] = status
    iout[I_REGIME] = regime
    iout[I_EARLY] = 1 if stop_early else 0
    iout[I_HALF] = n_half
    iout[I_OSC] = n_osc
    iout[I_STEPS] = counts[0]
    iout[I_REJ] = counts[1]
    iout[I_RHS] = counts[2]
    iout[I_STEPPER] = stepper


# The prange loop reaches the per-case kernel through a function pointer (numba's first-class
# function type), so its module does not contain integrate_case. numba links, re-optimises and
# re-emits the whole module of a callee at every level of the call tree, and a prange adds
# three levels (the parfor gufunc and its two wrappers): measured, a cold 2-D or 3-D batch
# kernel took 25-27 s with integrate_case linked into the prange kernel, 20-21 s this way
# (two alternating runs each), with bit-identical results and the same throughput. The one
# loop then serves every dimension and stepper, and each (dim, stepper) pair has its own
# small per-case kernel, a closure in which both are compile-time constants.
CASE_SIGNATURE = types.void(types.float64, types.float64, types.float64, types.float64,
                            types.float64, types.float64, types.float64[:, ::1],
                            types.float64[::1], types.float64[::1], types.int64[::1])


@functools.cache
def case_kernel(dim, stepper):
    """The compiled kernel that allocates the scratch of one case and integrates it.

    ``dim`` and ``stepper`` are constants of the closure, so :func:`integrate_case` is typed
    with literal values and compiles only that dimension's and that stepper's code. numba's
    cache keys a closure by its cell values: each pair is cached on its own.

    Returns
    -------
    numba dispatcher
        Called as ``run_case(g, aspect_b, aspect_c, theta0, phi0, psi0, l0, settings, fout,
        iout)`` with the types of ``CASE_SIGNATURE`` (the arguments of :func:`integrate_case`).
    """
    n = N_STATE_2D if dim == 2 else N_STATE_3D

    @jit(allocates=True)
    def run_case(g, aspect_b, aspect_c, theta0, phi0, psi0, l0, settings, fout, iout):
        integrate_case(dim, stepper, g, aspect_b, aspect_c, theta0, phi0, psi0, l0, settings,
                       fout, iout, new_workspace(), new_tracking_workspace(),
                       new_rosenbrock_workspace(n), new_rodas_controller(), new_controller(),
                       _new_case_arrays(n))

    return run_case


def _run_cases(case, g, aspect_b, aspect_c, angles, l0, settings, fout, iout):
    """Call ``case`` on every row, in parallel; the body of :func:`parallel_runner`."""
    for i in numba.prange(g.shape[0]):
        case(g[i], aspect_b[i], aspect_c[i], angles[i, 0], angles[i, 1], angles[i, 2], l0[i],
             settings, fout[i], iout[i])


@functools.cache
def parallel_runner():
    """The ``prange`` loop over a chunk's cases, compiled on first use (not at import).

    Returns
    -------
    numba dispatcher
        ``runner(case, g, aspect_b, aspect_c, angles, l0, settings, fout, iout)`` with ``case``
        from :func:`case_kernel` and the arrays of :func:`run_batch` (``angles`` float64[n, 3],
        ``l0`` float64[n, 3, 3], ``fout``/``iout`` its output rows), all C-contiguous.
    """
    signature = types.void(types.FunctionType(CASE_SIGNATURE), types.float64[::1],
                           types.float64[::1], types.float64[::1], types.float64[:, ::1],
                           types.float64[:, :, ::1], types.float64[::1], types.float64[:, ::1],
                           types.int64[:, ::1])
    return jit_parallel(_run_cases, signature=signature)


def case_steppers(g, settings):
    """The stepper code of each case: ``settings``' method, with stiff_below_G for "auto".

    Parameters
    ----------
    g : float64[n]
    settings : float64[N_SETTINGS]

    Returns
    -------
    int64[n]
    """
    method = int(settings[_METHOD])
    explicit = STEPPER_DOPRI5 if method == METHOD_DOPRI5 else STEPPER_DOP853
    steppers = np.full(len(g), STEPPER_RODAS4 if method == METHOD_RODAS4 else explicit)
    if method == METHOD_AUTO:
        steppers[np.asarray(g) < settings[_STIFF_BELOW_G]] = STEPPER_RODAS4
    return steppers


def run_batch(dim, g, aspect_b, aspect_c, angles, l0, settings, threads=None):
    """Run a chunk of cases in parallel.

    The cases of each stepper (:func:`case_steppers`) go through the kernel compiled for it; a
    case's result does not depend on which others share its chunk.

    Parameters
    ----------
    dim : int
    g, aspect_b, aspect_c : float64[n]
    angles : float64[n, 3]
        theta0, phi0, psi0 in radians.
    l0 : float64[n, 3, 3]
    settings : float64[N_SETTINGS]
    threads : int, optional
        numba threads for this call; the previous setting is restored afterwards.

    Returns
    -------
    floats : float64[n, len(FLOAT_FIELDS)]
    ints : int64[n, len(INT_FIELDS)]
    """
    n = len(g)
    fout = np.full((n, len(FLOAT_FIELDS)), np.nan)
    iout = np.zeros((n, len(INT_FIELDS)), dtype=np.int64)
    inputs = tuple(np.asarray(x, dtype=np.float64) for x in (g, aspect_b, aspect_c, angles, l0))
    settings = np.array(settings, dtype=np.float64, order="C")
    steppers = case_steppers(inputs[0], settings)
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(int(threads))
    # Cases differ in cost by orders of magnitude: hand them out one at a time.
    previous_chunk = numba.set_parallel_chunksize(1)
    try:
        for stepper in np.unique(steppers):
            # Each stepper's cases as fresh (writable, contiguous) copies: the runner is compiled
            # for exactly these array types (pandas hands out read-only ones).
            picked = np.flatnonzero(steppers == stepper)
            f_part, i_part = fout[picked], iout[picked]
            parallel_runner()(case_kernel(int(dim), int(stepper)),
                              *(x[picked] for x in inputs), settings, f_part, i_part)
            fout[picked] = f_part
            iout[picked] = i_part
    finally:
        numba.set_parallel_chunksize(previous_chunk)
        numba.set_num_threads(previous)
    return fout, iout


__all__ = ["FLOAT_FIELDS", "INT_FIELDS", "case_kernel", "case_steppers", "integrate_case",
           "parallel_runner", "run_batch"]
