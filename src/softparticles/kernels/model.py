"""Right-hand side of the particle ODEs, eqs. (3.19), (3.20), (4.1)-(4.4).

State (lab frame, unique components of symmetric tensors):

* 3-D, 12 values: ``Psi = log A`` as (11, 22, 33, 12, 13, 23), then the extra stress ``tau`` in
  the same order.
* 2-D, 6 values: ``Psi`` as (11, 22, 12), then ``tau`` as (11, 22, 12).

``A`` is the particle's shape tensor, particle = {x : x^T A^-1 x <= 1}, so its eigenvalues are the
squared semi-axes and its eigenvectors the axes' directions. ``A`` obeys
``dA/dt = L^p A + A L^pT`` — the content of (4.1)-(4.3) without the (1 - omega^2) singularity of
the spin (4.3) — and ``Psi = log A`` keeps every axis to relative accuracy even at aspect ratios
of 1e3, with ``tr Psi = log det A`` an exactly linear (so exactly conserved) invariant.

In the principal frame of ``A`` (eigenvalues ``exp(mu_i)``) the Daleckii-Krein formula gives
``dPsi'_ii = 2 D'_ii`` and, for i != j, with ``d = mu_i - mu_j``,
``dPsi'_ij = D'_ij * d * coth(d / 2) - W'_ij * d``, regular for a sphere (d -> 0).
Everything else is computed in that frame too, where P and R are orthotropic:

* (3.19) ``(I - 2P) D' = D0' - P tau'`` — a 3x3 solve on the diagonal, scalar off it;
* (3.16)/(3.18)/(3.20) ``W' = W0' - R (tau' - 2 D')``;
* (4.4) ``dtau'/dt = L' tau' + tau' L'^T + (2/G) D'`` with ``L' = D' + W'``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, specialise_on_literal
from .linalg import eigh3_fast, solve3, sym_from_frame3, sym_to_frame3, to_frame3
from .shape_tensors import (
    PAIR_I,
    PAIR_J,
    shape_coefficients_2d_from_ratio,
    shape_coefficients_3d,
    shape_coefficients_quadrature_3d,
)

PR_CLOSED_FORM = 0
PR_QUADRATURE = 1

N_STATE_3D = 12
N_STATE_2D = 6


@jit(allocates=True)
def new_workspace():
    """Scratch for one right-hand side (allocate once per thread, reuse every step).

    Returns
    -------
    float64[16, 3, 3]
        Slots ``0 q, 1 mu, 2 d_p, 3 w_p, 4 psi, 5 tau, 6 x, 7 y, 8 dpsi, 9 dtau, 10 p, 11 ps,
        12 rs, 13 s1, 14 s2, 15 s3``; the vectors (mu, ps, rs, s1-s3) are row 0 of their slot.
        After :func:`rhs_3d`/:func:`rhs_2d`, ``ws[0]`` holds the principal axes (columns),
        ``ws[1, 0]`` the logs of the squared semi-axes, ``ws[2]`` and ``ws[3]`` the particle
        strain rate and vorticity in the principal frame. One array rather than a tuple of
        16, so that each of the many calls passes one array instead of 16.
    """
    return np.zeros((16, 3, 3))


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


@jit
def unpack_sym3(y, offset, m):
    """Unique components (11, 22, 33, 12, 13, 23) at ``y[offset:]`` into a 3x3 matrix."""
    m[0, 0] = y[offset]
    m[1, 1] = y[offset + 1]
    m[2, 2] = y[offset + 2]
    m[0, 1] = y[offset + 3]
    m[1, 0] = y[offset + 3]
    m[0, 2] = y[offset + 4]
    m[2, 0] = y[offset + 4]
    m[1, 2] = y[offset + 5]
    m[2, 1] = y[offset + 5]


@jit
def pack_sym3(m, y, offset):
    """Inverse of :func:`unpack_sym3` (symmetrising)."""
    y[offset] = m[0, 0]
    y[offset + 1] = m[1, 1]
    y[offset + 2] = m[2, 2]
    y[offset + 3] = 0.5 * (m[0, 1] + m[1, 0])
    y[offset + 4] = 0.5 * (m[0, 2] + m[2, 0])
    y[offset + 5] = 0.5 * (m[1, 2] + m[2, 1])


@jit
def unpack_sym2(y, offset, m):
    """Unique components (11, 22, 12) at ``y[offset:]`` into the upper-left 2x2 of ``m``."""
    m[0, 0] = y[offset]
    m[1, 1] = y[offset + 1]
    m[0, 1] = y[offset + 2]
    m[1, 0] = y[offset + 2]


@jit
def pack_sym2(m, y, offset):
    """Inverse of :func:`unpack_sym2` (symmetrising)."""
    y[offset] = m[0, 0]
    y[offset + 1] = m[1, 1]
    y[offset + 2] = 0.5 * (m[0, 1] + m[1, 0])


@jit
def unpack_stress(dim, y, tau):
    """The extra stress of a state as a lab-frame 3x3 matrix (zero third row/column in 2-D)."""
    if dim == 2:
        for r in range(3):
            for c in range(3):
                tau[r, c] = 0.0
        unpack_sym2(y, 3, tau)
    else:
        unpack_sym3(y, 6, tau)


@jit
def rhs_3d(y, dydt, l0, two_over_g, pr_method, ws):
    """Time derivative of the 3-D state ``(Psi, tau)``.

    Parameters
    ----------
    y : float64[12]
        State, see the module docstring.
    dydt : float64[12]
        Output derivative.
    l0 : float64[3, 3]
        Far-field velocity gradient, ``l0[i, j] = du_i/dx_j`` (traceless).
    two_over_g : float
        ``2 / G`` (eq. 4.4).
    pr_method : int
        ``PR_CLOSED_FORM`` or ``PR_QUADRATURE``.
    ws : float64[16, 3, 3]
        From :func:`new_workspace`.
    """
    q, d_p, w_p, psi, tau, x, t_p, dpsi, dtau, p = (ws[0], ws[2], ws[3], ws[4], ws[5], ws[6],
                                                    ws[7], ws[8], ws[9], ws[10])
    mu, ps, rs, s1, s2, s3 = ws[1, 0], ws[11, 0], ws[12, 0], ws[13, 0], ws[14, 0], ws[15, 0]
    unpack_sym3(y, 0, psi)
    unpack_sym3(y, 6, tau)
    eigh3_fast(psi, mu, q)

    # Squared semi-axes scaled to unit geometric mean: P, R depend on ratios only.
    mean_mu = (mu[0] + mu[1] + mu[2]) / 3.0
    for i in range(3):
        s1[i] = math.exp(mu[i] - mean_mu)
    if pr_method == PR_QUADRATURE:
        shape_coefficients_quadrature_3d(s1, p, ps, rs, s2)
    else:
        shape_coefficients_3d(s1, p, ps, rs, s2, s3)

    to_frame3(q, l0, x)  # L0' (D0' + W0')
    sym_to_frame3(q, tau, t_p)  # tau'

    # (3.19), diagonal: (delta_ik - 2 P_iikk) D'_kk = D0'_ii - P_iikk tau'_kk.
    for i in range(3):
        acc = x[i, i]
        for k in range(3):
            acc -= p[i, k] * t_p[k, k]
            psi[i, k] = (1.0 if i == k else 0.0) - 2.0 * p[i, k]
        s2[i] = acc
    solve3(psi, s2, s3)
    for i in range(3):
        d_p[i, i] = s3[i]
        w_p[i, i] = 0.0
        dpsi[i, i] = 2.0 * s3[i]

    for k in range(3):
        i = PAIR_I[k]
        j = PAIR_J[k]
        d0_ij = 0.5 * (x[i, j] + x[j, i])
        w0_ij = 0.5 * (x[i, j] - x[j, i])
        # (3.19) off the diagonal: (1 - 4 P_ijij) D'_ij = D0'_ij - 2 P_ijij tau'_ij.
        d_ij = (d0_ij - 2.0 * ps[k] * t_p[i, j]) / (1.0 - 4.0 * ps[k])
        # (3.20): W'_ij = W0'_ij - 2 R_ijij (tau'_ij - 2 D'_ij).
        w_ij = w0_ij - 2.0 * rs[k] * (t_p[i, j] - 2.0 * d_ij)
        d_p[i, j] = d_ij
        d_p[j, i] = d_ij
        w_p[i, j] = w_ij
        w_p[j, i] = -w_ij
        dmu = mu[i] - mu[j]
        dpsi[i, j] = d_ij * _d_coth_half(dmu, s1[i], s1[j]) - w_ij * dmu  # upper triangle

    # (4.4) in the principal frame, L' = D' + W'; symmetric, so the upper triangle only.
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
def principal_frame_2d(psi00, psi11, psi01, q, mu):
    """Principal axes of the 2x2 ``Psi = log A``.

    Fills ``q`` (columns: long axis, short axis, x3) and ``mu`` (log squared semi-axes, long
    first, 0 for x3); returns ``(cos 2 phi, sin 2 phi, radius)`` with phi the angle of the long
    axis and ``radius = (mu0 - mu1)/2``.
    """
    half_diff = 0.5 * (psi00 - psi11)
    radius = math.sqrt(half_diff * half_diff + psi01 * psi01)
    mid = 0.5 * (psi00 + psi11)
    if radius > 0.0:
        c2 = half_diff / radius  # cos 2 phi
        s2 = psi01 / radius  # sin 2 phi
    else:
        c2 = 1.0
        s2 = 0.0
    # Half angle phi in (-pi/2, pi/2], so cos phi >= 0; pick the well-conditioned branch.
    if c2 >= 0.0:
        c = math.sqrt(0.5 * (1.0 + c2))
        s = 0.5 * s2 / c
    else:
        s = math.sqrt(0.5 * (1.0 - c2))
        if s2 < 0.0:
            s = -s
        c = 0.5 * s2 / s
    for i in range(3):
        for j in range(3):
            q[i, j] = 0.0
    q[0, 0] = c
    q[1, 0] = s
    q[0, 1] = -s
    q[1, 1] = c
    q[2, 2] = 1.0
    mu[0] = mid + radius
    mu[1] = mid - radius
    mu[2] = 0.0
    return c2, s2, radius


@jit
def rhs_2d(y, dydt, l0, two_over_g, pr_method, ws):
    """Time derivative of the 2-D state (elliptic cylinder in the x1-x2 plane), eq. (A8) content.

    Same equations as :func:`rhs_3d` on the x1-x2 plane, written out in scalars: with the
    principal angle phi of Psi, frame changes only need ``cos 2 phi`` and ``sin 2 phi``, and
    P, R (A7) and ``d coth(d/2)`` all follow from one ``exp``. ``pr_method`` is accepted for a
    uniform signature (2-D always uses the closed form).
    """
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
    l00 = l0[0, 0]
    l11 = l0[1, 1]
    d0_mean = 0.5 * (l00 + l11)
    d0_half = 0.5 * (l00 - l11)
    d0_01 = 0.5 * (l0[0, 1] + l0[1, 0])
    w0_01 = 0.5 * (l0[0, 1] - l0[1, 0])  # invariant under rotations about x3
    dp00 = d0_mean + c2 * d0_half + s2 * d0_01
    dp11 = d0_mean - c2 * d0_half - s2 * d0_01
    dp01 = -s2 * d0_half + c2 * d0_01
    t_mean = 0.5 * (y[3] + y[4])
    t_half = 0.5 * (y[3] - y[4])
    t01_lab = y[5]
    t00 = t_mean + c2 * t_half + s2 * t01_lab
    t11 = t_mean - c2 * t_half - s2 * t01_lab
    t01 = -s2 * t_half + c2 * t01_lab

    # (3.19): D' is traceless, so (I - 2P) acts on the diagonal as the factor 1 - 4 P_1111.
    shear_diff = t00 - t11
    inv = 1.0 / (1.0 - 4.0 * p11)
    d00 = (dp00 - p11 * shear_diff) * inv
    d11 = (dp11 + p11 * shear_diff) * inv
    d01 = (dp01 - 2.0 * p66 * t01) / (1.0 - 4.0 * p66)
    # (3.20)
    w01 = w0_01 - 2.0 * r66 * (t01 - 2.0 * d01)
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
    l01 = d01 + w01
    l10 = d01 - w01
    dtau00 = 2.0 * (d00 * t00 + l01 * t01) + two_over_g * d00
    dtau11 = 2.0 * (l10 * t01 + d11 * t11) + two_over_g * d11
    dtau01 = d00 * t01 + l01 * t11 + t00 * l10 + t01 * d11 + two_over_g * d01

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


@jit
def rhs(dim, y, dydt, l0, two_over_g, pr_method, ws):
    """Dispatch to :func:`rhs_2d` or :func:`rhs_3d`.

    Compiled for a literal ``dim`` (as the batch kernels call it), only the chosen one is
    typed and compiled, see :func:`_rhs_of_dim`.
    """
    _rhs_of_dim(dim, y, dydt, l0, two_over_g, pr_method, ws)


def _rhs_of_dim(dim, y, dydt, l0, two_over_g, pr_method, ws):
    """The plain branch on ``dim``.

    Runs as Python with ``NUMBA_DISABLE_JIT=1`` and is what numba compiles for a run-time
    ``dim`` (Python callers, ``simulate``); a literal ``dim`` compiles :func:`_rhs_for_dim`.
    """
    if dim == 2:
        rhs_2d(y, dydt, l0, two_over_g, pr_method, ws)
    else:
        rhs_3d(y, dydt, l0, two_over_g, pr_method, ws)


def _rhs_for_dim(dim_value):
    """The kernel of a literal ``dim``; inlined, so no call (and no reference counting) is added.

    Without it every 2-D kernel would type and compile rhs_3d with its shape-tensor and
    eigen-solver callees (about 5 s of a 2-D batch kernel's cold compile).
    """
    chosen = rhs_2d if dim_value == 2 else rhs_3d

    def literal_impl(dim, y, dydt, l0, two_over_g, pr_method, ws):
        chosen(y, dydt, l0, two_over_g, pr_method, ws)

    return literal_impl


specialise_on_literal(_rhs_of_dim, _rhs_for_dim, inline="always")
