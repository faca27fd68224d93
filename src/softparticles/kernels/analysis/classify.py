"""Regime of a trajectory from the features collected while integrating it.

The criteria (also in ``docs/how-it-works.md``, "Classification"), in order of precedence:

1. ``failed``: the solver did not succeed (status other than ok).
2. ``stretching``: the aspect ratio a_max/a_min exceeded ``max_aspect``, or at ``t_end`` the
   regime is not otherwise settled and ``ln(a_max/a_min)`` still grows faster than
   ``STRETCH_RATE`` over the final window.
3. ``steady``: theta, b/a and c/a each stayed within a range of ``steady_tol`` (relative, i.e.
   ``steady_tol (1 + |value|)``) for ``steady_hold`` time units (a range test rather than one
   on the time derivative: at small G an explicit stepper jitters at its stability limit, and
   the derivative never becomes small).
4. ``tumbling``: after the transient, at least ``MIN_HALF_TURNS`` successive half-turns in the
   same direction (theta crossing -pi/2 + j pi).
5. ``trembling``: after the transient, at least ``MIN_OSCILLATIONS`` maxima of theta, with no
   half-turn, an amplitude of at least ``min_amplitude`` rad that is not decaying
   (last/previous amplitude >= ``SUSTAINED``).
6. ``undetermined``: none of these by ``t_end``.

Early termination stops a case as soon as 3-5 are settled: steady for ``steady_hold``, or
``periods`` full periods (2 periods half-turns for tumbling, ``periods`` + 1 maxima for
trembling) after the transient.
"""

from __future__ import annotations

from ..._jit import jit
from ...codes import (
    REGIME_FAILED,
    REGIME_STEADY,
    REGIME_STRETCHING,
    REGIME_TREMBLING,
    REGIME_TUMBLING,
    REGIME_UNDETERMINED,
)

MIN_HALF_TURNS = 3
MIN_OSCILLATIONS = 3
SUSTAINED = 0.8
STRETCH_RATE = 1e-2


@jit
def classify(status_ok, stretched, steady_held, n_half_turns, n_oscillations, amplitude,
             amp_ratio, log_aspect_rate, min_amplitude):
    """Regime code (``codes.REGIME_*``) from the trajectory's features; see the module docstring."""
    if not status_ok:
        return REGIME_FAILED
    if stretched:
        return REGIME_STRETCHING
    if steady_held:
        return REGIME_STEADY
    if n_half_turns >= MIN_HALF_TURNS:
        return REGIME_TUMBLING
    if (n_oscillations >= MIN_OSCILLATIONS and amplitude >= min_amplitude
            and amp_ratio >= SUSTAINED):
        return REGIME_TREMBLING
    if log_aspect_rate > STRETCH_RATE:
        return REGIME_STRETCHING
    return REGIME_UNDETERMINED
