"""The ODE state of a particle and the model's scratch, eqs. (3.19), (3.20), (4.1)-(4.4).

State (lab frame, unique components of symmetric tensors):

* 3-D, 12 values: ``Psi = log A`` as (11, 22, 33, 12, 13, 23), then the stress ``tau`` in the
  same order.
* 2-D, 6 values: ``Psi`` as (11, 22, 12), then ``tau`` as (11, 22, 12).

``A`` is the particle's shape tensor, particle = {x : x^T A^-1 x <= 1}, so its eigenvalues are
the squared semi-axes and its eigenvectors the axes' directions. ``tau = (B - I) / G`` is the
left Cauchy-Green tensor B in stress units: for the seed's neo-Hookean particle it is the
elastic stress itself, and every material computes its elastic stress from it
(:mod:`.materials`). ``Psi = log A`` keeps every axis to relative accuracy even at aspect
ratios of 1e3, with ``tr Psi = log det A`` an exactly linear (so exactly conserved) invariant.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ..math.linalg import eigh3_fast

N_STATE_3D = 12
N_STATE_2D = 6

# Slots of the model workspace (new_workspace); vectors are row 0 of their slot.
WS_AXES = 0  # principal axes of Psi (columns)
WS_LOG_AXES = 1  # log squared semi-axes (row 0)
WS_STRAIN_RATE = 2  # D^p in the principal frame
WS_SPIN = 3  # W^p in the principal frame
WS_ELASTIC_STRESS = 16  # the elastic stress in the principal frame (3-D)
N_WORKSPACE = 17


def n_state(dim: int) -> int:
    """Length of the state vector in ``dim`` dimensions."""
    return N_STATE_2D if dim == 2 else N_STATE_3D


@jit(allocates=True)
def new_workspace():
    """Scratch for one right-hand side (allocate once per case, reuse every step).

    Returns
    -------
    float64[N_WORKSPACE, 3, 3]
        After :func:`.rhs.rhs`, ``ws[WS_AXES]`` holds the principal axes (columns),
        ``ws[WS_LOG_AXES, 0]`` the logs of the squared semi-axes, ``ws[WS_STRAIN_RATE]`` and
        ``ws[WS_SPIN]`` the particle strain rate and vorticity in the principal frame. The other
        slots are the right-hand side's own scratch. One array rather than a tuple, so that each
        of the many calls passes one argument.
    """
    return np.zeros((N_WORKSPACE, 3, 3))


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
    """The stress ``tau`` of a state as a lab-frame 3x3 matrix (zero third row/column in 2-D)."""
    if dim == 2:
        for r in range(3):
            for c in range(3):
                tau[r, c] = 0.0
        unpack_sym2(y, 3, tau)
    else:
        unpack_sym3(y, 6, tau)


@jit
def pack_state(dim, psi, tau, y):
    """The state vector of lab-frame ``Psi`` and ``tau`` (3x3, upper triangles read)."""
    if dim == 2:
        y[0] = psi[0, 0]
        y[1] = psi[1, 1]
        y[2] = psi[0, 1]
        y[3] = tau[0, 0]
        y[4] = tau[1, 1]
        y[5] = tau[0, 1]
    else:
        y[0] = psi[0, 0]
        y[1] = psi[1, 1]
        y[2] = psi[2, 2]
        y[3] = psi[0, 1]
        y[4] = psi[0, 2]
        y[5] = psi[1, 2]
        y[6] = tau[0, 0]
        y[7] = tau[1, 1]
        y[8] = tau[2, 2]
        y[9] = tau[0, 1]
        y[10] = tau[0, 2]
        y[11] = tau[1, 2]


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
def eig_log_shape(dim, y, m, q, mu):
    """Eigen-decomposition of ``Psi = log A`` from a state vector (no RHS evaluation).

    ``q`` gets the axes' directions (columns), ``mu`` the log squared semi-axes; ``m`` is
    scratch. In 2-D the third axis is x3 with ``mu[2] = 0``.
    """
    if dim == 2:
        principal_frame_2d(y[0], y[1], y[2], q, mu)
    else:
        unpack_sym3(y, 0, m)
        eigh3_fast(m, mu, q)
