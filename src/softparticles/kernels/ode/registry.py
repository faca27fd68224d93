"""The steppers, found by name, behind one interface resolved at compile time.

Every stepper is a module of this package named after its label in ``codes.STEPPER``, with

* ``new_workspace(n)``: its own scratch and controller state for an n-dimensional state
  (allocates; one per case);
* ``attempt(model, params, ws, sws, t, y, f, y_new, f_new, dense, t_end, h, h_max, h_fixed,
  rtol, atol, counts) -> (code, h_used, h_next, last)``: one step attempt with error control
  (:func:`.dopri5.attempt` documents the arguments), leaving ``f(y_new)`` in ``f_new`` and a
  continuous extension in ``dense`` (:mod:`.dense`);
* ``extend_dense(model, params, ws, sws, t, y, y_new, h, dense, counts) -> bool``: raise the
  accepted step's dense output to the method's full order where it is cheaper by default
  (DOP853), else a no-op returning False;
* ``ORDER``, ``INITIAL_STEP_ORDER`` (the order of the initial-step heuristic),
  ``DENSE_ORDER``, ``RHS_PER_DENSE`` and ``rhs_per_step(n)``.

The drivers call :func:`attempt`, :func:`extend_dense`, :func:`new_workspace` and
:func:`initial_step_order` with a compile-time stepper code: numba types every branch of
``if stepper == ...`` even for a literal ``stepper``, so each call compiles only that stepper
(``_jit.specialise_on_literal``). Adding a stepper is its module and its line in
``codes.STEPPER``.
"""

from __future__ import annotations

import importlib

from ..._jit import forwarding, overload_options, specialise_on_literal
from ...codes import STEPPER_LABELS

METHODS = tuple(importlib.import_module(f".{label}", __package__) for label in STEPPER_LABELS)


def attempt(stepper, model, params, ws, sws, t, y, f, y_new, f_new, dense, t_end, h, h_max,
            h_fixed, rtol, atol, counts):
    """One step attempt of ``stepper`` (a compile-time ``codes.STEPPER_*``)."""
    return METHODS[stepper].attempt(model, params, ws, sws, t, y, f, y_new, f_new, dense, t_end,
                                    h, h_max, h_fixed, rtol, atol, counts)


def extend_dense(stepper, model, params, ws, sws, t, y, y_new, h, dense, counts):
    """Full-order dense output of the accepted step, where ``stepper`` has one to add."""
    return METHODS[stepper].extend_dense(model, params, ws, sws, t, y, y_new, h, dense, counts)


def new_workspace(stepper, n):
    """A fresh workspace of ``stepper`` for an n-dimensional state."""
    return METHODS[stepper].new_workspace(n)


def initial_step_order(stepper):
    """The order ``stepper``'s initial step size is chosen for."""
    return METHODS[stepper].INITIAL_STEP_ORDER


def _constant(value):
    def impl(stepper):
        return value
    return impl


# The step is called, not inlined: an inlined overload compiles its implementation once on its
# own and then again inside the caller. The dense extension is inlined (one call, or a constant).
specialise_on_literal(attempt, lambda code: forwarding(attempt, METHODS[code].attempt),
                      jit_options=overload_options())
specialise_on_literal(extend_dense,
                      lambda code: forwarding(extend_dense, METHODS[code].extend_dense),
                      inline="always")
specialise_on_literal(new_workspace,
                      lambda code: forwarding(new_workspace, METHODS[code].new_workspace),
                      inline="always")
specialise_on_literal(initial_step_order,
                      lambda code: _constant(METHODS[code].INITIAL_STEP_ORDER), inline="always")
