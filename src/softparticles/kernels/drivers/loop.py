"""The one step loop: every integration, ``simulate``'s and the studies', runs through it.

:func:`integrate_phases` is written once; :func:`loop_for` compiles it with an observer's
start/step/finish (:mod:`..analysis.observer`), and each call specialises it for a stepper and
a model variant, compile-time constants (:func:`loop_constants`): the stepper's attempt
(:mod:`..ode.registry`), the observer's kernels and the model's right-hand side
(:mod:`..model.rhs`) are each compiled for exactly that choice. The flow protocol of the
variant decides where steps end, how long they may be and which autonomous variants the
stepper integrates (:mod:`..model.flow`); for the steady protocol none of this changes a step.
"""

from __future__ import annotations

import functools
import importlib

from ..._jit import jit, rebound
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

#: The observer kernels :func:`integrate_phases` calls: bound in each loop's globals by
#: :func:`loop_for` to the ``start``, ``step`` and ``finish`` of its observer.
observer_start = observer_step = observer_finish = None

_OBSERVER_MODULES = tuple(importlib.import_module(f"..analysis.{name}", __package__)
                          for name in OBSERVERS)


def observer_module(observer):
    """The module of the observer with code ``observer`` (``analysis.observer.OBSERVERS``)."""
    return _OBSERVER_MODULES[observer]


def loop_constants(model, stepper):
    """The leading, compile-time arguments of a loop (:func:`loop_for`) for a model variant.

    ``(first, second, dim, material, protocol, stepper)``: the autonomous variants of the two
    phases (``flow.phase_models``), the parts of ``model`` an observer is specialised on and the
    stepper. A kernel holds them as closure constants, so they reach the loop as literals.
    """
    dim, _, material, protocol = model_parts(model)
    return (*phase_models(model), dim, material, protocol, stepper)


def integrate_phases(first, second, dim, material, protocol, stepper, model, params, ws, sws, obs,
                     settings, y, f, y_new, f_new, dense, counts, y_tmp, f_tmp, t_end, rtol, atol,
                     h_max, max_steps, max_cpu_seconds, h_fixed):
    """Integrate from (0, y) to ``t_end`` (or until the observer stops it); returns the status.

    The code of every loop: called only as compiled by :func:`loop_for`, whose observer's
    ``start``, ``step`` and ``finish`` are its ``observer_start``, ``observer_step`` and
    ``observer_finish``.

    Steps end on the protocol's breakpoints (``flow.protocol_breakpoint``: the end of every
    cycle of an oscillatory flow, the cessation time) and are no longer than its
    ``flow.protocol_max_step``. The stepper integrates the autonomous variant ``first`` up to
    the first breakpoint and ``second`` after it (the same variant for a protocol of one phase:
    then the code is compiled once); the observer sees the model variant ``model`` itself.

    Parameters
    ----------
    first, second, dim, material, protocol, stepper : int
        :func:`loop_constants` of ``model`` (compile-time constants).
    model : int
        ``codes.model_code`` (a compile-time constant).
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
    observer_start(dim, material, protocol, params, ws, settings, t_end, y, f, obs)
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
        action = observer_step(dim, material, protocol, model, stepper, params, ws, sws,
                               settings, t, t_new, h, last, y, y_new, f_new, dense, counts, obs)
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
    observer_finish(dim, material, protocol, stepper, status, t, y, settings, counts, obs)
    return status


@functools.cache
def loop_for(observer):
    """The step loop with the kernels of ``observer`` (an ``OBSERVER_*`` code), compiled.

    :func:`integrate_phases`' code with the observer module's ``start``, ``step`` and
    ``finish`` as its globals ``observer_start``, ``observer_step``, ``observer_finish``, so the
    observer's step (inlined where it says so) is part of the loop as written: no dispatch
    layer in between to type, optimise and emit once more. Call it with
    :func:`loop_constants` first. The loop is named after the observer and its other choices
    are literal arguments, so every variant has its own symbol; it is not cached on its own
    but compiled into (and cached with) the kernel that calls it.
    """
    module = observer_module(observer)
    function = rebound(integrate_phases, f"integrate_phases[observer={OBSERVERS[observer]}]",
                       observer_start=module.start, observer_step=module.step,
                       observer_finish=module.finish)
    return jit(function, cache=False)
