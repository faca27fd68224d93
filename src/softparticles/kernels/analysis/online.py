"""The studies' observer: each case analysed while it is integrated, no trajectory stored.

Per accepted step (:func:`step`):

* the labels follow the axes (:mod:`.tracking`); a step in which they turn too far is retried
  at half the size, at most ``MAX_TURN_RETRIES`` times in a row;
* signals at the step's middle and end: theta (unwrapped azimuth of axis a), omega1 = b/a,
  omega2 = c/a, mu_int, N1, N2 and ln(a_max/a_min) (:data:`SIGNALS`); their running time
  integrals (Simpson's rule on each step, the midpoint state from the dense output) give window
  means from differences of snapshots, to fourth order in the step size;
* events located on the dense output (:mod:`.events`): half-turns and maxima of theta, each
  stored with a snapshot of the integrals and the signal ranges since the previous one;
* two checkpoints: the start of the final window at ``transient + (t_end - transient)/2``,
  and the start of the current steady interval (the steady test is a range test);
* early termination once the regime is settled (:mod:`.classify`).

At the end (:func:`finish`) the window features are classified and written into the rows of
:data:`FLOAT_FIELDS` and :data:`INT_FIELDS`. A case's result depends only on its own inputs.

The observer's state is one tuple of arrays, :func:`new_state`; its scalars live in the
``ints``/``floats`` vectors at the ``S_*`` slots.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ...codes import (
    REGIME_STEADY,
    REGIME_TREMBLING,
    REGIME_TUMBLING,
    STATUS_OK,
)
from ..math.linalg import copy_matrix, copy_vector, sym_to_frame3
from ..model.flow import velocity_gradient
from ..model.layout import WS_AXES, WS_LOG_AXES, WS_STRAIN_RATE, unpack_stress
from ..model.observables import (
    frame_elevation_roll,
    polarization_lab,
    rheology,
    shape_ratios,
)
from ..model.rhs import rhs
from ..ode.dense import dense_eval
from ..ode.registry import extend_dense
from .classify import MIN_OSCILLATIONS, SUSTAINED, classify
from .events import (
    axis_ratio_rates,
    locate_axis_ratio_extremum,
    locate_theta_level,
    locate_theta_maximum,
    locate_theta_minimum,
    theta_rate_from_eig,
)
from .observer import CONTINUE, RETRY, STOP
from .tracking import follow_labels, new_tracking_workspace, start_labels, turns_in_one_piece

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
_F = {name: i for i, name in enumerate(FLOAT_FIELDS)}
_I = {name: i for i, name in enumerate(INT_FIELDS)}
F_T_STOP = _F["t_stop"]
F_SETTLING = _F["settling_time"]
F_PERIOD = _F["period"]
F_HALF_PERIOD = _F["half_period"]
F_THETA_MEAN = _F["theta_mean"]  # then amp, and the mean/amp of omega1, omega2
F_MU_MEAN = _F["mu_int_mean"]  # then N1, N2
F_WINDOW_START = _F["window_start"]
F_THETA_RATE = _F["theta_rate"]
F_LNASP_RATE = _F["log_aspect_rate"]
F_ASPECT_MAX = _F["aspect_max"]
F_RESIDUAL = _F["steady_residual"]
F_AMP_RATIO = _F["amp_ratio"]
F_MU_FINAL = _F["mu_int_final"]  # then N1, N2
F_OMEGA1_FINAL = _F["omega1_final"]  # then omega2
F_THETA_FINAL = _F["theta_final"]  # then phi, psi
F_TAU_FINAL = _F["tau_aa_final"]  # then bb, cc, ab, ac, bc
I_STATUS = _I["status"]
I_REGIME = _I["regime"]
I_EARLY = _I["early_stop"]
I_HALF = _I["n_half_turns"]
I_OSC = _I["n_oscillations"]
I_STEPS = _I["n_steps"]  # then n_rejected, n_rhs
I_STEPPER = _I["stepper"]

#: The observer's settings vector, in this order (the classification settings of a study).
ANALYSIS_SETTINGS = ("transient", "periods", "steady_tol", "steady_hold", "max_aspect",
                     "min_amplitude", "early_stop")
(A_TRANSIENT, A_PERIODS, A_STEADY_TOL, A_STEADY_HOLD, A_MAX_ASPECT, A_MIN_AMPLITUDE,
 A_EARLY_STOP) = range(len(ANALYSIS_SETTINGS))
#: The observer interface's name for them (``analysis.observer``).
SETTINGS = ANALYSIS_SETTINGS

SIGNALS = ("theta", "omega1", "omega2", "mu_int", "N1", "N2", "ln_aspect")
N_SIG = len(SIGNALS)
S_THETA, S_OMEGA1, S_OMEGA2, S_MU, S_N1, S_N2, S_LNASP = range(N_SIG)
N_RANGE = 3  # signals with a tracked min/max: theta, omega1, omega2
# A step in which the axes turn too far (or swap length order) is retried at half the size, at
# most this many times in a row: an exact crossing of two lengths never resolves.
MAX_TURN_RETRIES = 4
EVENT_CAPACITY = 64
HALF, OSC = 0, 1  # event kinds: half-turns, maxima of theta


# Scalar state: slots of `ints` and `floats`.
S_N_HALF, S_HALF_DIR, S_N_OSC, S_TURN_RETRIES, S_WINDOW_OPEN, S_STRETCHED, S_STOP_EARLY = range(7)
S_REGIME_EARLY = 7
N_INT_STATE = 8
S_STEADY_SINCE, S_LNASP_MAX, S_RATE_PREV, S_RESIDUAL, S_D0_12, S_MAX_LN_ASPECT = range(6)
S_FINAL_WINDOW = 6  # start of the final window
S_RATE1_PREV, S_RATE2_PREV = 7, 8  # rates of ln(b/a), ln(c/a) at the last step's end
N_FLOAT_STATE = 9
#: Slots of the initial frame and log squared axes in the state (written by the batch driver).
STATE_FRAME = 4
STATE_LOG_AXES = 13
#: A signal varying by less than this (relative) over a step is not searched for an extremum.
FLAT = 1e-12


@jit(allocates=True)
def new_state(n):
    """Fresh observer state for an n-dimensional model state, in the order :func:`step` reads.

    All arrays are scratch or set before use.
    """
    return (
        np.empty(n), np.empty(n), np.empty(n), np.empty(n),  # y_mid, y_tmp, yd_tmp, f_tmp
        np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),  # e, e_start, e_tmp
        np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),  # q_save, dp_save, m3
        np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),  # q3, tau, xi
        np.empty(3), np.empty(3), np.empty(3), np.empty(3),  # mu_lab, mu_tmp, mu_save, v3
        np.empty(1), np.empty(3, dtype=np.int64),  # theta, established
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
        np.zeros(N_INT_STATE, dtype=np.int64), np.zeros(N_FLOAT_STATE),  # ints, floats
        new_tracking_workspace(),
    )


@jit
def signals(dim, material, params, q, d_p, y, mu_lab, theta, d0_12, sig, tau, xi):
    """The signals of a state, from the principal axes and ``D^p`` of its right-hand side."""
    polarization_lab(dim, material, params, q, d_p, y, tau, xi)
    sig[S_THETA] = theta
    sig[S_OMEGA1], sig[S_OMEGA2], sig[S_LNASP] = shape_ratios(dim, mu_lab)
    sig[S_MU], sig[S_N1], sig[S_N2] = rheology(dim, xi, d0_12)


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


@jit
def start(dim, material, protocol, params, ws, settings, t_end, y, f, obs):
    """Begin a case: labels, signals and checkpoints at the initial state (RHS just evaluated).

    ``obs`` is ``(state, fout, iout)``: :func:`new_state` and the case's output rows. In the
    state, the frame ``e`` and the log squared axes ``mu_lab`` (``state[4]``, ``state[13]``)
    hold the initial shape in label order. ``settings`` is the observer's settings vector,
    :data:`ANALYSIS_SETTINGS`. The flow must be steady.
    """
    state = obs[0]
    (_, _, _, _, e, _, e_tmp, _, _, m3, _, tau, xi, mu_lab, mu_tmp, _, _, theta, established,
     _, sig_prev, _, cum, _, _, _, _, _, _, _, run_min, run_max, cp_cum, cp_t, cp_theta,
     cp_lnasp, ints, floats, _) = state
    cum.fill(0.0)
    run_min.fill(math.inf)  # rows: HALF, OSC, final window, steady
    run_max.fill(-math.inf)
    cp_t.fill(math.nan)  # checkpoints: final window, steady
    cp_cum.fill(0.0)
    cp_theta.fill(0.0)
    cp_lnasp.fill(0.0)
    established.fill(0)
    ints.fill(0)
    ints[S_REGIME_EARLY] = -1
    # A steady flow (g = 1): the shear rate of mu_int.
    floats[S_D0_12] = 0.5 * (velocity_gradient(params, 1.0, 0, 1)
                             + velocity_gradient(params, 1.0, 1, 0))
    q_rhs, mu_rhs = ws[WS_AXES], ws[WS_LOG_AXES, 0]
    theta[0] = start_labels(dim, e, mu_lab, established, q_rhs, mu_rhs, e_tmp, mu_tmp)
    signals(dim, material, params, q_rhs, ws[WS_STRAIN_RATE], y, mu_lab, theta[0],
            floats[S_D0_12], sig_prev, tau, xi)
    _, floats[S_RATE_PREV] = theta_rate_from_eig(dim, q_rhs, mu_rhs, f, e, theta[0], m3)
    floats[S_RATE1_PREV], floats[S_RATE2_PREV] = axis_ratio_rates(dim, e, m3)
    floats[S_LNASP_MAX] = sig_prev[S_LNASP]
    # Until the final window opens, its checkpoint is t = 0 (a case may stop before).
    cp_theta[0] = sig_prev[S_THETA]
    cp_lnasp[0] = sig_prev[S_LNASP]
    for j in range(N_RANGE):
        run_min[2, j] = sig_prev[j]
        run_max[2, j] = sig_prev[j]
    floats[S_RESIDUAL] = _residual(y, f)
    floats[S_STEADY_SINCE] = math.nan
    transient, _, _, _, max_aspect, _, _ = _analysis_settings(settings)
    floats[S_MAX_LN_ASPECT] = math.log(max_aspect)
    floats[S_FINAL_WINDOW] = (transient + 0.5 * (t_end - transient) if t_end > transient
                              else 0.5 * t_end)


@jit(inline="always")
def _advance(dim, stepper, model, material, params, ws, sws, t, h, one_piece, y, y_new, f_new,
             dense, counts, state):
    """Labels, theta and the signals at the middle and the end of an accepted step.

    ``ws`` holds the decomposition at ``y_new`` from the step's last RHS; it is kept, since the
    midpoint's RHS overwrites it. Returns the rate of theta at the end and whether the dense
    output was raised to full order, and the rates of ln(b/a) and ln(c/a) at the end.
    """
    (y_mid, _, _, f_tmp, e, e_start, _, q_save, dp_save, m3, _, tau, xi, mu_lab, _, mu_save, _,
     theta, established, sig, _, sig_mid, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, floats,
     tws) = state
    q_rhs, mu_rhs, dp_rhs = ws[WS_AXES], ws[WS_LOG_AXES, 0], ws[WS_STRAIN_RATE]
    d0_12 = floats[S_D0_12]
    copy_matrix(q_rhs, q_save)
    copy_vector(mu_rhs, mu_save)
    copy_matrix(dp_rhs, dp_save)
    copy_matrix(e, e_start)
    # DOP853 leaves a Hermite cubic in dense; where the axes still turn fast inside the step
    # (retries exhausted) the label branch depends on the path: take the full-order one.
    refined = False
    if not one_piece:
        refined = extend_dense(stepper, model, params, ws, sws, t, y, y_new, h, dense, counts)
    dense_eval(0.5, h, y, dense, y_mid)
    rhs(model, t + 0.5 * h, y_mid, f_tmp, params, ws)
    counts[2] += 1
    follow_labels(dim, h, y, dense, 0.0, 0.5, e, mu_lab, established, q_rhs, mu_rhs, theta, tws)
    signals(dim, material, params, q_rhs, dp_rhs, y_mid, mu_lab, theta[0], d0_12, sig_mid, tau,
            xi)
    follow_labels(dim, h, y, dense, 0.5, 1.0, e, mu_lab, established, q_save, mu_save, theta,
                  tws)
    signals(dim, material, params, q_save, dp_save, y_new, mu_lab, theta[0], d0_12, sig, tau, xi)
    _, rate = theta_rate_from_eig(dim, q_save, mu_save, f_new, e, theta[0], m3)
    rate1, rate2 = axis_ratio_rates(dim, e, m3)  # m3 holds dPsi/dt at the end
    return rate, refined, rate1, rate2


@jit(inline="always")
def _events(dim, stepper, model, params, ws, sws, t, h, transient, theta_start, rate, refined,
            y, y_new, dense, counts, state):
    """Half-turns and maxima of theta inside the step, located on the dense output.

    For DOP853 the dense output is first raised from the Hermite cubic to its full order (ws is
    not needed any more this step). Returns the step fractions of the half-turn and of the
    maximum recorded in this step (-1 where none) and whether the dense output is raised.
    """
    (_, y_tmp, yd_tmp, _, _, e_start, _, _, _, m3, q3, _, _, _, _, _, v3, theta, _, sig,
     sig_prev, sig_mid, cum, _, ev_t, ev_theta, ev_lnasp, ev_cum, ev_min, ev_max, run_min,
     run_max, _, _, _, _, ints, floats, _) = state
    rate_prev = floats[S_RATE_PREV]
    lvl_start = math.floor((theta_start + 0.5 * math.pi) / math.pi)
    lvl_end = math.floor((theta[0] + 0.5 * math.pi) / math.pi)
    s_half = -1.0
    s_osc = -1.0
    if not refined and (lvl_end != lvl_start or (rate_prev > 0.0 and rate <= 0.0)):
        extend_dense(stepper, model, params, ws, sws, t, y, y_new, h, dense, counts)
        refined = True
    if lvl_end != lvl_start:
        direction = 1 if lvl_end > lvl_start else -1
        level = (max(lvl_start, lvl_end)) * math.pi - 0.5 * math.pi
        s_ev = locate_theta_level(dim, level, h, y, dense, e_start, theta_start, theta[0],
                                  y_tmp, yd_tmp, m3, q3, v3)
        t_ev = t + s_ev * h
        if t_ev >= transient:
            if direction != ints[S_HALF_DIR]:
                ints[S_N_HALF] = 0
                ints[S_HALF_DIR] = direction
            _record_event(HALF, t_ev, s_ev, h, cum, sig_prev, sig_mid, sig, level,
                          ints[S_N_HALF], ev_t, ev_cum, ev_theta, ev_lnasp, ev_min, ev_max,
                          run_min, run_max)
            ints[S_N_HALF] += 1
            s_half = s_ev
    if rate_prev > 0.0 and rate <= 0.0:
        s_ev, th_ev = locate_theta_maximum(dim, h, y, dense, e_start, theta_start, rate_prev,
                                           rate, y_tmp, yd_tmp, m3, q3, v3)
        t_ev = t + s_ev * h
        if t_ev >= transient:
            _record_event(OSC, t_ev, s_ev, h, cum, sig_prev, sig_mid, sig, th_ev, ints[S_N_OSC],
                          ev_t, ev_cum, ev_theta, ev_lnasp, ev_min, ev_max, run_min, run_max)
            ints[S_N_OSC] += 1
            s_osc = s_ev
    return s_half, s_osc, refined


@jit(inline="always")
def _turns(before, after):
    """Whether a rate changes sign between the ends of a step."""
    return (before > 0.0 and after <= 0.0) or (before < 0.0 and after >= 0.0)


@jit(inline="always")
def _any_extremum(dim, rate, rate1, rate2, floats):
    """Whether theta has a minimum or b/a, c/a an extremum inside the step (rates' signs)."""
    return ((floats[S_RATE_PREV] < 0.0 and rate >= 0.0)
            or _turns(floats[S_RATE1_PREV], rate1)
            or (dim == 3 and _turns(floats[S_RATE2_PREV], rate2)))


# Called, not inlined: it runs in a few steps per period, and inlined it would be compiled
# into every step loop.
@jit
def _interior_extremes(dim, stepper, model, params, ws, sws, t, h, s_half, s_osc, refined,
                       theta_start, rate, rate1, rate2, y, y_new, dense, counts, state):
    """Fold the extremes of theta, b/a and c/a inside the step into the signal ranges.

    The step ends are folded in by :func:`_accumulate`; an extremum between them, where the
    signal's rate changes sign, is located on the dense output (raised to full order first for
    DOP853), like theta's maxima. It goes to the range of the event interval it lies in (the
    one a half-turn or maximum in this step closed, or the running one) and to the final
    window's; not to the steady test's range, which stays a test on the step ends. Theta's
    maxima are the oscillation events themselves. A signal that varies by less than
    ``FLAT * (1 + |value|)`` over the step (a steady state, whose rates only jitter) is not
    searched.
    """
    (_, y_tmp, yd_tmp, _, _, e_start, e_tmp, _, _, m3, q3, _, _, _, mu_start, mu_save, v3, _,
     established, sig, sig_prev, sig_mid, _, _, _, _, _, _, ev_min, ev_max, run_min, run_max,
     _, _, _, _, ints, floats, _) = state
    for j in range(N_RANGE if dim == 3 else N_RANGE - 1):
        before = (floats[S_RATE_PREV] if j == S_THETA
                  else (floats[S_RATE1_PREV] if j == S_OMEGA1 else floats[S_RATE2_PREV]))
        after = rate if j == S_THETA else (rate1 if j == S_OMEGA1 else rate2)
        if not _turns(before, after) or (j == S_THETA and before > 0.0):  # maxima: events
            continue
        variation = max(abs(sig_mid[j] - sig_prev[j]), abs(sig[j] - sig_mid[j]))
        if variation <= FLAT * (1.0 + abs(sig_mid[j])):
            continue
        if not refined:
            extend_dense(stepper, model, params, ws, sws, t, y, y_new, h, dense, counts)
            refined = True
        if j == S_THETA:
            s_x, value = locate_theta_minimum(dim, h, y, dense, e_start, theta_start, before,
                                              after, y_tmp, yd_tmp, m3, q3, v3)
        else:
            s_x, value = locate_axis_ratio_extremum(j, dim, h, y, dense, e_start, mu_start,
                                                    established, before, after, y_tmp, yd_tmp,
                                                    m3, q3, v3, e_tmp, mu_save)
        for kind in (HALF, OSC):
            s_ev = s_half if kind == HALF else s_osc
            if 0.0 <= s_ev and s_x < s_ev:  # inside the interval this step's event closed
                slot = ((ints[S_N_HALF] if kind == HALF else ints[S_N_OSC]) - 1
                        ) % EVENT_CAPACITY
                ev_min[kind, slot, j] = min(ev_min[kind, slot, j], value)
                ev_max[kind, slot, j] = max(ev_max[kind, slot, j], value)
            else:
                run_min[kind, j] = min(run_min[kind, j], value)
                run_max[kind, j] = max(run_max[kind, j], value)
        run_min[2, j] = min(run_min[2, j], value)
        run_max[2, j] = max(run_max[2, j], value)


@jit(inline="always")
def _accumulate(dim, h, t_new, t_final_window, steady_tol, y_new, f_new, state):
    """Running integrals and ranges, checkpoints and the steady test at the end of a step."""
    (_, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, sig, sig_prev, sig_mid, cum, _,
     _, _, _, _, _, _, run_min, run_max, cp_cum, cp_t, cp_theta, cp_lnasp, ints, floats,
     _) = state
    for j in range(N_SIG):
        cum[j] += h * (sig_prev[j] + 4.0 * sig_mid[j] + sig[j]) / 6.0
    for row in range(4):
        for j in range(N_RANGE):
            run_min[row, j] = min(run_min[row, j], sig[j])
            run_max[row, j] = max(run_max[row, j], sig[j])
    floats[S_RESIDUAL] = _residual(y_new, f_new)
    floats[S_LNASP_MAX] = max(floats[S_LNASP_MAX], sig[S_LNASP])

    # Checkpoints: start of the final window; start of the current steady interval.
    if ints[S_WINDOW_OPEN] == 0 and t_new >= t_final_window:
        ints[S_WINDOW_OPEN] = 1
        _checkpoint(0, t_new, sig, cum, cp_t, cp_theta, cp_lnasp, cp_cum, run_min, run_max)
    # Steady: theta, omega1, omega2 stay within steady_tol (relative) for steady_hold; a range
    # test, because at small G an explicit stepper jitters at its stability limit and the
    # derivative itself never becomes small.
    drifted = math.isnan(floats[S_STEADY_SINCE])
    for j in range(N_RANGE):
        if dim == 2 and j == S_OMEGA2:
            continue
        lo = min(run_min[3, j], sig[j])
        hi = max(run_max[3, j], sig[j])
        if hi - lo > steady_tol * (1.0 + abs(sig[j])):
            drifted = True
    if drifted:
        floats[S_STEADY_SINCE] = t_new
        _checkpoint(1, t_new, sig, cum, cp_t, cp_theta, cp_lnasp, cp_cum, run_min, run_max)


@jit(inline="always")
def _settled(t, last, settings, state):
    """STOP when the regime is settled (early termination) or the particle stretched away."""
    (_, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, sig, _, _, _, _, _, ev_theta, _,
     _, ev_min, _, _, _, _, _, _, _, ints, floats, _) = state
    transient, periods, _, steady_hold, _, min_amp, early = _analysis_settings(settings)
    if sig[S_LNASP] > floats[S_MAX_LN_ASPECT]:
        ints[S_STRETCHED] = 1
        ints[S_STOP_EARLY] = 0 if last else 1
        return STOP
    if early and t >= transient:
        regime = -1
        steady_since = floats[S_STEADY_SINCE]
        if not math.isnan(steady_since) and t - steady_since >= steady_hold:
            regime = REGIME_STEADY
        elif ints[S_N_HALF] >= 2 * periods + 1:
            regime = REGIME_TUMBLING
        elif ints[S_N_HALF] < 3 and ints[S_N_OSC] >= max(periods + 1, MIN_OSCILLATIONS):
            amp_last, amp_prev = _oscillation_amplitudes(ints[S_N_OSC], ev_theta, ev_min)
            if amp_last >= min_amp and amp_last >= SUSTAINED * amp_prev:
                regime = REGIME_TREMBLING
        if regime >= 0:
            ints[S_REGIME_EARLY] = regime
            ints[S_STOP_EARLY] = 0 if last else 1
            return STOP
    return CONTINUE


@jit
def _analysis_settings(settings):
    """``(transient, periods, steady_tol, steady_hold, max_aspect, min_amplitude, early)``."""
    return (settings[A_TRANSIENT], int(settings[A_PERIODS]), settings[A_STEADY_TOL],
            settings[A_STEADY_HOLD], settings[A_MAX_ASPECT], settings[A_MIN_AMPLITUDE],
            settings[A_EARLY_STOP] != 0.0)


# Inlined into the step loop, with its helpers: a call would pass every array of the state.
@jit(inline="always")
def step(dim, material, protocol, model, stepper, params, ws, sws, settings, t, t_new, h, last, y,
         y_new, f_new, dense, counts, obs):
    """Analyse one accepted step of size h from (t, y) to (t_new, y_new).

    Returns ``RETRY`` (the axes turned too far: redo the step at half the size), ``STOP``
    (settled, or stretched beyond max_aspect) or ``CONTINUE``.
    """
    state = obs[0]
    e, mu_lab, theta, established = state[4], state[13], state[17], state[18]
    sig, sig_prev, ints, floats, tws = state[19], state[20], state[36], state[37], state[38]
    one_piece = turns_in_one_piece(dim, e, mu_lab, established, ws[WS_AXES], ws[WS_LOG_AXES, 0],
                                   tws)
    if ints[S_TURN_RETRIES] < MAX_TURN_RETRIES and not one_piece:
        # The axes turn too far in this step (a near-round passage taken in one large step):
        # events inside it could not be located from the start frame.
        ints[S_TURN_RETRIES] += 1
        return RETRY
    ints[S_TURN_RETRIES] = 0
    transient, _, steady_tol, _, _, _, _ = _analysis_settings(settings)
    theta_start = theta[0]
    copy_vector(mu_lab, state[14])  # the labelled axes at the step's start
    rate, refined, rate1, rate2 = _advance(dim, stepper, model, material, params, ws, sws, t, h,
                                           one_piece, y, y_new, f_new, dense, counts, state)
    s_half, s_osc, refined = _events(dim, stepper, model, params, ws, sws, t, h, transient,
                                     theta_start, rate, refined, y, y_new, dense, counts, state)
    if t_new >= transient and _any_extremum(dim, rate, rate1, rate2, floats):
        _interior_extremes(dim, stepper, model, params, ws, sws, t, h, s_half, s_osc, refined,
                           theta_start, rate, rate1, rate2, y, y_new, dense, counts, state)
    _accumulate(dim, h, t_new, floats[S_FINAL_WINDOW], steady_tol, y_new, f_new, state)
    copy_vector(sig, sig_prev)
    floats[S_RATE_PREV] = rate
    floats[S_RATE1_PREV] = rate1
    floats[S_RATE2_PREV] = rate2
    return _settled(t_new, last, settings, state)


@jit
def _window(n_int_max, steady_held, t, steady_hold, state):
    """Means, rates and ranges of the signals over the analysis window; returns the features.

    The window is the last events of a periodic regime (``2 periods`` half-turns or ``periods``
    oscillations), else the steady interval or the final window. Returns
    ``(w_start, theta_rate, lnasp_rate, period, half_period, settling)``; the means are left in
    ``window_mean`` and the ranges in row 0 of ``run_min``/``run_max``.
    """
    (_, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _, sig_prev, _, cum, window_mean,
     ev_t, ev_theta, ev_lnasp, ev_cum, ev_min, ev_max, run_min, run_max, cp_cum, cp_t,
     cp_theta, cp_lnasp, ints, floats, _) = state
    n_half, n_osc = ints[S_N_HALF], ints[S_N_OSC]
    kind = -1
    n_int = 0
    if not steady_held and n_half >= 3:
        kind = HALF
        n_int = min(2 * n_int_max, n_half - 1)
    elif not steady_held and n_osc >= 2:
        kind = OSC
        n_int = min(n_int_max, n_osc - 1)
    for j in range(N_SIG):
        window_mean[j] = cum[j]
    if kind >= 0:
        count = n_half if kind == HALF else n_osc
        i_last = (count - 1) % EVENT_CAPACITY
        i_first = (count - 1 - n_int) % EVENT_CAPACITY
        w_start = ev_t[kind, i_first]
        span = ev_t[kind, i_last] - w_start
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
        period = span / n_int * (2.0 if kind == HALF else 1.0)
        half_period = span / n_int if kind == HALF else math.nan
        return w_start, theta_rate, lnasp_rate, period, half_period, w_start
    cp = 1 if steady_held else 0
    w_start = cp_t[cp] if (steady_held or ints[S_WINDOW_OPEN] != 0) else 0.0
    span = t - w_start
    for j in range(N_SIG):
        window_mean[j] = (cum[j] - cp_cum[cp, j]) / span if span > 0.0 else sig_prev[j]
    theta_rate = (sig_prev[S_THETA] - cp_theta[cp]) / span if span > 0.0 else 0.0
    lnasp_rate = (sig_prev[S_LNASP] - cp_lnasp[cp]) / span if span > 0.0 else 0.0
    for j in range(N_RANGE):
        run_min[0, j] = run_min[2 + cp, j]
        run_max[0, j] = run_max[2 + cp, j]
    settling = floats[S_STEADY_SINCE] if steady_held else math.nan
    return w_start, theta_rate, lnasp_rate, math.nan, math.nan, settling


@jit
def finish(dim, material, protocol, stepper, status, t, y, settings, counts, obs):
    """Classify the case and write its row of ``FLOAT_FIELDS``/``INT_FIELDS`` into ``obs``."""
    state, fout, iout = obs
    (_, _, _, _, e, _, _, _, _, _, _, tau, xi, _, _, _, _, theta, _, _, sig_prev, _, _,
     window_mean, _, ev_theta, _, _, ev_min, _, run_min, run_max, _, _, _, _, ints,
     floats, _) = state
    _, periods, _, steady_hold, _, min_amp, _ = _analysis_settings(settings)
    steady_since = floats[S_STEADY_SINCE]
    steady_held = (not math.isnan(steady_since)) and (t - steady_since >= steady_hold)
    amp_last = 0.0
    amp_prev = 0.0
    if ints[S_N_OSC] >= 2:
        amp_last, amp_prev = _oscillation_amplitudes(ints[S_N_OSC], ev_theta, ev_min)
    amp_ratio = amp_last / amp_prev if amp_prev > 0.0 else math.nan
    w_start, theta_rate, lnasp_rate, period, half_period, settling = _window(
        periods, steady_held, t, steady_hold, state)
    regime = classify(status == STATUS_OK, ints[S_STRETCHED] != 0, steady_held, ints[S_N_HALF],
                      ints[S_N_OSC], amp_last, amp_ratio if not math.isnan(amp_ratio) else 0.0,
                      lnasp_rate, min_amp)

    fout[F_T_STOP] = t
    fout[F_SETTLING] = settling
    fout[F_PERIOD] = period
    fout[F_HALF_PERIOD] = half_period
    fout[F_WINDOW_START] = w_start
    for j in range(N_RANGE):
        fout[F_THETA_MEAN + 2 * j] = window_mean[j]
        fout[F_THETA_MEAN + 2 * j + 1] = 0.5 * (run_max[0, j] - run_min[0, j])
    if dim == 2:
        fout[F_THETA_MEAN + 4] = math.nan
        fout[F_THETA_MEAN + 5] = math.nan
    for j in range(3):
        fout[F_MU_MEAN + j] = window_mean[S_MU + j]
    fout[F_THETA_RATE] = theta_rate
    fout[F_LNASP_RATE] = lnasp_rate
    fout[F_ASPECT_MAX] = math.exp(floats[S_LNASP_MAX])
    fout[F_RESIDUAL] = floats[S_RESIDUAL]
    fout[F_AMP_RATIO] = amp_ratio
    # Final state (the paper's 11 variables and the rheology).
    for j in range(3):
        fout[F_MU_FINAL + j] = sig_prev[S_MU + j]
    fout[F_OMEGA1_FINAL] = sig_prev[S_OMEGA1]
    fout[F_OMEGA1_FINAL + 1] = sig_prev[S_OMEGA2]
    fout[F_THETA_FINAL] = theta[0]
    fout[F_THETA_FINAL + 1], fout[F_THETA_FINAL + 2] = frame_elevation_roll(dim, e)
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
    iout[I_EARLY] = ints[S_STOP_EARLY]
    iout[I_HALF] = ints[S_N_HALF]
    iout[I_OSC] = ints[S_N_OSC]
    for j in range(3):
        iout[I_STEPS + j] = counts[j]
    iout[I_STEPPER] = stepper
