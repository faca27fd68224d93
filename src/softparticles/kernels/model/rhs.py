"""Right-hand side of the particle ODEs, eqs. (3.19), (3.20), (4.1)-(4.4).

For the state of :mod:`.layout`, ``A`` obeys ``dA/dt = L^p A + A L^pT`` — the content of
(4.1)-(4.3) without the (1 - omega^2) singularity of the spin (4.3). In the principal frame of
``A`` (eigenvalues ``exp(mu_i)``) the Daleckii-Krein formula gives ``dPsi'_ii = 2 D'_ii`` and,
for i != j, with ``d = mu_i - mu_j``, ``dPsi'_ij = D'_ij * d * coth(d / 2) - W'_ij * d``, regular
for a sphere (d -> 0). Everything else is computed in that frame too, where P and R are
orthotropic:

* the elastic stress ``tau_e`` of the state's ``tau`` (:mod:`.materials`);
* ``D'``, ``W'`` from (3.19), (3.20) with the particle's viscosity ratio (:mod:`.polarization`);
* (4.4) ``dtau'/dt = L' tau' + tau' L'^T + (2/G) D'`` with ``L' = D' + W'``.

:func:`rhs` is the entry point: ``rhs(model, t, y, dydt, params, ws)`` with ``model`` a
compile-time ``codes.model_code`` (dimension, shape tensors, material, flow protocol), ``params``
the packed parameters of :mod:`.params` and ``ws`` the scratch of :func:`.layout.new_workspace`.
"""

from __future__ import annotations

import functools
import math

from ..._jit import jit, specialise_on_literal
from ...codes import PROTOCOL_REST, PROTOCOL_STEADY, SHAPE_TENSORS_QUADRATURE, model_parts
from ..math.linalg import eigh3_fast, sym_from_frame3, sym_to_frame3
from ..math.shape_tensors import (
    PAIR_I,
    PAIR_J,
    shape_coefficients_2d_from_ratio,
    shape_coefficients_3d,
    shape_coefficients_quadrature_3d,
)
from .flow import rate_derivative, rate_factor, velocity_gradient, velocity_gradient_in_frame
from .layout import WS_ELASTIC_STRESS, pack_sym3, principal_frame_2d, unpack_sym3
from .materials import elastic_stress_2d, elastic_stress_3d
from .params import P_TWO_OVER_G, P_VISCOUS_CONTRAST
from .polarization import polarization_2d, polarization_3d


@jit
def _d_coth_half(d, exp_i, exp_j):
    """``d * coth(d / 2)`` for ``d = mu_i - mu_j``, given ``exp_i / exp_j = exp(d)``.

    From the exponentials the RHS already has (no tanh); the limit 2 at d = 0 by the Taylor
    series, where the difference of the exponentials would cancel.
    """
    if abs(d) < 1e-3:
        d2 = d * d
        return 2.0 + d2 / 6.0 - d2 * d2 / 360.0
    return d * (exp_i + exp_j) / (exp_i - exp_j)


@jit(inline="always")
def shape_coefficients_at(shape_tensors, mu, s1, p, ps, rs, s2, s3):
    """P and R in the principal frame of an ellipsoid with log squared semi-axes ``mu``.

    ``s1`` gets the squared semi-axes scaled to unit geometric mean (P, R depend on ratios
    only), ``p``, ``ps``, ``rs`` the coefficients (:mod:`..math.shape_tensors`); ``s2``, ``s3``
    are scratch. ``shape_tensors`` is a compile-time ``codes.SHAPE_TENSORS_*``.
    """
    mean_mu = (mu[0] + mu[1] + mu[2]) / 3.0
    for i in range(3):
        s1[i] = math.exp(mu[i] - mean_mu)
    if shape_tensors == SHAPE_TENSORS_QUADRATURE:
        shape_coefficients_quadrature_3d(s1, p, ps, rs, s2)
    else:
        shape_coefficients_3d(s1, p, ps, rs, s2, s3)


@jit
def rhs_3d(shape_tensors, material, protocol, t, y, dydt, params, ws):
    """Time derivative of the 3-D state ``(Psi, tau)`` at time t.

    Parameters
    ----------
    shape_tensors, material, protocol : int
        ``codes.SHAPE_TENSORS_*``, ``codes.MATERIAL_*`` and ``codes.PROTOCOL_*`` (compile-time
        constants: a steady flow's factor g(t) = 1 folds away).
    t : float
    y : float64[12]
        State, see :mod:`.layout`.
    dydt : float64[12]
        Output derivative.
    params : float64[N_PARAMS]
        :mod:`.params`.
    ws : float64[N_WORKSPACE, 3, 3]
        From :func:`.layout.new_workspace`.
    """
    q, d_p, w_p, psi, tau, x, t_p, dpsi, dtau, p = (ws[0], ws[2], ws[3], ws[4], ws[5], ws[6],
                                                    ws[7], ws[8], ws[9], ws[10])
    mu, ps, rs, s1, s2, s3 = ws[1, 0], ws[11, 0], ws[12, 0], ws[13, 0], ws[14, 0], ws[15, 0]
    t_e = ws[WS_ELASTIC_STRESS]
    g = rate_factor(protocol, t, params)
    unpack_sym3(y, 0, psi)
    unpack_sym3(y, 6, tau)
    eigh3_fast(psi, mu, q)

    shape_coefficients_at(shape_tensors, mu, s1, p, ps, rs, s2, s3)

    velocity_gradient_in_frame(q, params, g, x)  # L0' (D0' + W0')
    sym_to_frame3(q, tau, t_p)  # tau'
    elastic_stress_3d(material, params, t_p, t_e)
    polarization_3d(p, ps, rs, x, t_e, params[P_VISCOUS_CONTRAST], d_p, w_p, psi, s2, s3)

    for i in range(3):
        dpsi[i, i] = 2.0 * d_p[i, i]
    for k in range(3):
        i = PAIR_I[k]
        j = PAIR_J[k]
        dmu = mu[i] - mu[j]
        dpsi[i, j] = d_p[i, j] * _d_coth_half(dmu, s1[i], s1[j]) - w_p[i, j] * dmu  # upper

    # (4.4) in the principal frame, L' = D' + W'; symmetric, so the upper triangle only.
    two_over_g = params[P_TWO_OVER_G]
    for i in range(3):
        for j in range(3):
            x[i, j] = d_p[i, j] + w_p[i, j]  # x (L0') is not needed any more: now L'
    for i in range(3):
        for j in range(i, 3):
            acc = two_over_g * d_p[i, j]
            for k in range(3):
                acc += x[i, k] * t_p[k, j] + t_p[i, k] * x[j, k]
            dtau[i, j] = acc

    sym_from_frame3(q, dpsi, psi)
    pack_sym3(psi, dydt, 0)
    sym_from_frame3(q, dtau, tau)
    pack_sym3(tau, dydt, 6)


@jit
def rhs_2d(material, protocol, t, y, dydt, params, ws):
    """Time derivative of the 2-D state (elliptic cylinder in the x1-x2 plane), eq. (A8) content.

    Same equations as :func:`rhs_3d` on the x1-x2 plane, written out in scalars: with the
    principal angle phi of Psi, frame changes only need ``cos 2 phi`` and ``sin 2 phi``, and
    P, R (A7) and ``d coth(d/2)`` all follow from one ``exp``. Always the closed-form (A7).
    """
    g = rate_factor(protocol, t, params)
    q = ws[0]
    mu = ws[1, 0]
    d_p = ws[2]
    w_p = ws[3]
    c2, s2, radius = principal_frame_2d(y[0], y[1], y[2], q, mu)

    # (A7): the axis ratio is b/a = exp((mu1 - mu0)/2) = exp(-radius).
    x = math.exp(-radius)  # = omega = b/a
    p11, p66, r66 = shape_coefficients_2d_from_ratio(x)
    # d coth(d/2) with d = mu0 - mu1 = 2 radius.
    if radius < 5e-4:
        d2 = 4.0 * radius * radius
        g_coth = 2.0 + d2 / 6.0 - d2 * d2 / 360.0
    else:
        x2 = x * x
        g_coth = 2.0 * radius * (1.0 + x2) / (1.0 - x2)

    # Frame change to the principal axes (double-angle form).
    l00 = velocity_gradient(params, g, 0, 0)
    l11 = velocity_gradient(params, g, 1, 1)
    l01 = velocity_gradient(params, g, 0, 1)
    l10 = velocity_gradient(params, g, 1, 0)
    d0_mean = 0.5 * (l00 + l11)
    d0_half = 0.5 * (l00 - l11)
    d0_01 = 0.5 * (l01 + l10)
    w0_01 = 0.5 * (l01 - l10)  # invariant under rotations about x3
    dp00 = d0_mean + c2 * d0_half + s2 * d0_01
    dp11 = d0_mean - c2 * d0_half - s2 * d0_01
    dp01 = -s2 * d0_half + c2 * d0_01
    t_mean = 0.5 * (y[3] + y[4])
    t_half = 0.5 * (y[3] - y[4])
    t01_lab = y[5]
    t00 = t_mean + c2 * t_half + s2 * t01_lab
    t11 = t_mean - c2 * t_half - s2 * t01_lab
    t01 = -s2 * t_half + c2 * t01_lab

    e00, e11, e01 = elastic_stress_2d(material, params, t00, t11, t01)
    d00, d11, d01, w01 = polarization_2d(p11, p66, r66, dp00, dp11, dp01, w0_01, e00, e11, e01,
                                         params[P_VISCOUS_CONTRAST])
    d_p[0, 0] = d00
    d_p[1, 1] = d11
    d_p[0, 1] = d01
    d_p[1, 0] = d01
    w_p[0, 1] = w01
    w_p[1, 0] = -w01

    dpsi00 = 2.0 * d00
    dpsi11 = 2.0 * d11
    dpsi01 = d01 * g_coth - w01 * 2.0 * radius

    # (4.4) in the principal frame, L' = D' + W'.
    two_over_g = params[P_TWO_OVER_G]
    lp01 = d01 + w01
    lp10 = d01 - w01
    dtau00 = 2.0 * (d00 * t00 + lp01 * t01) + two_over_g * d00
    dtau11 = 2.0 * (lp10 * t01 + d11 * t11) + two_over_g * d11
    dtau01 = d00 * t01 + lp01 * t11 + t00 * lp10 + t01 * d11 + two_over_g * d01

    # Back to the lab frame.
    h = 0.5 * (dpsi00 - dpsi11)
    m = 0.5 * (dpsi00 + dpsi11)
    dydt[0] = m + c2 * h - s2 * dpsi01
    dydt[1] = m - c2 * h + s2 * dpsi01
    dydt[2] = s2 * h + c2 * dpsi01
    h = 0.5 * (dtau00 - dtau11)
    m = 0.5 * (dtau00 + dtau11)
    dydt[3] = m + c2 * h - s2 * dtau01
    dydt[4] = m - c2 * h + s2 * dtau01
    dydt[5] = s2 * h + c2 * dtau01


def rhs(model, t, y, dydt, params, ws):
    """``dydt = f(t, y)`` of the model variant ``model`` (a compile-time ``codes.model_code``).

    Compiles only that variant's code: its dimension's right-hand side, its shape-tensor route,
    its material and its flow protocol. Under ``NUMBA_DISABLE_JIT=1`` it runs as Python.
    """
    dim, shape_tensors, material, protocol = model_parts(model)
    if dim == 2:
        rhs_2d(material, protocol, t, y, dydt, params, ws)
    else:
        rhs_3d(shape_tensors, material, protocol, t, y, dydt, params, ws)


def _rhs_of(model):
    """The right-hand side of one model variant, inlined (no call, no reference counting)."""
    dim, shape_tensors, material, protocol = model_parts(model)
    if dim == 2:
        def impl_2d(model, t, y, dydt, params, ws):
            rhs_2d(material, protocol, t, y, dydt, params, ws)
        return impl_2d

    def impl_3d(model, t, y, dydt, params, ws):
        rhs_3d(shape_tensors, material, protocol, t, y, dydt, params, ws)
    return impl_3d


specialise_on_literal(rhs, _rhs_of, inline="always")


def rhs_time_derivative(model, t, y, f, out, params, ws):
    """``out = df/dt`` at ``(t, y)`` at fixed y, given ``f = f(t, y)``: one right-hand side.

    The time enters only through ``g(t)``, and the right-hand side ``F(g, y) = F(0, y) + g
    F_1(y)`` is affine in g: (3.19) and (3.20) are linear systems whose right-hand sides are
    linear in ``L0 = g L_hat`` and in the elastic stress (a function of the state alone), and
    (4.4) and the shape's equation are linear in ``D^p`` and ``W^p``, whatever the material. So
    ``df/dt = g'(t) F_1(y)``, and ``F_1`` follows from ``f`` and one more right-hand side at a
    compile-time rate: ``(f - F(0, y)) / g`` (the rest protocol) where ``|g| >= 1/2``, else
    ``(F(1, y) - f) / (1 - g)`` (the steady protocol), neither dividing by less than 1/2.
    Leaves ``ws`` holding the decomposition of ``y``.
    """
    _, _, _, protocol = model_parts(model)
    g = rate_factor(protocol, t, params)
    dg = rate_derivative(protocol, t, params)
    if abs(g) >= 0.5:
        _rhs_at(model, PROTOCOL_REST, t, y, out, params, ws)
        scale = dg / g
        for i in range(y.shape[0]):
            out[i] = scale * (f[i] - out[i])
    else:
        _rhs_at(model, PROTOCOL_STEADY, t, y, out, params, ws)
        scale = dg / (1.0 - g)
        for i in range(y.shape[0]):
            out[i] = scale * (out[i] - f[i])


def _rhs_at(model, protocol, t, y, dydt, params, ws):
    """:func:`rhs` of ``model``'s dimension, shape tensors and material under ``protocol``."""
    dim, shape_tensors, material, _ = model_parts(model)
    if dim == 2:
        rhs_2d(material, protocol, t, y, dydt, params, ws)
    else:
        rhs_3d(shape_tensors, material, protocol, t, y, dydt, params, ws)


def _rhs_time_derivative_of(model):
    """:func:`rhs_time_derivative` of one model variant (only its dimension's code)."""
    dim, shape_tensors, material, protocol = model_parts(model)
    if dim == 2:
        def impl_2d(model, t, y, f, out, params, ws):
            g = rate_factor(protocol, t, params)
            dg = rate_derivative(protocol, t, params)
            if abs(g) >= 0.5:
                rhs_2d(material, PROTOCOL_REST, t, y, out, params, ws)
                scale = dg / g
                for i in range(y.shape[0]):
                    out[i] = scale * (f[i] - out[i])
            else:
                rhs_2d(material, PROTOCOL_STEADY, t, y, out, params, ws)
                scale = dg / (1.0 - g)
                for i in range(y.shape[0]):
                    out[i] = scale * (out[i] - f[i])
        return impl_2d

    def impl_3d(model, t, y, f, out, params, ws):
        g = rate_factor(protocol, t, params)
        dg = rate_derivative(protocol, t, params)
        if abs(g) >= 0.5:
            rhs_3d(shape_tensors, material, PROTOCOL_REST, t, y, out, params, ws)
            scale = dg / g
            for i in range(y.shape[0]):
                out[i] = scale * (f[i] - out[i])
        else:
            rhs_3d(shape_tensors, material, PROTOCOL_STEADY, t, y, out, params, ws)
            scale = dg / (1.0 - g)
            for i in range(y.shape[0]):
                out[i] = scale * (out[i] - f[i])
    return impl_3d


specialise_on_literal(rhs_time_derivative, _rhs_time_derivative_of, inline="always")


@functools.cache
def compiled_rhs(model):
    """:func:`rhs` of one model variant as a kernel callable from Python or compiled code.

    Returns ``model_rhs(t, y, dydt, params, ws)`` (the variant a closure constant).
    """

    @jit
    def model_rhs(t, y, dydt, params, ws):
        rhs(model, t, y, dydt, params, ws)

    return model_rhs
