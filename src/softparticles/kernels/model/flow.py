"""The far-field velocity gradient seen by the particle: ``L0(t) = g(t) L_hat``.

``L_hat`` is the case's velocity gradient at unit rate (``params[P_L0:]``); the flow protocol
gives the factor ``g(t)`` (:mod:`.protocols`, one module per ``codes.PROTOCOL`` label). Every
kernel reaches ``L0`` through :func:`rate_factor` and :func:`velocity_gradient`, so a
time-dependent flow is a new protocol module and nothing else. For the steady protocol ``g``
is the constant 1, which the compiler folds away.

Besides ``g``, the protocol tells the step loop where to end steps (:func:`protocol_breakpoint`),
how long a step may be (:func:`protocol_max_step`), which autonomous variants to integrate
(:func:`phase_models`), and the Rosenbrock stepper whether ``g`` varies inside a phase
(:func:`protocol_is_time_dependent`). Functions of a protocol take a compile-time
``codes.PROTOCOL_*``, those of a model variant a compile-time ``codes.model_code``.
"""

from __future__ import annotations

import importlib

from ..._jit import forwarding, jit, specialise_on_literal
from ...codes import PROTOCOL_LABELS, model_code, model_parts
from .params import P_L0

#: The protocol modules (:mod:`.protocols`), in the order of ``codes.PROTOCOL``.
PROTOCOLS = tuple(importlib.import_module(f".protocols.{label}", __package__)
                  for label in PROTOCOL_LABELS)
#: g(t) of each protocol, by label.
RATE_OF = {label: module.rate for label, module in zip(PROTOCOL_LABELS, PROTOCOLS, strict=True)}


def rate_factor(protocol, t, params):
    """``g(t)`` of the flow protocol ``protocol`` (a compile-time ``codes.PROTOCOL_*``)."""
    return PROTOCOLS[protocol].rate(t, params)


def rate_derivative(protocol, t, params):
    """``dg/dt`` of ``protocol`` inside a phase."""
    return PROTOCOLS[protocol].rate_derivative(t, params)


def applied_strain(protocol, t, params):
    """The applied strain ``int_0^t g dt'`` of ``protocol``."""
    return PROTOCOLS[protocol].strain(t, params)


for _plain, _name in ((rate_factor, "rate"), (rate_derivative, "rate_derivative"),
                      (applied_strain, "strain")):
    specialise_on_literal(
        _plain, lambda protocol, _p=_plain, _n=_name: forwarding(_p, getattr(PROTOCOLS[protocol],
                                                                              _n)),
        inline="always")


def phase_models(model: int) -> tuple[int, int]:
    """The model variants the step loop integrates before and after the first breakpoint.

    ``(model, model)`` for a protocol of one phase; for cessation the same variant with the
    steady and the rest protocol (:mod:`.protocols`). Plain Python.
    """
    dim, shape_tensors, material, protocol = model_parts(model)
    phases = PROTOCOLS[protocol].PHASES
    if not phases:
        return model, model
    first, second = (model_code(dim, shape_tensors, material, PROTOCOL_LABELS.index(label))
                     for label in phases)
    return first, second


def protocol_breakpoint(model, k, params):
    """The k-th breakpoint (k >= 1) of the model variant's protocol, ``inf`` when none."""
    return PROTOCOLS[model_parts(model)[3]].breakpoint(k, params)


def protocol_max_step(model, params):
    """The largest step that resolves the model variant's forcing."""
    return PROTOCOLS[model_parts(model)[3]].max_step(params)


def protocol_is_time_dependent(model):
    """``True`` when ``g`` of the model variant's protocol varies inside a phase."""
    return PROTOCOLS[model_parts(model)[3]].TIME_DEPENDENT


def _constant(value):
    def impl(model):
        return value
    return impl


specialise_on_literal(
    protocol_breakpoint,
    lambda model: forwarding(protocol_breakpoint, PROTOCOLS[model_parts(model)[3]].breakpoint),
    inline="always")
specialise_on_literal(
    protocol_max_step,
    lambda model: forwarding(protocol_max_step, PROTOCOLS[model_parts(model)[3]].max_step),
    inline="always")
specialise_on_literal(
    protocol_is_time_dependent,
    lambda model: _constant(PROTOCOLS[model_parts(model)[3]].TIME_DEPENDENT), inline="always")


@jit(inline="always")
def velocity_gradient(params, g, i, j):
    """``L0[i, j] = g L_hat[i, j]``."""
    return g * params[P_L0 + 3 * i + j]


@jit(inline="always")
def velocity_gradient_in_frame(q, params, g, out):
    """``out = Q^T L0 Q`` (the far field in the principal frame) as two products (90 flops)."""
    for j in range(3):
        # Column j of L0 Q, then Q^T times it.
        t0 = (velocity_gradient(params, g, 0, 0) * q[0, j]
              + velocity_gradient(params, g, 0, 1) * q[1, j]
              + velocity_gradient(params, g, 0, 2) * q[2, j])
        t1 = (velocity_gradient(params, g, 1, 0) * q[0, j]
              + velocity_gradient(params, g, 1, 1) * q[1, j]
              + velocity_gradient(params, g, 1, 2) * q[2, j])
        t2 = (velocity_gradient(params, g, 2, 0) * q[0, j]
              + velocity_gradient(params, g, 2, 1) * q[1, j]
              + velocity_gradient(params, g, 2, 2) * q[2, j])
        for i in range(3):
            out[i, j] = q[0, i] * t0 + q[1, i] * t1 + q[2, i] * t2
