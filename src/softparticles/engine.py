"""Deprecated alias of the study engine's schema, settings and chunk evaluation.

Kept so that code importing ``softparticles.engine`` keeps working; import from the modules
that own these names instead:

* :mod:`softparticles.study.schema` -- ``CASE_COLUMNS``, ``SUMMARY_COLUMNS``,
  ``STATUS_LABELS``, ``REGIME_LABELS``;
* :mod:`softparticles.study.evaluate` -- ``evaluate_chunk``, ``settings_vector``,
  ``summary_frame``, ``ENGINE_REVISION``;
* :mod:`softparticles.settings` -- ``INTEGRATION_DEFAULTS``, ``CLASSIFICATION_DEFAULTS``,
  ``METHODS``, ``AUTO_EXPLICIT``, ``STIFF_BELOW_G``, ``STEPPER_LABELS``, ``stiff_threshold``.

Replacing a name here (e.g. ``engine.evaluate_chunk`` in a test) does not reach the engine:
patch the owning module.
"""

from __future__ import annotations

from .settings import (
    AUTO_EXPLICIT,
    CLASSIFICATION_DEFAULTS,
    INTEGRATION_DEFAULTS,
    METHODS,
    STEPPER_LABELS,
    STIFF_BELOW_G,
    stiff_threshold,
)
from .study.evaluate import ENGINE_REVISION, evaluate_chunk, settings_vector, summary_frame
from .study.schema import CASE_COLUMNS, REGIME_LABELS, STATUS_LABELS, SUMMARY_COLUMNS

__all__ = ["AUTO_EXPLICIT", "CASE_COLUMNS", "CLASSIFICATION_DEFAULTS", "ENGINE_REVISION",
           "INTEGRATION_DEFAULTS", "METHODS", "REGIME_LABELS", "STATUS_LABELS", "STEPPER_LABELS",
           "STIFF_BELOW_G", "SUMMARY_COLUMNS", "evaluate_chunk", "settings_vector",
           "stiff_threshold", "summary_frame"]
