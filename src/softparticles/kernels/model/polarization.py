"""The particle's strain rate and spin from its stress: the polarization solve (3.16)-(3.20).

The stress polarization of the particle against the fluid is ``Xi = tau_e - 2 D^p`` (3.18), and
the Eshelby-type relations (3.16) ``D^p = D0 - P Xi``, ``W^p = W0 - R Xi`` become

* (3.19) ``(I - 2 P) D^p = D0 - P tau_e``,
* (3.20) ``W^p = W0 - R (tau_e - 2 D^p)``.

Both are solved in the particle's principal frame, where P and R are orthotropic
(:mod:`...math.shape_tensors`): a 3x3 system on the diagonal, scalars off it.
"""

from __future__ import annotations

from ..._jit import jit
from ..math.linalg import solve3
from ..math.shape_tensors import PAIR_I, PAIR_J


@jit
def polarization_3d(p, ps, rs, l0_p, tau_e, d_p, w_p, m, r, s):
    """``D^p`` and ``W^p`` of (3.19), (3.20) in the principal frame.

    Parameters
    ----------
    p, ps, rs : float64[3, 3], float64[3], float64[3]
        The shape tensors' entries ``P_iikk``, ``P_ijij``, ``R_ijij`` (``PAIR_I``, ``PAIR_J``).
    l0_p : float64[3, 3]
        The far-field velocity gradient in the principal frame.
    tau_e : float64[3, 3]
        The elastic stress in the principal frame.
    d_p, w_p : float64[3, 3]
        Output.
    m, r, s : float64[3, 3], float64[3], float64[3]
        Scratch.
    """
    # Diagonal: (delta_ik - 2 P_iikk) D'_kk = D0'_ii - P_iikk tau'_kk.
    for i in range(3):
        acc = l0_p[i, i]
        for k in range(3):
            acc -= p[i, k] * tau_e[k, k]
            m[i, k] = (1.0 if i == k else 0.0) - 2.0 * p[i, k]
        r[i] = acc
    solve3(m, r, s)
    for i in range(3):
        d_p[i, i] = s[i]
        w_p[i, i] = 0.0
    for k in range(3):
        i = PAIR_I[k]
        j = PAIR_J[k]
        d0_ij = 0.5 * (l0_p[i, j] + l0_p[j, i])
        w0_ij = 0.5 * (l0_p[i, j] - l0_p[j, i])
        # Off the diagonal: (1 - 4 P_ijij) D'_ij = D0'_ij - 2 P_ijij tau'_ij, and (3.20)
        # W'_ij = W0'_ij - 2 R_ijij (tau'_ij - 2 D'_ij).
        d_ij = (d0_ij - 2.0 * ps[k] * tau_e[i, j]) / (1.0 - 4.0 * ps[k])
        w_ij = w0_ij - 2.0 * rs[k] * (tau_e[i, j] - 2.0 * d_ij)
        d_p[i, j] = d_ij
        d_p[j, i] = d_ij
        w_p[i, j] = w_ij
        w_p[j, i] = -w_ij


@jit(inline="always")
def polarization_2d(p11, p66, r66, d00_far, d11_far, d01_far, w01_far, t00, t11, t01):
    """(3.19), (3.20) for the elliptic cylinder in its principal frame, in scalars.

    ``D'`` is traceless, so ``(I - 2P)`` acts on the diagonal as the factor ``1 - 4 P_1111``.
    Arguments: the (A7) coefficients, the far field's strain rate and spin, the elastic stress.
    Returns ``(D'_11, D'_22, D'_12, W'_12)``.
    """
    shear_diff = t00 - t11
    inv = 1.0 / (1.0 - 4.0 * p11)
    d00 = (d00_far - p11 * shear_diff) * inv
    d11 = (d11_far + p11 * shear_diff) * inv
    d01 = (d01_far - 2.0 * p66 * t01) / (1.0 - 4.0 * p66)
    w01 = w01_far - 2.0 * r66 * (t01 - 2.0 * d01)
    return d00, d11, d01, w01
