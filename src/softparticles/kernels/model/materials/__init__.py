"""Constitutive laws: the elastic stress of the particle from its deformation.

The state carries ``tau = (B - I) / G``, the left Cauchy-Green tensor B in stress units
(:mod:`..layout`); a material maps it to the elastic extra stress ``tau_e`` that enters the
polarization (3.19), (3.20) and the rheology. Each material is a module of this package named
after its label in ``codes.MATERIAL``, with two kernels:

* ``stress_3d(params, tau, out)``: ``tau_e`` of a symmetric 3x3 ``tau`` into ``out``
  (which may be ``tau`` itself);
* ``stress_2d(params, t11, t22, t12)``: the in-plane ``tau_e`` of a plane-strain state (the
  out-of-plane stretch is 1, so ``tau_33 = 0``), as a tuple;
* ``limit_margin(params, trace_tau)``: how far a state with ``tr tau = trace_tau`` is from the
  law's limit of stretch, 1 unstretched and 0 at the limit (``inf`` for a law without one).

The stress kernels work in any frame (the laws are isotropic). A law returns NaN for a state at
or beyond its limit, so that a step reaching it fails and the step loop can name the cause
(:mod:`..limits`). :func:`elastic_stress_3d`, :func:`elastic_stress_2d` and
:func:`material_limit_margin` compile only the law whose code they are given.
"""

from __future__ import annotations

import importlib

from ...._jit import forwarding, specialise_on_literal
from ....codes import MATERIAL_LABELS

MATERIALS = tuple(importlib.import_module(f".{label}", __name__) for label in MATERIAL_LABELS)


def elastic_stress_3d(material, params, tau, out):
    """``out = tau_e(tau)`` of the material ``material`` (a compile-time ``codes.MATERIAL_*``)."""
    MATERIALS[material].stress_3d(params, tau, out)


def elastic_stress_2d(material, params, t11, t22, t12):
    """``(tau_e11, tau_e22, tau_e12)`` of a plane-strain state of material ``material``."""
    return MATERIALS[material].stress_2d(params, t11, t22, t12)


def material_limit_margin(material, params, trace_tau):
    """``limit_margin`` of the material ``material`` (a compile-time ``codes.MATERIAL_*``)."""
    return MATERIALS[material].limit_margin(params, trace_tau)


specialise_on_literal(elastic_stress_3d,
                      lambda code: forwarding(elastic_stress_3d, MATERIALS[code].stress_3d),
                      inline="always")
specialise_on_literal(elastic_stress_2d,
                      lambda code: forwarding(elastic_stress_2d, MATERIALS[code].stress_2d),
                      inline="always")
specialise_on_literal(material_limit_margin,
                      lambda code: forwarding(material_limit_margin, MATERIALS[code].limit_margin),
                      inline="always")
