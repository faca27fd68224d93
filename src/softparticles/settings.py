"""Integration and classification settings shared by ``simulate`` and parameter studies.

Their defaults, the stepper names and the rule by which ``method = "auto"`` picks a stepper.
The batch and trajectory kernels read these settings; the study spec
(:mod:`softparticles.study.spec`) and :func:`softparticles.simulate` validate them with the
same rules (:mod:`softparticles.checks`).
"""

from __future__ import annotations

import numpy as np

#: Integration settings and their defaults.
INTEGRATION_DEFAULTS = {"t_end": 200.0, "rtol": 1e-6, "atol": 1e-9, "max_steps": 500_000,
                        "h_max": float("inf"), "method": "auto", "stiff_below_G": None}
#: Default of ``stiff_below_G`` (None) by dimension: about the measured break-even G of RODAS4
#: and DOP853 at rtol 1e-6, which depends on the cases (README, "Steppers").
STIFF_BELOW_G = {2: 0.01, 3: 0.003}
#: Values of ``integration.method``: explicit Dormand-Prince 5(4), the Rosenbrock method RODAS4
#: (L-stable, for the stiff stress relaxation at small G), "auto" = RODAS4 for the cases with
#: ``G < stiff_below_G`` and :data:`AUTO_EXPLICIT` for the others, or explicit Dormand-Prince
#: 8(5,3). The order matches the ``METHOD_*`` codes of ``kernels/batch.py``.
METHODS = ("dopri5", "rodas4", "auto", "dop853")
#: The explicit stepper of ``method = "auto"``.
AUTO_EXPLICIT = "dop853"
#: Names of the steppers, in the order of their kernel codes (``kernels.dopri5.STEPPER_*``).
STEPPER_LABELS = ("dopri5", "rodas4", "dop853")
#: Classification settings and their defaults (documented in the README).
CLASSIFICATION_DEFAULTS = {
    "transient": 20.0,
    "periods": 3,
    "steady_tol": 1e-6,
    "steady_hold": 10.0,
    "max_aspect": 1e4,
    "min_amplitude": 1e-5,
    "early_stop": True,
}


def stiff_threshold(value, dim: int) -> float:
    """``stiff_below_G`` as given, or the dimension's default when None."""
    return STIFF_BELOW_G[dim] if value is None else float(value)


def stepper_of(g, method: str, stiff_below_g: float):
    """The stepper name of each G under ``method`` (a str for a scalar G, else an array).

    For ``"auto"``: RODAS4 where ``G < stiff_below_g``, :data:`AUTO_EXPLICIT` elsewhere.
    """
    if method != "auto":
        return method if np.ndim(g) == 0 else np.full(np.shape(g), method, dtype=object)
    names = np.where(np.asarray(g) < stiff_below_g, "rodas4", AUTO_EXPLICIT).astype(object)
    return str(names) if np.ndim(g) == 0 else names
