"""Shape tensors P and R of an ellipsoid, eq. (3.17), in the particle's principal axes.

In principal axes P and R are orthotropic, so a kernel returns only their independent entries:

* ``p[i, k] = P_iikk`` (3x3; rows and columns sum to zero: P:I = 0 and tr(P:X) = 0),
* ``ps[k] = P_ijij`` and ``rs[k] = R_ijij`` for the axis pairs ``PAIRS[k] = (i, j)``
  = (0, 1), (0, 2), (1, 2).  ``P_ijij = P_ijji = P_jiij`` and ``R_ijij = R_ijji = -R_jiij``.

Two independent routes compute them:

* :func:`shape_coefficients_3d` — closed form. With Mura's depolarization integrals
  ``I_i = (4 pi / 3) a1 a2 a3 R_D(a_j^2, a_k^2, a_i^2)`` and ``I_ij``, ``P = S:K / 2`` and
  ``R = Pi:K / 2`` where S, Pi are the incompressible Eshelby tensors and K the deviatoric
  projector (see ``shared/notes/physics.md``):
  ``P_iikk = (a_k^2 I_ik - I_i) / (8 pi)`` (k != i), ``P_ijij = (a_i^2 + a_j^2) I_ij / (16 pi)``,
  ``R_ijij = (I_j - I_i) / (16 pi)``.
* :func:`shape_coefficients_quadrature_3d` — the surface integral (3.17) itself, evaluated on
  the first octant of the unit sphere with Gauss-Legendre rules after sinh maps that resolve the
  peak of ``|Z xi|^-3`` for axis ratios up to 1e3.

The 2-D elliptic cylinder has the closed forms (A7), :func:`shape_coefficients_2d`.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from .carlson import carlson_rd_cyclic, carlson_rd_dx

FOUR_PI = 4.0 * math.pi

# Axis pairs (i, j) with i < j and the remaining axis k, in the order used by ps and rs.
PAIR_I = (0, 0, 1)
PAIR_J = (1, 2, 2)
PAIR_K = (2, 1, 0)

# Below this relative difference of two squared axes, I_ij comes from the derivative of R_D
# instead of the divided difference (I_j - I_i) / (a_i^2 - a_j^2), which loses
# log10(1 / difference) digits.
NEAR_EQUAL = 1e-2

# Quadrature order of the (3.17) sphere integral in each of the two octant coordinates.
QUADRATURE_ORDER = 96
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(QUADRATURE_ORDER)
# Map Gauss-Legendre from [-1, 1] to [0, 1].
_GL_NODES01 = np.ascontiguousarray(0.5 * (_GL_NODES + 1.0))
_GL_WEIGHTS01 = np.ascontiguousarray(0.5 * _GL_WEIGHTS)


@jit
def depolarization_integrals(x, i_single, i_pair):
    """Mura's depolarization integrals of an ellipsoid with squared semi-axes ``x``.

    Parameters
    ----------
    x : float64[3]
        Squared semi-axes, normalised or not (the integrals scale as documented by Mura).
    i_single : float64[3]
        Output ``I_i``; they sum to 4 pi.
    i_pair : float64[3]
        Output ``I_ij`` for the pairs ``PAIRS``.
    """
    x0 = x[0]
    x1 = x[1]
    x2 = x[2]
    abc = math.sqrt(x0 * x1 * x2)
    rd0, rd1, rd2 = carlson_rd_cyclic(x0, x1, x2)
    scale = FOUR_PI / 3.0 * abc
    i_single[0] = scale * rd0
    i_single[1] = scale * rd1
    i_single[2] = scale * rd2
    for k in range(3):
        i = PAIR_I[k]
        j = PAIR_J[k]
        m = PAIR_K[k]
        diff = x[i] - x[j]
        if abs(diff) > NEAR_EQUAL * 0.5 * (x[i] + x[j]):
            i_pair[k] = (i_single[j] - i_single[i]) / diff
        else:
            # I_ij = -(8 pi / 3) abc dR_D(x_i, x_m, x_j)/dx_i, no cancellation.
            i_pair[k] = -2.0 * scale * carlson_rd_dx(x[i], x[m], x[j])


@jit
def _coefficients_from_integrals(x, i_single, i_pair, p, ps, rs):
    """Assemble p, ps, rs from Mura's integrals (P = S:K/2, R = Pi:K/2)."""
    inv8pi = 1.0 / (2.0 * FOUR_PI)
    for k in range(3):
        i = PAIR_I[k]
        j = PAIR_J[k]
        iij = i_pair[k]
        p[i, j] = (x[j] * iij - i_single[i]) * inv8pi
        p[j, i] = (x[i] * iij - i_single[j]) * inv8pi
        ps[k] = (x[i] + x[j]) * iij * 0.5 * inv8pi
        rs[k] = (i_single[j] - i_single[i]) * 0.5 * inv8pi
    for i in range(3):
        p[i, i] = 0.0
        row = 0.0
        for k in range(3):
            row += p[i, k]
        p[i, i] = -row


@jit
def shape_coefficients_3d(x, p, ps, rs, i_single, i_pair):
    """Closed-form P and R of an ellipsoid in its principal axes.

    Parameters
    ----------
    x : float64[3]
        Squared semi-axes (any common scale; P and R depend on ratios only).
    p : float64[3, 3]
        Output ``P_iikk``.
    ps, rs : float64[3]
        Output ``P_ijij`` and ``R_ijij`` for ``PAIRS``.
    i_single, i_pair : float64[3]
        Scratch (left holding ``I_i`` and ``I_ij``).
    """
    depolarization_integrals(x, i_single, i_pair)
    _coefficients_from_integrals(x, i_single, i_pair, p, ps, rs)


@jit
def _h_component(i, j, p, q, xi):
    """H_ijpq(xi) of eq. (3.13): F_ip xi_j xi_q symmetrised in (ij) and (pq), F = I - xi xi."""
    f_ip = (1.0 if i == p else 0.0) - xi[i] * xi[p]
    f_jp = (1.0 if j == p else 0.0) - xi[j] * xi[p]
    f_iq = (1.0 if i == q else 0.0) - xi[i] * xi[q]
    f_jq = (1.0 if j == q else 0.0) - xi[j] * xi[q]
    return 0.25 * (f_ip * xi[j] * xi[q] + f_jp * xi[i] * xi[q]
                   + f_iq * xi[j] * xi[p] + f_jq * xi[i] * xi[p])


@jit
def _t_component(i, j, p, q, xi):
    """T_ijpq(xi) of eq. (3.13): F_ip xi_j xi_q antisymmetrised in [ij], symmetrised in (pq)."""
    f_ip = (1.0 if i == p else 0.0) - xi[i] * xi[p]
    f_jp = (1.0 if j == p else 0.0) - xi[j] * xi[p]
    f_iq = (1.0 if i == q else 0.0) - xi[i] * xi[q]
    f_jq = (1.0 if j == q else 0.0) - xi[j] * xi[q]
    return 0.25 * (f_ip * xi[j] * xi[q] - f_jp * xi[i] * xi[q]
                   + f_iq * xi[j] * xi[p] - f_jq * xi[i] * xi[p])


@jit
def shape_coefficients_quadrature_3d(x, p, ps, rs, xi):
    """P and R by quadrature of eq. (3.17) over the unit sphere, in principal axes.

    The integrand is even in every component of xi for the entries returned, so the first octant
    is integrated (times 8). With the pole on the longest axis l, ``xi_l = t`` and the azimuth
    ``phi`` measured from the middle axis m, ``|Z xi|^-3`` peaks at ``t = 0``, ``phi = pi/2``
    (xi along the shortest axis s) with widths ``a_s/a_l`` and ``a_s/a_m``; the substitutions
    ``t = eps sinh(u)`` and ``pi/2 - phi = delta sinh(v)`` make it smooth for any axis ratio.

    Parameters
    ----------
    x : float64[3]
        Squared semi-axes.
    p, ps, rs : outputs as in :func:`shape_coefficients_3d`.
    xi : float64[3]
        Scratch.
    """
    # Order the axes: l longest, m middle, s shortest.
    l_ax = 0
    s_ax = 0
    for k in range(1, 3):
        if x[k] > x[l_ax]:
            l_ax = k
        if x[k] < x[s_ax]:
            s_ax = k
    if l_ax == s_ax:
        s_ax = 1 if l_ax == 0 else 0
    m_ax = 3 - l_ax - s_ax
    a_l = math.sqrt(x[l_ax])
    a_m = math.sqrt(x[m_ax])
    a_s = math.sqrt(x[s_ax])
    eps = a_s / a_l
    delta = a_s / a_m
    u_max = math.asinh(1.0 / eps)
    v_max = math.asinh(0.5 * math.pi / delta)
    det_z = a_l * a_m * a_s

    for i in range(3):
        for k in range(3):
            p[i, k] = 0.0
        ps[i] = 0.0
        rs[i] = 0.0

    n = _GL_NODES01.shape[0]
    for iu in range(n):
        u = u_max * _GL_NODES01[iu]
        t = eps * math.sinh(u)
        if t > 1.0:
            t = 1.0
        wt = u_max * _GL_WEIGHTS01[iu] * eps * math.cosh(u)
        st = math.sqrt(max(0.0, 1.0 - t * t))
        for iv in range(n):
            v = v_max * _GL_NODES01[iv]
            psi = delta * math.sinh(v)
            if psi > 0.5 * math.pi:
                continue
            wv = v_max * _GL_WEIGHTS01[iv] * delta * math.cosh(v)
            phi = 0.5 * math.pi - psi
            xi[l_ax] = t
            xi[m_ax] = st * math.cos(phi)
            xi[s_ax] = st * math.sin(phi)
            zx2 = x[0] * xi[0] * xi[0] + x[1] * xi[1] * xi[1] + x[2] * xi[2] * xi[2]
            w = 8.0 * det_z / FOUR_PI * wt * wv / (zx2 * math.sqrt(zx2))
            for i in range(3):
                for k in range(3):
                    p[i, k] += w * _h_component(i, i, k, k, xi)
            for k in range(3):
                i = PAIR_I[k]
                j = PAIR_J[k]
                ps[k] += w * _h_component(i, j, i, j, xi)
                rs[k] += w * _t_component(i, j, i, j, xi)


@jit
def shape_coefficients_2d(half_log_ratio):
    """Closed forms (A7) for an elliptic cylinder, in its principal axes.

    Parameters
    ----------
    half_log_ratio : float
        ``v = ln(a/b) / 2``, with a the semi-axis along principal direction 0.

    Returns
    -------
    p11, p66, r66 : float
        ``P_1111 = P_2222 = -P_1122 = omega / (2 (1 + omega)^2)``,
        ``P_1212 = (1 + omega^2) / (4 (1 + omega)^2)`` and
        ``R_1212 = (1 - omega) / (4 (1 + omega))``, omega = b/a; see
        :func:`shape_coefficients_2d_from_ratio`.
    """
    return shape_coefficients_2d_from_ratio(math.exp(-2.0 * half_log_ratio))


@jit
def shape_coefficients_2d_from_ratio(omega):
    """(A7) from the axis ratio ``omega = b/a`` (any positive value).

    Written as ``omega / (1 + omega)^2 = 1 / (4 cosh^2 v)`` and ``(1 - omega)/(1 + omega) =
    tanh v`` (v = ln(a/b)/2), which stay accurate for extreme ratios.
    """
    quarter_sech2 = omega / ((1.0 + omega) * (1.0 + omega))
    p11 = 0.5 * quarter_sech2
    p66 = 0.25 * (1.0 - 2.0 * quarter_sech2)
    r66 = 0.25 * (1.0 - omega) / (1.0 + omega)
    return p11, p66, r66
