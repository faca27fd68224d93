"""The one step loop: every integration, ``simulate``'s and the studies', runs through it.

:func:`integrate` is specialised at compile time for a (stepper, observer, model variant)
triple, all three compile-time constants: the stepper's attempt (:mod:`..ode.registry`), the
observer's start/step/finish (:mod:`..analysis.observer`) and the model's right-hand side
(:mod:`..model.rhs`) are each compiled for exactly that choice. The flow protocol of the
variant decides where steps end, how long they may be and which autonomous variants the
stepper integrates (:mod:`..model.flow`); for the steady protocol none of this changes a step.
"""

from __future__ import annotations

import importlib

from ..._jit import forwarding, jit, specialise_on_literal
from ...codes import STATUS_BUDGET, STATUS_MAX_STEPS, STATUS_NON_FINITE, STATUS_OK, model_parts
from ..analysis.observer import OBSERVERS, RETRY, STOP
from ..math.linalg import EPS, copy_vector
from ..model.flow import phase_models, protocol_breakpoint, protocol_max_step
from ..model.limits import failure_cause
from ..model.rhs import rhs
from ..ode.control import STEP_ACCEPTED, STEP_REJECTED, all_finite, initial_step
from ..ode.registry import attempt, initial_step_order
from .clock import thread_cpu_ns

#: The CPU-time budget is checked every this many attempted steps (a clock read costs about as
#: much as a hundredth of the cheapest step).
BUDGET_CHECK_EVERY = 64
#: A budget longer than this (seconds) is no budget: it keeps the deadline in int64.
_NO_BUDGET_BEYOND = 1e9

_OBSERVER_MODULES = tuple(importlib.import_module(f"..analysis.{name}", __package__)
                          for name in OBSERVERS)


def observe_start(observer, model, params, ws, settings, t_end, y, f, obs):
    """``start`` of ``observer`` for the model variant ``model`` (both compile-time codes)."""
    dim, _, material, protocol = model_parts(model)
    _OBSERVER_MODULES[observer].start(dim, material, protocol, params, ws, settings, t_end, y, f,
                                      obs)


def observe_step(observer, model, stepper, params, ws, sws, settings, t, t_new, h, last, y,
                 y_new, f_new, dense, counts, obs):
    """``step`` of ``observer``: after an accepted step; returns its action."""
    dim, _, material, protocol = model_parts(model)
    return _OBSERVER_MODULES[observer].step(dim, material, protocol, model, stepper, params, ws,
                                            sws, settings, t, t_new, h, last, y, y_new, f_new,
                                            dense, counts, obs)


def observe_finish(observer, model, stepper, status, t, y, settings, counts, obs):
    """``finish`` of ``observer``, with the final status."""
    dim, _, material, protocol = model_parts(model)
    _OBSERVER_MODULES[observer].finish(dim, material, protocol, stepper, status, t, y, settings,
                                       counts, obs)


def _observer_call(plain, kernel_name):
    def implementation_for(observer, model):
        dim, _, material, protocol = model_parts(model)
        kernel = getattr(_OBSERVER_MODULES[observer], kernel_name)
        return forwarding(plain, kernel, dim, material, protocol)
    return implementation_for


for _plain, _name in ((observe_start, "start"), (observe_step, "step"),
                      (observe_finish, "finish")):
    specialise_on_literal(_plain, _observer_call(_plain, _name), literals=2, inline="always")


def integrate(stepper, observer, model, params, ws, sws, obs, settings, y, f, y_new, f_new,
              dense, counts, y_tmp, f_tmp, t_end, rtol, atol, h_max, max_steps, max_cpu_seconds,
              h_fixed):
    """Integrate from (0, y) to ``t_end`` (or until the observer stops it); returns the status.

    :func:`integrate_phases` with the model variant's phases (``flow.phase_models``), which
    compiled code resolves at compile time. Arguments as there, without the phases.
    """
    first, second = phase_models(model)
    return integrate_phases(first, second, stepper, observer, model, params, ws, sws, obs,
                            settings, y, f, y_new, f_new, dense, counts, y_tmp, f_tmp, t_end,
                            rtol, atol, h_max, max_steps, max_cpu_seconds, h_fixed)


specialise_on_literal(
    integrate,
    lambda stepper, observer, model: forwarding(integrate, integrate_phases, *phase_models(model)),
    literals=3, inline="always")


@jit
def integrate_phases(first, second, stepper, observer, model, params, ws, sws, obs, settings, y,
                     f, y_new, f_new, dense, counts, y_tmp, f_tmp, t_end, rtol, atol, h_max,
                     max_steps, max_cpu_seconds, h_fixed):
    """Integrate from (0, y) to ``t_end`` (or until the observer stops it); returns the status.

    Steps end on the protocol's breakpoints (``flow.protocol_breakpoint``: the end of every
    cycle of an oscillatory flow, the cessation time) and are no longer than its
    ``flow.protocol_max_step``. The stepper integrates the autonomous variant ``first`` up to
    the first breakpoint and ``second`` after it (the same variant for a protocol of one phase:
    then the code is compiled once); the observer sees the model variant ``model`` itself.

    Parameters
    ----------
    first, second : int
        ``codes.model_code`` of the two phases (``flow.phase_models``; compile-time constants).
    stepper, observer, model : int
        ``codes.STEPPER_*``, ``analysis.observer.OBSERVER_*``, ``codes.model_code``
        (compile-time constants).
    params : float64[N_PARAMS]
        The case's parameters (:mod:`..model.params`).
    ws, sws, obs
        The model's workspace (:func:`..model.layout.new_workspace`), the stepper's
        (``ode.registry.new_workspace``) and the observer's arrays.
    settings : float64[:]
        Passed to the observer.
    y : float64[n]
        Initial state on entry, final state on return.
    f, y_new, f_new : float64[n]
        Scratch: f(t, y), and the state and derivative at the end of a step.
    dense : float64[N_DENSE, n]
        The continuous extension of the last accepted step.
    counts : int64[3]
        Output ``(accepted steps, rejected steps, RHS evaluations)``.
    y_tmp, f_tmp : float64[n]
        Scratch of the initial step.
    t_end, rtol, atol, h_max : float
    max_steps : int
        Budget of attempted steps (accepted + rejected).
    max_cpu_seconds : float
        Budget of CPU time of the calling thread (``inf``: none); checked after every
        :data:`BUDGET_CHECK_EVERY` attempts, so it is exceeded by at most that many steps.
    h_fixed : float
        If positive, fixed steps of this size without error control (for order tests).

    Returns
    -------
    int
        ``codes.STATUS_*``; a failure at a limit of the model is named
        (``model.limits.failure_cause``).
    """
    counts[0] = 0
    counts[1] = 0
    rhs(first, 0.0, y, f, params, ws)
    counts[2] = 1  # f(y0)
    observe_start(observer, model, params, ws, settings, t_end, y, f, obs)
    if h_fixed > 0.0:
        h = h_fixed
    else:
        h = initial_step(first, params, ws, 0.0, y, f, t_end, rtol, atol, y_tmp, f_tmp,
                         initial_step_order(stepper))
        counts[2] += 1
    h_max = min(h_max, protocol_max_step(model, params))
    n_breakpoint = 1
    t_breakpoint = protocol_breakpoint(model, 1, params)
    in_second = False
    timed = max_cpu_seconds < _NO_BUDGET_BEYOND
    deadline = 0
    if timed:
        deadline = thread_cpu_ns() + int(max_cpu_seconds * 1e9)
    t = 0.0
    status = STATUS_OK
    while t < t_end:
        attempts = counts[0] + counts[1]
        if attempts >= max_steps:
            status = STATUS_MAX_STEPS
            break
        if (timed and attempts > 0 and attempts % BUDGET_CHECK_EVERY == 0
                and thread_cpu_ns() >= deadline):
            status = STATUS_BUDGET
            break
        # A breakpoint within rounding of t_end is t_end (no step of a few ulps after it).
        t_stop = t_end if t_breakpoint >= t_end - 64.0 * EPS * max(abs(t_end), 1.0) \
            else t_breakpoint
        h_proposed = h
        if in_second:
            code, h, h_next, lands = attempt(stepper, second, params, ws, sws, t, y, f, y_new,
                                             f_new, dense, t_stop, h, h_max, h_fixed, rtol, atol,
                                             counts)
        else:
            code, h, h_next, lands = attempt(stepper, first, params, ws, sws, t, y, f, y_new,
                                             f_new, dense, t_stop, h, h_max, h_fixed, rtol, atol,
                                             counts)
        if code == STEP_REJECTED:
            h = h_next
            continue
        if code != STEP_ACCEPTED:
            status = code
            break
        last = lands and t_stop == t_end
        t_new = t_stop if lands else t + h
        action = observe_step(observer, model, stepper, params, ws, sws, settings, t, t_new, h,
                              last, y, y_new, f_new, dense, counts, obs)
        if action == RETRY:  # counted as a rejected step
            counts[0] -= 1
            counts[1] += 1
            h = 0.5 * h
            continue
        copy_vector(y_new, y)
        copy_vector(f_new, f)
        t = t_new
        h = h_next
        if lands and not last:
            # A breakpoint: the step was cut short to end on it, so the proposal before the
            # cut is as good as the one after it. After the first, the second phase begins,
            # with the derivative of its own variant.
            h = max(h_next, h_proposed)
            n_breakpoint += 1
            t_breakpoint = protocol_breakpoint(model, n_breakpoint, params)
            if not in_second and second != first:
                in_second = True
                rhs(second, t, y, f, params, ws)
                counts[2] += 1
        if action == STOP:
            break
    if status == STATUS_OK and not all_finite(y):
        status = STATUS_NON_FINITE
    # Steps that failed at the material's extensibility limit or a singular polarization.
    status = failure_cause(model, params, ws, y, status)
    observe_finish(observer, model, stepper, status, t, y, settings, counts, obs)
    return status
