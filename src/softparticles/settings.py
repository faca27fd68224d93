"""Integration and classification settings shared by ``simulate`` and parameter studies.

Their defaults, and the rule by which ``method = "auto"`` picks a stepper (:func:`stepper_codes`).
The stepper names and the default thresholds come from :mod:`softparticles.codes`, the one table
the kernels' codes are generated from. The study spec (:mod:`softparticles.study.spec`) and
:func:`softparticles.simulate` validate these settings with the same rules
(:mod:`softparticles.checks`).
"""

from __future__ import annotations

import numpy as np

from .codes import (
    AUTO_EXPLICIT,
    METHODS,
    STEPPER_LABELS,
    STEPPER_RODAS4,
    STIFF_BELOW_G,
    stiff_threshold,
)

__all__ = ["AUTO_EXPLICIT", "CLASSIFICATION_DEFAULTS", "INTEGRATION_DEFAULTS", "METHODS",
           "PROTOCOL_CLASSIFICATION_DEFAULTS", "STEPPER_LABELS", "STIFF_BELOW_G",
           "STUDY_PROTOCOLS", "stepper_codes", "stepper_of", "stiff_threshold", "stiffness_G"]

#: Integration settings and their defaults.
INTEGRATION_DEFAULTS = {"t_end": 200.0, "rtol": 1e-6, "atol": 1e-9, "max_steps": 500_000,
                        "h_max": float("inf"), "max_cpu_seconds": float("inf"), "method": "auto",
                        "stiff_below_G": None}
#: Classification settings and their defaults.
CLASSIFICATION_DEFAULTS = {
    "transient": 20.0,
    "periods": 3,
    "steady_tol": 1e-6,
    "steady_hold": 10.0,
    "max_aspect": 1e4,
    "min_amplitude": 1e-5,
    "early_stop": True,
}


#: The flow protocols a study can run (``codes.PROTOCOL``; "rest" has nothing to study).
STUDY_PROTOCOLS = ("steady", "oscillatory", "cessation")
#: Classification settings and their defaults by protocol (the steady ones:
#: :data:`CLASSIFICATION_DEFAULTS`).
PROTOCOL_CLASSIFICATION_DEFAULTS = {
    "steady": CLASSIFICATION_DEFAULTS,
    "oscillatory": {
        "transient_cycles": 3,  # cycles before the periodicity test
        "max_cycles": 500,  # the integration ends after this many cycles
        "periodic_tol": 1e-5,  # estimated distance from the periodic response
        "max_aspect": 1e4,
        "early_stop": True,
    },
    "cessation": {
        "rest_tol": 1e-4,  # the strain below which the particle has recovered
        "max_aspect": 1e4,
        "early_stop": True,
    },
}


def stepper_codes(method: str, g, stiff_below_G: float) -> np.ndarray:
    """The ``codes.STEPPER_*`` of each G under ``method``.

    ``"auto"`` is RODAS4 where ``G < stiff_below_G`` and ``codes.AUTO_EXPLICIT`` elsewhere: the
    one rule of ``simulate`` and of the studies. For a viscous particle ``g`` is
    :func:`stiffness_G` (G itself for a purely elastic one).
    """
    g = np.asarray(g, dtype=np.float64)
    if method != "auto":
        return np.full(g.shape, STEPPER_LABELS.index(method), dtype=np.int64)
    explicit = STEPPER_LABELS.index(AUTO_EXPLICIT)
    return np.where(g < stiff_below_G, STEPPER_RODAS4, explicit).astype(np.int64)


def stiffness_G(G, viscosity_ratio, dim: int):
    """The G that ``method = "auto"`` compares with ``stiff_below_G`` (numbers or arrays).

    The stress relaxation that makes small G stiff has the rate ``2 / (G (3 + 2 kappa))`` (3-D)
    or ``1 / (G (1 + kappa))`` (2-D) about the stress-free sphere (circle), P = K/5 (K/4) in
    (3.19): the particle's viscosity kappa slows it, as G times ``1 + 2 kappa / 3``
    (``1 + kappa``) would. At kappa = 0 this is G itself, exactly.
    """
    return G * (1.0 + viscosity_ratio * (2.0 / 3.0 if dim == 3 else 1.0))


def stepper_of(g, method: str, stiff_below_g: float):
    """The stepper name of each G under ``method`` (a str for a scalar G, else an array)."""
    names = np.asarray(STEPPER_LABELS, dtype=object)[stepper_codes(method, g, stiff_below_g)]
    return str(names) if np.ndim(g) == 0 else names
