"""One call for the three steppers, resolved at typing time when the stepper is a literal.

The drivers (``batch``, ``trajectory``) call :func:`attempt_stepper` and :func:`extend_dense`
with a stepper code (``STEPPER_DOPRI5``, ``STEPPER_RODAS4``, ``STEPPER_DOP853`` of
:mod:`.dopri5`). numba types every branch of ``if stepper == ...`` even when ``stepper`` is a
literal (its branch pruning resolves only comparisons with None), so a plain branch would make
every batch kernel type, lower and optimise all three steppers, though it runs one: measured,
RODAS4 and DOPRI5 took 11-14 s of the 45 s cold compile of the 2-D DOP853 batch kernel. The
overloads below choose the stepper while typing a literal call and fall back to the plain
branch (all three compiled) for a run-time stepper, as ``simulate`` passes it.
"""

from __future__ import annotations

from numba.core import types
from numba.extending import overload

from .._jit import jit, overload_options
from .dop853 import N_RHS_DENSE, attempt_dop853_step, dop853_dense
from .dopri5 import STEPPER_DOP853, STEPPER_DOPRI5, STEPPER_RODAS4, attempt_step
from .rosenbrock import attempt_rodas_step


# The three steppers behind one argument list; each reads what it needs. Kept as separate
# functions so that the overload can hand numba exactly one of them.
@jit(inline="always")
def _attempt_rodas4(stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws, y_new, y_tmp,
                    f_new, dense, t, t_end, h, h_max, h_fixed, rtol, atol, control, rcontrol,
                    counts):
    return attempt_rodas_step(dim, l0, two_over_g, pr_method, ws, y, f_cur, rws, y_new, f_new,
                              dense, t, t_end, h, h_max, h_fixed, rtol, atol, rcontrol, counts)


@jit(inline="always")
def _attempt_dop853(stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws, y_new, y_tmp,
                    f_new, dense, t, t_end, h, h_max, h_fixed, rtol, atol, control, rcontrol,
                    counts):
    return attempt_dop853_step(dim, l0, two_over_g, pr_method, ws, y, k, y_new, y_tmp, f_new,
                               dense, t, t_end, h, h_max, h_fixed, rtol, atol, control, counts)


@jit(inline="always")
def _attempt_dopri5(stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws, y_new, y_tmp,
                    f_new, dense, t, t_end, h, h_max, h_fixed, rtol, atol, control, rcontrol,
                    counts):
    return attempt_step(dim, l0, two_over_g, pr_method, ws, y, k, y_new, y_tmp, f_new, dense, t,
                        t_end, h, h_max, h_fixed, rtol, atol, control, counts)


@jit(inline="always")
def _extend_dop853(stepper, dim, l0, two_over_g, pr_method, ws, y, y_new, h, k, y_tmp, f_tmp,
                   dense, counts):
    dop853_dense(dim, l0, two_over_g, pr_method, ws, y, y_new, h, k, y_tmp, f_tmp, dense)
    counts[2] += N_RHS_DENSE
    return True


@jit(inline="always")
def _no_extension(stepper, dim, l0, two_over_g, pr_method, ws, y, y_new, h, k, y_tmp, f_tmp,
                  dense, counts):
    return False


_ATTEMPT = {STEPPER_RODAS4: _attempt_rodas4, STEPPER_DOP853: _attempt_dop853,
            STEPPER_DOPRI5: _attempt_dopri5}


def attempt_stepper(stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws, y_new, y_tmp,
                    f_new, dense, t, t_end, h, h_max, h_fixed, rtol, atol, control, rcontrol,
                    counts):
    """Try one step of ``stepper`` from (t, y); results as :func:`.dopri5.attempt_step`.

    The explicit steppers read the stage rows ``k`` and ``control``; RODAS4 reads
    ``f_cur = f(y)``, its workspace ``rws`` and ``rcontrol``. Every one leaves the accepted
    step's dense output in ``dense`` and ``f(y_new)`` in ``f_new``.
    """
    if stepper == STEPPER_RODAS4:
        return _attempt_rodas4(stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws,
                               y_new, y_tmp, f_new, dense, t, t_end, h, h_max, h_fixed, rtol,
                               atol, control, rcontrol, counts)
    if stepper == STEPPER_DOP853:
        return _attempt_dop853(stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws,
                               y_new, y_tmp, f_new, dense, t, t_end, h, h_max, h_fixed, rtol,
                               atol, control, rcontrol, counts)
    return _attempt_dopri5(stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws, y_new,
                           y_tmp, f_new, dense, t, t_end, h, h_max, h_fixed, rtol, atol, control,
                           rcontrol, counts)


def extend_dense(stepper, dim, l0, two_over_g, pr_method, ws, y, y_new, h, k, y_tmp, f_tmp, dense,
                 counts):
    """Upgrade an accepted DOP853 step's dense output to 7th order; a no-op for the others.

    Returns whether it did (its three extra right-hand sides are added to ``counts[2]``).
    """
    if stepper == STEPPER_DOP853:
        return _extend_dop853(stepper, dim, l0, two_over_g, pr_method, ws, y, y_new, h, k, y_tmp,
                              f_tmp, dense, counts)
    return False


@overload(attempt_stepper, prefer_literal=True, jit_options=overload_options())
def _attempt_stepper_typed(stepper, dim, l0, two_over_g, pr_method, ws, y, f_cur, k, rws, y_new,
                           y_tmp, f_new, dense, t, t_end, h, h_max, h_fixed, rtol, atol, control,
                           rcontrol, counts):
    """A literal stepper types only its own code; inlined, so no call level is added."""
    if isinstance(stepper, types.IntegerLiteral):
        return _ATTEMPT[stepper.literal_value].py_func
    return attempt_stepper


@overload(extend_dense, prefer_literal=True, inline="always")
def _extend_dense_typed(stepper, dim, l0, two_over_g, pr_method, ws, y, y_new, h, k, y_tmp,
                        f_tmp, dense, counts):
    """For a literal stepper other than DOP853 the call is the constant ``False``."""
    if isinstance(stepper, types.IntegerLiteral):
        chosen = _extend_dop853 if stepper.literal_value == STEPPER_DOP853 else _no_extension
        return chosen.py_func
    return extend_dense
