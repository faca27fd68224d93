"""One call for the three steppers, resolved at typing time when the stepper is a literal.

The drivers (``batch``, ``trajectory``) call :func:`attempt_stepper` and :func:`extend_dense`
with a stepper code (``STEPPER_DOPRI5``, ``STEPPER_RODAS4``, ``STEPPER_DOP853`` of
:mod:`.dopri5`). numba types every branch of ``if stepper == ...`` even when ``stepper`` is a
literal (its branch pruning resolves only comparisons with None), so a plain branch would make
every batch kernel type, lower and optimise all three steppers, though it runs one: measured,
RODAS4 and DOPRI5 took 11-14 s of the 45 s cold compile of the 2-D DOP853 batch kernel. With
``_jit.specialise_on_literal`` a literal call compiles the one stepper; a run-time stepper
compiles the plain branch (all three).
"""

from __future__ import annotations

from .._jit import jit, overload_options, specialise_on_literal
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


# A literal stepper compiles only its own code. The step is called, not inlined: an inlined
# overload compiles its implementation once on its own and then again inside the caller
# (measured 2-10 s more cold compile per batch kernel). The dense extension is inlined (one
# call of dop853_dense, or the constant False).
specialise_on_literal(attempt_stepper, lambda value: _ATTEMPT[value].py_func,
                      jit_options=overload_options())
specialise_on_literal(
    extend_dense,
    lambda value: (_extend_dop853 if value == STEPPER_DOP853 else _no_extension).py_func,
    inline="always")
