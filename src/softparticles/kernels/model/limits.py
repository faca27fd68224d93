"""Where the model stops being solvable: the material's extensibility limit, a singular (3.19).

Two states end an integration however small the step:

* the extensibility limit of a Gent particle, ``I1 - 3 -> Jm``, where its elastic stress
  diverges (:mod:`.materials.gent`; the law returns NaN at and beyond it);
* a singular polarization: ``I + 2 (kappa - 1) P`` of (3.19) loses its inverse where an
  eigenvalue ``lambda`` of P (in [0, 1/2]) reaches ``1 / (2 (1 - kappa))``, which for
  kappa >= 0 takes a degenerate, needle- or disc-like shape (P's largest eigenvalue tends to
  1/2 like 1/2 - (aspect ratio), so at kappa = 0 only aspect ratios near 1e-16 reach it).

Either way the right-hand side near such a state is NaN or huge and stiff: the steps taken from
it fail, the step size collapses and the stepper stops with ``STATUS_STEP_UNDERFLOW`` or
``STATUS_NON_FINITE``, or the steps become so small that the budget runs out
(``STATUS_MAX_STEPS``). The step loop then calls :func:`failure_cause`, which looks at the last
accepted state: within :data:`LIMIT_MARGIN` of either limit, the status names it
(``STATUS_EXTENSIBILITY_LIMIT``, ``STATUS_SINGULAR_POLARIZATION``). Nothing is evaluated while
the integration runs.
"""

from __future__ import annotations

import math

from ..._jit import jit, specialise_on_literal
from ...codes import (
    STATUS_EXTENSIBILITY_LIMIT,
    STATUS_MAX_STEPS,
    STATUS_NON_FINITE,
    STATUS_SINGULAR_POLARIZATION,
    STATUS_STEP_UNDERFLOW,
    model_parts,
)
from ..math.linalg import eigh3_fast
from ..math.shape_tensors import shape_coefficients_2d_from_ratio
from .layout import unpack_sym3
from .materials import material_limit_margin
from .params import P_VISCOUS_CONTRAST
from .rhs import shape_coefficients_at

#: A failed integration whose last state is closer than this to a limit (relative: the margins
#: below are 1 far from it and 0 at it) ended at that limit.
LIMIT_MARGIN = 1e-8


@jit(inline="always")
def _failed(status, y):
    """A status a limit of the model can cause, with a finite last state to look at."""
    if not (status == STATUS_STEP_UNDERFLOW or status == STATUS_NON_FINITE
            or status == STATUS_MAX_STEPS):
        return False
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return False
    return True


@jit(inline="always")
def _relative_margin(smallest, largest):
    """``smallest / largest`` of the eigenvalues of ``I + c P``, 0 where it is singular."""
    if not largest > 0.0:
        return 0.0
    return max(smallest, 0.0) / largest


@jit
def polarization_margin_2d(contrast, y):
    """Smallest over largest eigenvalue of ``I + c P`` at the 2-D state ``y``, c = 2 (kappa - 1).

    P's eigenvalues on symmetric traceless 2x2 tensors are ``2 P_1111`` and ``2 P_1212`` (A7).
    """
    half_diff = 0.5 * (y[0] - y[1])
    radius = math.sqrt(half_diff * half_diff + y[2] * y[2])  # ln(a/b)
    p11, p66, _ = shape_coefficients_2d_from_ratio(math.exp(-radius))
    e1 = 1.0 + contrast * (2.0 * p11)
    e2 = 1.0 + contrast * (2.0 * p66)
    return _relative_margin(min(e1, e2), max(e1, e2))


@jit
def polarization_margin_3d(shape_tensors, contrast, y, ws):
    """Smallest over largest eigenvalue of ``I + c P`` at the 3-D state ``y`` (``ws``: scratch).

    In the principal frame P's eigenvalues are those of the 3x3 block ``P_iikk`` (acting on the
    diagonal) and ``2 P_ijij`` (on each off-diagonal pair).
    """
    q, psi, p, vecs = ws[0], ws[4], ws[10], ws[6]
    mu, ps, rs, s1, s2, s3, lam = (ws[1, 0], ws[11, 0], ws[12, 0], ws[13, 0], ws[14, 0],
                                   ws[15, 0], ws[16, 0])
    unpack_sym3(y, 0, psi)
    eigh3_fast(psi, mu, q)
    shape_coefficients_at(shape_tensors, mu, s1, p, ps, rs, s2, s3)
    eigh3_fast(p, lam, vecs)
    smallest = math.inf
    largest = -math.inf
    for k in range(3):
        e_diag = 1.0 + contrast * lam[k]
        e_pair = 1.0 + contrast * (2.0 * ps[k])
        smallest = min(smallest, e_diag, e_pair)
        largest = max(largest, e_diag, e_pair)
    return _relative_margin(smallest, largest)


@jit(inline="always")
def extensibility_margin(dim, material, params, y):
    """The material's ``1 - (I1 - 3) / Jm`` at the state ``y`` (``inf`` without a limit)."""
    trace_tau = y[3] + y[4] if dim == 2 else y[6] + y[7] + y[8]
    return material_limit_margin(material, params, trace_tau)


def failure_cause(model, params, ws, y, status):
    """The status of an integration that failed (``status``) with ``y`` its last state.

    ``STATUS_EXTENSIBILITY_LIMIT`` or ``STATUS_SINGULAR_POLARIZATION`` where ``y`` is within
    :data:`LIMIT_MARGIN` of that limit and the integration failed (``status`` is
    ``STATUS_STEP_UNDERFLOW``, ``STATUS_NON_FINITE`` or ``STATUS_MAX_STEPS``, and ``y`` is
    finite); ``status`` otherwise. ``model`` is a
    compile-time ``codes.model_code`` (only its variant's code is compiled); ``ws`` is the
    model's workspace, used as scratch. Under ``NUMBA_DISABLE_JIT=1`` it runs as Python.
    """
    if not _failed(status, y):
        return status
    dim, shape_tensors, material, _ = model_parts(model)
    if extensibility_margin(dim, material, params, y) < LIMIT_MARGIN:
        return STATUS_EXTENSIBILITY_LIMIT
    contrast = params[P_VISCOUS_CONTRAST]
    if dim == 2:
        margin = polarization_margin_2d(contrast, y)
    else:
        margin = polarization_margin_3d(shape_tensors, contrast, y, ws)
    if margin < LIMIT_MARGIN:
        return STATUS_SINGULAR_POLARIZATION
    return status


def _failure_cause_of(model):
    """:func:`failure_cause` of one model variant."""
    dim, shape_tensors, material, _ = model_parts(model)

    if dim == 2:
        def impl_2d(model, params, ws, y, status):
            if not _failed(status, y):
                return status
            if material_limit_margin(material, params, y[3] + y[4]) < LIMIT_MARGIN:
                return STATUS_EXTENSIBILITY_LIMIT
            if polarization_margin_2d(params[P_VISCOUS_CONTRAST], y) < LIMIT_MARGIN:
                return STATUS_SINGULAR_POLARIZATION
            return status
        return impl_2d

    def impl_3d(model, params, ws, y, status):
        if not _failed(status, y):
            return status
        if material_limit_margin(material, params, y[6] + y[7] + y[8]) < LIMIT_MARGIN:
            return STATUS_EXTENSIBILITY_LIMIT
        if polarization_margin_3d(shape_tensors, params[P_VISCOUS_CONTRAST], y,
                                  ws) < LIMIT_MARGIN:
            return STATUS_SINGULAR_POLARIZATION
        return status
    return impl_3d


specialise_on_literal(failure_cause, _failure_cause_of)
