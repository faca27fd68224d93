"""One trajectory sampled at output times: the kernel behind ``simulate``.

The step loop (:mod:`.loop`) with the sampling observer (:mod:`..analysis.sampler`), compiled
per model variant and stepper like the batch engine's per-case kernels.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..._jit import jit
from ...codes import STATUS_MAX_ASPECT, STATUS_OK
from ..analysis.observer import OBSERVER_SAMPLER
from ..analysis.sampler import N_OBSERVABLES, OBSERVABLES, STRETCHED, new_state
from ..model.layout import n_state, new_workspace
from ..ode.dense import N_DENSE
from ..ode.registry import new_workspace as new_stepper_workspace
from .loop import loop_constants, loop_for

_loop_sampler = loop_for(OBSERVER_SAMPLER)


@functools.cache
def trajectory_kernel(model, stepper):
    """The compiled trajectory kernel of a model variant and a stepper (closure constants).

    Returns
    -------
    numba dispatcher
        ``run(params, y0, e0, mu0, t_out, rtol, atol, h_max, max_steps, h_fixed, y_out,
        frame_out, mu_out, xi_out, theta_out, obs_out, stats, ln_max_aspect,
        max_cpu_seconds) -> status``, see :func:`integrate_trajectory`.
    """
    first, second, dim, material, protocol, stepper = loop_constants(model, stepper)
    n = n_state(dim)

    @jit(allocates=True)
    def run(params, y0, e0, mu0, t_out, rtol, atol, h_max, max_steps, h_fixed, y_out, frame_out,
            mu_out, xi_out, theta_out, obs_out, stats, ln_max_aspect, max_cpu_seconds):
        obs = new_state(n, e0, mu0, t_out, y_out, frame_out, mu_out, xi_out, theta_out, obs_out)
        counts = np.zeros(3, dtype=np.int64)
        settings = np.empty(1)
        settings[0] = ln_max_aspect
        status = _loop_sampler(first, second, dim, material, protocol, stepper, model, params,
                               new_workspace(), new_stepper_workspace(stepper, n), obs, settings,
                               y0.copy(), np.empty(n), np.empty(n), np.empty(n),
                               np.empty((N_DENSE, n)), counts, np.empty(n), np.empty(n),
                               t_out[t_out.shape[0] - 1], rtol, atol, h_max, max_steps,
                               max_cpu_seconds, h_fixed)
        stats[0] = counts[0]
        stats[1] = counts[1]
        stats[2] = counts[2]
        stats[3] = obs[7][0]
        if status == STATUS_OK and obs[STRETCHED][0] != 0:
            status = STATUS_MAX_ASPECT
        return status

    return run


def integrate_trajectory(model, stepper, params, y0, e0, mu0, t_out, rtol, atol, h_max,
                         max_steps, h_fixed, y_out, frame_out, mu_out, xi_out, theta_out, obs_out,
                         stats, max_aspect=math.inf, max_cpu_seconds=math.inf):
    """Integrate from t = 0 to ``t_out[-1]`` and fill one output row per time in ``t_out``.

    Parameters
    ----------
    model, stepper : int
        ``codes.model_code`` and ``codes.STEPPER_*``.
    params : float64[N_PARAMS]
        ``model.params.pack_params``.
    y0 : float64[n]
        Initial state (n = 6 in 2-D, 12 in 3-D; ``model.initial.initial_state``).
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
    obs_out : float64[m, N_OBSERVABLES]
        Outputs (``analysis.sampler.OBSERVABLES``); rows after a failure are left untouched.
    stats : int64[4]
        Output ``(accepted steps, rejected steps, RHS evaluations, rows written)``.
    max_aspect : float
        Stop (status ``max_aspect``) once a_max/a_min exceeds it; ``inf``: never.
    max_cpu_seconds : float
        CPU-time budget (status ``budget``); ``inf``: none.

    Returns
    -------
    int
        ``codes.STATUS_*``.
    """
    return trajectory_kernel(int(model), int(stepper))(
        params, y0, e0, mu0, t_out, float(rtol), float(atol), float(h_max), int(max_steps),
        float(h_fixed), y_out, frame_out, mu_out, xi_out, theta_out, obs_out, stats,
        math.log(max_aspect), float(max_cpu_seconds))


__all__ = ["N_OBSERVABLES", "OBSERVABLES", "integrate_trajectory", "trajectory_kernel"]
