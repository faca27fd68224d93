"""A straightforward numba right-hand side for the 3-D model: what a user would write first.

Issue 7 sets the engine's targets against numbalsoda "on the prototype right-hand side": a plain
numba transcription of the model (eigen-decomposition of the shape tensor, Carlson's R_D,
dense 3x3 algebra, small arrays allocated in every call). This module is that
prototype, written from the paper's formulas independently of the package's kernels, so that
baseline 3 can be run both on it and on the package's own right-hand side.

State ``y`` (12 values, lab frame): the shape tensor ``A`` (eigenvalues the squared semi-axes)
as (11, 22, 33, 12, 13, 23), then the extra stress ``tau`` in the same order. Per call:

* ``A = Q diag(a_i^2) Q^T`` by a cyclic Jacobi eigen-solver;
* Mura's integrals ``I_i = (4 pi / 3) a1 a2 a3 R_D(a_j^2, a_k^2, a_i^2)``,
  ``I_ij = (I_j - I_i) / (a_i^2 - a_j^2)``, ``3 I_ii + sum_j I_ij = 4 pi / a_i^2``;
* the components of ``P = S:K / 2``, ``R = Pi:K / 2`` (S, Pi the incompressible Eshelby
  tensors, Mura (11.16), (11.41); K the deviatoric projector) in the principal frame;
* there, with D0, W0, tau turned into that frame by 3x3 products: (3.19)
  ``(I - 2P) D = D0 - P tau`` (a 3x3 solve on the diagonal, scalars off it) and
  (3.16)/(3.18)/(3.20) ``W = W0 - R (tau - 2D)``, turned back to the lab frame;
* ``dA/dt = L A + A L^T`` ((4.1)-(4.3)) and (4.4) ``dtau/dt = L tau + tau L^T + (2/G) D``.

No special path for nearly equal axes (``I_ij`` then loses digits): the W3 cases start with
distinct axes.
"""

from __future__ import annotations

import math

import numba
import numpy as np

PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


@numba.njit(cache=True)
def carlson_rd(x, y, z):
    """Carlson's ``R_D(x, y, z)`` by duplication (Carlson 1995; the series of Numerical Recipes)."""
    total = 0.0
    fac = 1.0
    while True:
        sx, sy, sz = math.sqrt(x), math.sqrt(y), math.sqrt(z)
        lam = sx * (sy + sz) + sy * sz
        total += fac / (sz * (z + lam))
        fac *= 0.25
        x = 0.25 * (x + lam)
        y = 0.25 * (y + lam)
        z = 0.25 * (z + lam)
        ave = 0.2 * (x + y + 3.0 * z)
        dx = (ave - x) / ave
        dy = (ave - y) / ave
        dz = (ave - z) / ave
        if max(abs(dx), abs(dy), abs(dz)) < 1.5e-3:
            break
    ea = dx * dy
    eb = dz * dz
    ec = ea - eb
    ed = ea - 6.0 * eb
    ee = ed + ec + ec
    c1, c2, c3, c4 = 3.0 / 14.0, 1.0 / 6.0, 9.0 / 22.0, 3.0 / 26.0
    c5, c6 = 0.25 * c3, 1.5 * c4
    series = 1.0 + ed * (-c1 + c5 * ed - c6 * dz * ee) + dz * (c2 * ee + dz * (-c3 * ec
                                                                              + dz * c4 * ea))
    return 3.0 * total + fac * series / (ave * math.sqrt(ave))


@numba.njit(cache=True)
def shape_coefficients(a2):
    """The principal-frame components of P and R that act on a symmetric tensor.

    From the Eshelby tensors S, Pi with ``P = S:K / 2``, ``R = Pi:K / 2``: on the diagonal
    ``(P X)_ii = sum_k p_diag[i, k] X_kk`` with ``p_diag[i, k] = (S_iikk - sum_m S_iimm / 3) / 2``;
    off it ``(P X)_ij = S_ijij X_ij`` and ``(R X)_ij = Pi_ijij X_ij``.

    Returns
    -------
    p_diag, p_off, r_off : float64[3, 3]
    """
    abc = math.sqrt(a2[0] * a2[1] * a2[2])
    ii = np.empty(3)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        ii[i] = 4.0 * math.pi / 3.0 * abc * carlson_rd(a2[j], a2[k], a2[i])
    iij = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            if i != j:
                iij[i, j] = (ii[j] - ii[i]) / (a2[i] - a2[j])
    for i in range(3):
        off = 0.0
        for j in range(3):
            if j != i:
                off += iij[i, j]
        iij[i, i] = (4.0 * math.pi / a2[i] - off) / 3.0
    s_diag = np.empty((3, 3))  # S_iikk (Mura (11.16), nu = 1/2)
    p_off = np.zeros((3, 3))  # S_ijij
    r_off = np.zeros((3, 3))  # Pi_ijij (Mura (11.41))
    for i in range(3):
        for k in range(3):
            if i == k:
                s_diag[i, i] = 3.0 * a2[i] * iij[i, i] / (4.0 * math.pi)
            else:
                s_diag[i, k] = a2[k] * iij[i, k] / (4.0 * math.pi)
                p_off[i, k] = (a2[i] + a2[k]) * iij[i, k] / (8.0 * math.pi)
                r_off[i, k] = (ii[k] - ii[i]) / (8.0 * math.pi)
    p_diag = np.empty((3, 3))
    for i in range(3):
        row_mean = (s_diag[i, 0] + s_diag[i, 1] + s_diag[i, 2]) / 3.0
        for k in range(3):
            p_diag[i, k] = 0.5 * (s_diag[i, k] - row_mean)
    return p_diag, p_off, r_off


@numba.njit(cache=True)
def jacobi_eigh(a):
    """Eigenvalues and eigenvectors (columns) of a symmetric 3x3 matrix by cyclic Jacobi.

    numba's ``numpy.linalg.eigh`` costs about 1.9 us on a 3x3 matrix here (LAPACK with its
    copies and workspace query), more than the rest of the right-hand side together.
    """
    a = a.copy()
    v = np.eye(3)
    for _ in range(50):
        off = a[0, 1] ** 2 + a[0, 2] ** 2 + a[1, 2] ** 2
        if off <= 1e-32 * (a[0, 0] ** 2 + a[1, 1] ** 2 + a[2, 2] ** 2):
            break
        for p in range(2):
            for q in range(p + 1, 3):
                if a[p, q] == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * a[p, q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):  # A J
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(3):  # J^T (A J)
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(3):  # V J
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p] = c * vkp - s * vkq
                    v[k, q] = s * vkp + c * vkq
    return np.array([a[0, 0], a[1, 1], a[2, 2]]), v


@numba.njit(cache=True)
def matmul(a, b):
    """``a @ b`` for 3x3 matrices (numba's ``@`` calls BLAS: about 170 ns each here)."""
    out = np.zeros((3, 3))
    for i in range(3):
        for k in range(3):
            for j in range(3):
                out[i, j] += a[i, k] * b[k, j]
    return out


@numba.njit(cache=True)
def solve3(m, b):
    """``m x = b`` for a 3x3 matrix by Cramer's rule."""
    det = (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
           - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
           + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))
    x = np.empty(3)
    for c in range(3):
        mc = m.copy()
        for r in range(3):
            mc[r, c] = b[r]
        x[c] = (mc[0, 0] * (mc[1, 1] * mc[2, 2] - mc[1, 2] * mc[2, 1])
                - mc[0, 1] * (mc[1, 0] * mc[2, 2] - mc[1, 2] * mc[2, 0])
                + mc[0, 2] * (mc[1, 0] * mc[2, 1] - mc[1, 1] * mc[2, 0])) / det
    return x


@numba.njit(cache=True)
def prototype_rhs(y, dydt, l0, two_over_g):
    """Time derivative of ``(A, tau)``; ``l0`` the 3x3 velocity gradient, ``two_over_g = 2/G``."""
    a = np.empty((3, 3))
    tau = np.empty((3, 3))
    for m in range(6):
        i, j = PAIRS[m]
        a[i, j] = a[j, i] = y[m]
        tau[i, j] = tau[j, i] = y[6 + m]
    a2, q = jacobi_eigh(a)
    p_diag, p_off, r_off = shape_coefficients(a2)
    # Everything in the principal frame, where P and R are orthotropic.
    qt = q.T.copy()
    d0 = matmul(qt, matmul(0.5 * (l0 + l0.T), q))
    w0 = matmul(qt, matmul(0.5 * (l0 - l0.T), q))
    tau_p = matmul(qt, matmul(tau, q))
    # (3.19), diagonal part: a 3x3 solve.
    lhs = np.eye(3) - 2.0 * p_diag
    rhs_diag = np.empty(3)
    for i in range(3):
        rhs_diag[i] = d0[i, i]
        for k in range(3):
            rhs_diag[i] -= p_diag[i, k] * tau_p[k, k]
    d_diag = solve3(lhs, rhs_diag)
    d = np.zeros((3, 3))
    w = np.zeros((3, 3))
    for i in range(3):
        d[i, i] = d_diag[i]
        for j in range(3):
            if i != j:
                # (3.19) off the diagonal, then (3.16)/(3.18)/(3.20).
                d[i, j] = (d0[i, j] - p_off[i, j] * tau_p[i, j]) / (1.0 - 2.0 * p_off[i, j])
                w[i, j] = w0[i, j] - r_off[i, j] * (tau_p[i, j] - 2.0 * d[i, j])
    d_lab = matmul(q, matmul(d, qt))
    lp = d_lab + matmul(q, matmul(w, qt))
    lpt = lp.T.copy()
    da = matmul(lp, a) + matmul(a, lpt)
    dtau = matmul(lp, tau) + matmul(tau, lpt) + two_over_g * d_lab
    for m in range(6):
        i, j = PAIRS[m]
        dydt[m] = da[i, j]
        dydt[6 + m] = dtau[i, j]
