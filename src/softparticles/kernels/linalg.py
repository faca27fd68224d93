"""Small dense linear algebra for 3x3 (and 2x2) tensors, allocation-free."""

from __future__ import annotations

import math

from .._jit import jit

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
def to_frame(q, m, out, n):
    """``out = Q^T M Q`` on the leading n x n block (components of M in the frame Q)."""
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for a in range(n):
                qa_i = q[a, i]
                for b in range(n):
                    acc += qa_i * m[a, b] * q[b, j]
            out[i, j] = acc


@jit
def from_frame(q, m, out, n):
    """``out = Q M Q^T`` on the leading n x n block (frame components back to the lab)."""
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for a in range(n):
                qi_a = q[i, a]
                for b in range(n):
                    acc += qi_a * m[a, b] * q[j, b]
            out[i, j] = acc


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
