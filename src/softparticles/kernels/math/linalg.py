"""Small dense linear algebra for 3x3 (and 2x2) tensors, allocation-free."""

from __future__ import annotations

import math

from ..._jit import jit

#: Machine epsilon of float64.
EPS = 2.220446049250313e-16
#: LU: a pivot below this multiple of eps * max|entry| counts as zero.
SINGULAR_PIVOT_REL = 64.0
# Jacobi stops when the off-diagonal sum of squares is below this fraction of the total.
_JACOBI_REL_OFF = 1e-34
_JACOBI_MAX_SWEEPS = 30


@jit
def eigh3(m, w, v):
    """Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations.

    Jacobi is accurate for the eigenvectors of nearly degenerate matrices (a nearly spherical
    particle), where closed-form cubic solutions are not.

    Parameters
    ----------
    m : float64[3, 3]
        Symmetric input; overwritten (left nearly diagonal).
    w : float64[3]
        Output eigenvalues (unordered).
    v : float64[3, 3]
        Output eigenvectors as columns, a proper rotation (det +1).
    """
    for i in range(3):
        for j in range(3):
            v[i, j] = 1.0 if i == j else 0.0
    for _ in range(_JACOBI_MAX_SWEEPS):
        off = m[0, 1] * m[0, 1] + m[0, 2] * m[0, 2] + m[1, 2] * m[1, 2]
        diag = m[0, 0] * m[0, 0] + m[1, 1] * m[1, 1] + m[2, 2] * m[2, 2]
        if off <= _JACOBI_REL_OFF * (diag + off) or off == 0.0:
            break
        for pair in range(3):
            if pair == 0:
                p, q, r = 0, 1, 2
            elif pair == 1:
                p, q, r = 0, 2, 1
            else:
                p, q, r = 1, 2, 0
            apq = m[p, q]
            if apq == 0.0:
                continue
            theta = (m[q, q] - m[p, p]) / (2.0 * apq)
            if abs(theta) > 1e150:
                t = 0.5 / theta
            else:
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
            c = 1.0 / math.sqrt(t * t + 1.0)
            s = t * c
            tau = s / (1.0 + c)
            m[p, p] -= t * apq
            m[q, q] += t * apq
            m[p, q] = 0.0
            m[q, p] = 0.0
            g = m[r, p]
            h = m[r, q]
            m[r, p] = g - s * (h + g * tau)
            m[p, r] = m[r, p]
            m[r, q] = h + s * (g - h * tau)
            m[q, r] = m[r, q]
            for k in range(3):
                g = v[k, p]
                h = v[k, q]
                v[k, p] = g - s * (h + g * tau)
                v[k, q] = h + s * (g - h * tau)
    w[0] = m[0, 0]
    w[1] = m[1, 1]
    w[2] = m[2, 2]


@jit
def copy_vector(src, dst):
    """``dst[:] = src`` elementwise, for 1-D arrays."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@jit
def copy_matrix(src, dst):
    """``dst[:, :] = src`` elementwise, for 2-D arrays."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]


@jit
def to_frame3(q, m, out):
    """``out = Q^T M Q`` for a general 3x3 ``M`` as two products (90 flops, not 243)."""
    for j in range(3):
        # Column j of M Q, then Q^T times it.
        t0 = m[0, 0] * q[0, j] + m[0, 1] * q[1, j] + m[0, 2] * q[2, j]
        t1 = m[1, 0] * q[0, j] + m[1, 1] * q[1, j] + m[1, 2] * q[2, j]
        t2 = m[2, 0] * q[0, j] + m[2, 1] * q[1, j] + m[2, 2] * q[2, j]
        for i in range(3):
            out[i, j] = q[0, i] * t0 + q[1, i] * t1 + q[2, i] * t2


@jit
def sym_to_frame3(q, m, out):
    """``out = Q^T M Q`` for a symmetric 3x3 ``M``: only the upper triangle is formed (75 flops).

    ``out`` is filled symmetric; ``m``'s upper triangle is read.
    """
    m00, m11, m22 = m[0, 0], m[1, 1], m[2, 2]
    m01, m02, m12 = m[0, 1], m[0, 2], m[1, 2]
    for j in range(3):
        t0 = m00 * q[0, j] + m01 * q[1, j] + m02 * q[2, j]
        t1 = m01 * q[0, j] + m11 * q[1, j] + m12 * q[2, j]
        t2 = m02 * q[0, j] + m12 * q[1, j] + m22 * q[2, j]
        for i in range(j + 1):
            v = q[0, i] * t0 + q[1, i] * t1 + q[2, i] * t2
            out[i, j] = v
            out[j, i] = v


@jit
def sym_from_frame3(q, m, out):
    """``out = Q M Q^T`` for a symmetric 3x3 ``M`` (upper triangle read), 75 flops.

    The frame change of :func:`sym_to_frame3` with ``Q^T`` (a view, no copy).
    """
    sym_to_frame3(q.T, m, out)


@jit
def solve3(m, r, out):
    """Solve the 3x3 system ``m @ out = r`` by Cramer's rule (m well conditioned here)."""
    c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
    c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
    c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
    det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
    inv = 1.0 / det
    c10 = m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]
    c11 = m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]
    c12 = m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]
    c20 = m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]
    c21 = m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]
    c22 = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    out[0] = (c00 * r[0] + c10 * r[1] + c20 * r[2]) * inv
    out[1] = (c01 * r[0] + c11 * r[1] + c21 * r[2]) * inv
    out[2] = (c02 * r[0] + c12 * r[1] + c22 * r[2]) * inv


# Below this relative eigenvalue gap the closed form's eigenvectors lose digits (error ~ eps / gap):
# fall back to Jacobi.
_FAST_MIN_GAP = 1e-3


@jit
def _null_vector(m, lam):
    """Unit vector (a 3-tuple) spanning the null space of ``m - lam I``, lam a simple eigenvalue."""
    a00 = m[0, 0] - lam
    a11 = m[1, 1] - lam
    a22 = m[2, 2] - lam
    a01 = m[0, 1]
    a02 = m[0, 2]
    a12 = m[1, 2]
    # Cross products of pairs of rows; the largest is the best conditioned.
    x0 = a01 * a12 - a02 * a11
    x1 = a02 * a01 - a00 * a12
    x2 = a00 * a11 - a01 * a01
    y0 = a01 * a22 - a02 * a12
    y1 = a02 * a02 - a00 * a22
    y2 = a00 * a12 - a01 * a02
    z0 = a11 * a22 - a12 * a12
    z1 = a12 * a02 - a01 * a22
    z2 = a01 * a12 - a11 * a02
    nx = x0 * x0 + x1 * x1 + x2 * x2
    ny = y0 * y0 + y1 * y1 + y2 * y2
    nz = z0 * z0 + z1 * z1 + z2 * z2
    if nx >= ny and nx >= nz:
        inv = 1.0 / math.sqrt(nx)
        return x0 * inv, x1 * inv, x2 * inv
    if ny >= nz:
        inv = 1.0 / math.sqrt(ny)
        return y0 * inv, y1 * inv, y2 * inv
    inv = 1.0 / math.sqrt(nz)
    return z0 * inv, z1 * inv, z2 * inv


@jit
def eigh3_fast(m, w, v):
    """Symmetric 3x3 eigen-decomposition: closed form when the spectrum is well separated.

    Eigenvalues by the trigonometric solution of the characteristic cubic (Smith 1961),
    eigenvectors by cross products of rows of ``m - lambda I``; when two eigenvalues are closer
    than ``_FAST_MIN_GAP`` (relative), where those eigenvectors would lose accuracy, it calls
    :func:`eigh3` (Jacobi). Same outputs as :func:`eigh3` (``m`` may be overwritten).
    """
    a00 = m[0, 0]
    a11 = m[1, 1]
    a22 = m[2, 2]
    a01 = m[0, 1]
    a02 = m[0, 2]
    a12 = m[1, 2]
    qm = (a00 + a11 + a22) / 3.0
    b00 = a00 - qm
    b11 = a11 - qm
    b22 = a22 - qm
    off = a01 * a01 + a02 * a02 + a12 * a12
    p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0
    scale = max(1.0, abs(qm) + math.sqrt(p2))
    if p2 <= (_FAST_MIN_GAP * scale) ** 2:
        eigh3(m, w, v)
        return
    p = math.sqrt(p2)
    det_b = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
             + a02 * (a01 * a12 - b11 * a02))
    r = 0.5 * det_b / (p2 * p)
    r = max(-1.0, min(1.0, r))
    phi = math.acos(r) / 3.0
    l1 = qm + 2.0 * p * math.cos(phi)
    l3 = qm + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    l2 = 3.0 * qm - l1 - l3
    if min(l1 - l2, l2 - l3) < _FAST_MIN_GAP * scale:
        eigh3(m, w, v)
        return
    e0, e1, e2 = _null_vector(m, l1)
    v[0, 0], v[1, 0], v[2, 0] = e0, e1, e2
    f0, f1, f2 = _null_vector(m, l3)
    # Orthogonalise against the first (both are accurate; this removes rounding).
    d = e0 * f0 + e1 * f1 + e2 * f2
    x0 = f0 - d * e0
    x1 = f1 - d * e1
    x2 = f2 - d * e2
    inv = 1.0 / math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    v[0, 2], v[1, 2], v[2, 2] = x0 * inv, x1 * inv, x2 * inv
    # Middle axis completes a right-handed frame: e2 = e3 x e1.
    v[0, 1] = v[1, 2] * v[2, 0] - v[2, 2] * v[1, 0]
    v[1, 1] = v[2, 2] * v[0, 0] - v[0, 2] * v[2, 0]
    v[2, 1] = v[0, 2] * v[1, 0] - v[1, 2] * v[0, 0]
    w[0] = l1
    w[1] = l2
    w[2] = l3


@jit
def lu_factor_small(a, pivots):
    """In-place LU factorisation with partial pivoting, ``P a = L U`` (Doolittle).

    Parameters
    ----------
    a : float64[n, n]
        Matrix; overwritten by ``L`` (strictly below the diagonal, unit diagonal implied) and
        ``U`` (above it, with the reciprocals of its diagonal on the diagonal: six solves per
        factorisation make multiplications pay). Meant for small n (<= 12): no blocking.
    pivots : int64[n]
        Output: row ``k`` was swapped with row ``pivots[k] >= k`` at elimination step k.

    Returns
    -------
    int
        0 on success; ``k + 1`` if the pivot of column k is non-finite or numerically zero
        (``|pivot| <= 64 eps max|a_ij|``), in which case ``a`` is partly factored and must not
        be used.
    """
    n = a.shape[0]
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(a[i, j]))
    tiny = SINGULAR_PIVOT_REL * EPS * scale
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            v = abs(a[i, k])
            if v > big:
                big = v
                p = i
        pivots[k] = p
        # `not big > tiny` also catches NaN (and the zero matrix, where tiny = 0).
        if not big > tiny or not math.isfinite(big):
            return k + 1
        if p != k:
            for j in range(n):
                tmp = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = tmp
        inv_pivot = 1.0 / a[k, k]
        for i in range(k + 1, n):
            m = a[i, k] * inv_pivot
            a[i, k] = m
            if m != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= m * a[k, j]
        a[k, k] = inv_pivot  # stored inverted: the solves then multiply instead of divide
    return 0


@jit
def lu_solve_small(lu, pivots, b):
    """Solve ``a x = b`` in place (b becomes x) from :func:`lu_factor_small`'s output.

    Parameters
    ----------
    lu : float64[n, n]
        Factors from :func:`lu_factor_small` (which must have returned 0).
    pivots : int64[n]
        Row interchanges from :func:`lu_factor_small`.
    b : float64[n]
        Right-hand side on entry, solution on return.
    """
    n = lu.shape[0]
    for k in range(n):
        p = pivots[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(1, n):  # L y = P b, unit diagonal
        acc = b[i]
        for j in range(i):
            acc -= lu[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):  # U x = y
        acc = b[i]
        for j in range(i + 1, n):
            acc -= lu[i, j] * b[j]
        b[i] = acc * lu[i, i]
