"""The particle's strain rate and spin from its stress: the polarization solve (3.16)-(3.20).

For a Kelvin-Voigt particle, stress ``-p I + 2 kappa D^p + tau_e`` with kappa the viscosity
ratio (particle / fluid) and tau_e the elastic stress, the stress polarization against the fluid
is ``Xi = tau_e + 2 (kappa - 1) D^p`` (the seed's (3.18) ``tau - 2 D^p`` at kappa = 0), and the
Eshelby-type relations (3.16) ``D^p = D0 - P Xi``, ``W^p = W0 - R Xi`` become

* (3.19) ``(I + 2 (kappa - 1) P) D^p = D0 - P tau_e``,
* (3.20) ``W^p = W0 - R (tau_e + 2 (kappa - 1) D^p)``

(``../shared/notes/extensions.md``). P's eigenvalues on symmetric traceless tensors lie in
[0, 1/2], so the system is invertible for kappa >= 0 except for degenerate (needle- or
disc-like) shapes at kappa < 1. Both are solved in the particle's principal frame, where P and R
are orthotropic (:mod:`...math.shape_tensors`): a 3x3 system on the diagonal, scalars off it.

The argument ``contrast`` is ``2 (kappa - 1)`` (``params.P_VISCOUS_CONTRAST``). Every term is
written as ``x + contrast * y``, which at kappa = 0 (contrast exactly -2) is the seed's
``x - 2 y`` bit for bit.
"""

from __future__ import annotations

from ..._jit import jit
from ..math.linalg import solve3
from ..math.shape_tensors import PAIR_I, PAIR_J


@jit
def polarization_3d(p, ps, rs, l0_p, tau_e, contrast, d_p, w_p, m, r, s):
    """``D^p`` and ``W^p`` of (3.19), (3.20) in the principal frame.

    Parameters
    ----------
    p, ps, rs : float64[3, 3], float64[3], float64[3]
        The shape tensors' entries ``P_iikk``, ``P_ijij``, ``R_ijij`` (``PAIR_I``, ``PAIR_J``).
    l0_p : float64[3, 3]
        The far-field velocity gradient in the principal frame.
    tau_e : float64[3, 3]
        The elastic stress in the principal frame.
    contrast : float
        ``2 (kappa - 1)``.
    d_p, w_p : float64[3, 3]
        Output.
    m, r, s : float64[3, 3], float64[3], float64[3]
        Scratch.
    """
    # Diagonal: (delta_ik + c P_iikk) D'_kk = D0'_ii - P_iikk tau'_kk, c = 2 (kappa - 1).
    for i in range(3):
        acc = l0_p[i, i]
        for k in range(3):
            acc -= p[i, k] * tau_e[k, k]
            m[i, k] = (1.0 if i == k else 0.0) + contrast * p[i, k]
        r[i] = acc
    solve3(m, r, s)
    for i in range(3):
        d_p[i, i] = s[i]
        w_p[i, i] = 0.0
    two_contrast = 2.0 * contrast
    for k in range(3):
        i = PAIR_I[k]
        j = PAIR_J[k]
        d0_ij = 0.5 * (l0_p[i, j] + l0_p[j, i])
        w0_ij = 0.5 * (l0_p[i, j] - l0_p[j, i])
        # Off the diagonal: (1 + 2 c P_ijij) D'_ij = D0'_ij - 2 P_ijij tau'_ij, and (3.20)
        # W'_ij = W0'_ij - 2 R_ijij (tau'_ij + c D'_ij).
        d_ij = (d0_ij - 2.0 * ps[k] * tau_e[i, j]) / (1.0 + two_contrast * ps[k])
        w_ij = w0_ij - 2.0 * rs[k] * (tau_e[i, j] + contrast * d_ij)
        d_p[i, j] = d_ij
        d_p[j, i] = d_ij
        w_p[i, j] = w_ij
        w_p[j, i] = -w_ij


@jit(inline="always")
def polarization_2d(p11, p66, r66, d00_far, d11_far, d01_far, w01_far, t00, t11, t01, contrast):
    """(3.19), (3.20) for the elliptic cylinder in its principal frame, in scalars.

    ``D'`` is traceless, so ``(I + c P)`` acts on the diagonal as the factor
    ``1 + 2 c P_1111`` (c = ``contrast`` = 2 (kappa - 1)). Arguments: the (A7) coefficients, the
    far field's strain rate and spin, the elastic stress, c. Returns
    ``(D'_11, D'_22, D'_12, W'_12)``.
    """
    shear_diff = t00 - t11
    two_contrast = 2.0 * contrast
    inv = 1.0 / (1.0 + two_contrast * p11)
    d00 = (d00_far - p11 * shear_diff) * inv
    d11 = (d11_far + p11 * shear_diff) * inv
    d01 = (d01_far - 2.0 * p66 * t01) / (1.0 + two_contrast * p66)
    w01 = w01_far - 2.0 * r66 * (t01 + contrast * d01)
    return d00, d11, d01, w01

