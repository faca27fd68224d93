"""Public access to the shape tensors P and R (eq. 3.17) as full fourth-order arrays."""

from __future__ import annotations

import numpy as np

from . import checks

METHODS = ("closed_form", "quadrature")


def shape_tensors(axes, method="closed_form", orientation=None):
    """Shape tensors P and R of an ellipsoid (3 axes) or elliptic cylinder (2 axes).

    Parameters
    ----------
    axes : sequence of float
        Semi-axes (a, b, c) of an ellipsoid or (a, b) of an elliptic cylinder's cross-section.
    method : str
        ``"closed_form"`` (Carlson integrals; (A7) in 2-D) or ``"quadrature"`` (the surface
        integral (3.17) evaluated numerically; 3-D only).
    orientation : array_like, optional
        Rotation whose columns are the directions of the axes; the tensors are then returned in
        the lab frame, ``P'_ijkl = Q_ia Q_jb Q_kc Q_ld P_abcd``. Principal axes by default.

    Returns
    -------
    P, R : ndarray, shape (d, d, d, d)
        ``D^p = D0 - P Xi`` and ``W^p = W0 - R Xi`` (eq. 3.16) with ``(P X)_ij = P_ijkl X_kl``.
    """
    from .kernels.math.shape_tensors import (
        PAIR_I,
        PAIR_J,
        shape_coefficients_2d,
        shape_coefficients_3d,
        shape_coefficients_quadrature_3d,
    )

    arr = np.asarray(axes, dtype=float).reshape(-1)
    dim = arr.size
    if dim not in (2, 3):
        raise ValueError(f"axes: expected 2 or 3 semi-axes, got {dim}")
    arr = checks.semi_axes(arr, dim)
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if dim == 2:
        if method != "closed_form":
            raise ValueError("method: the 2-D shape tensors exist in closed form (A7) only")
        p11, p66, r66 = shape_coefficients_2d(0.5 * np.log(arr[0] / arr[1]))
        p = np.array([[p11, -p11], [-p11, p11]])
        ps = np.array([p66])
        rs = np.array([r66])
        pairs = ((0, 1),)
    else:
        x = arr**2 / np.exp(np.mean(np.log(arr**2)))
        p = np.zeros((3, 3))
        ps = np.zeros(3)
        rs = np.zeros(3)
        if method == "closed_form":
            shape_coefficients_3d(x, p, ps, rs, np.zeros(3), np.zeros(3))
        else:
            shape_coefficients_quadrature_3d(x, p, ps, rs, np.zeros(3))
        pairs = tuple(zip(PAIR_I, PAIR_J, strict=True))
    big_p = np.zeros((dim,) * 4)
    big_r = np.zeros((dim,) * 4)
    for i in range(dim):
        for k in range(dim):
            big_p[i, i, k, k] = p[i, k]
    for n, (i, j) in enumerate(pairs):
        for a, b in ((i, j), (j, i)):
            for c, d in ((i, j), (j, i)):
                big_p[a, b, c, d] = ps[n]
        # R is antisymmetric in its first pair and symmetric in its second.
        for c, d in ((i, j), (j, i)):
            big_r[i, j, c, d] = rs[n]
            big_r[j, i, c, d] = -rs[n]
    if orientation is not None:
        q = checks.orientation(orientation, dim)[:dim, :dim]
        big_p = np.einsum("ia,jb,kc,ld,abcd->ijkl", q, q, q, q, big_p)
        big_r = np.einsum("ia,jb,kc,ld,abcd->ijkl", q, q, q, q, big_r)
    return big_p, big_r
