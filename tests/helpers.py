"""Small shared helpers for the tests (not references: those live in naive.py)."""

import numpy as np

from softparticles.api import initial_state
from softparticles.checks import rotation_from_angles

SHEAR = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
SYM3 = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def random_rotation(rng, dim=3):
    q, r = np.linalg.qr(rng.normal(size=(dim, dim)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def log_spd(m):
    w, v = np.linalg.eigh(m)
    return v @ np.diag(np.log(w)) @ v.T


def exp_sym(m):
    w, v = np.linalg.eigh(m)
    return v @ np.diag(np.exp(w)) @ v.T


def pack_state(dim, shape_tensor, tau):
    """(A, tau) -> kernel state (Psi = log A, tau) as unique components."""
    psi = log_spd(shape_tensor)
    if dim == 2:
        return np.array([psi[0, 0], psi[1, 1], psi[0, 1], tau[0, 0], tau[1, 1], tau[0, 1]])
    return np.array([psi[i, j] for i, j in SYM3] + [tau[i, j] for i, j in SYM3])


def unpack_state(dim, y):
    """Kernel state -> (A, tau) as dim x dim matrices."""
    psi = np.zeros((dim, dim))
    tau = np.zeros((dim, dim))
    if dim == 2:
        psi[0, 0], psi[1, 1], psi[0, 1] = y[0], y[1], y[2]
        tau[0, 0], tau[1, 1], tau[0, 1] = y[3], y[4], y[5]
    else:
        for k, (i, j) in enumerate(SYM3):
            psi[i, j] = y[k]
            tau[i, j] = y[6 + k]
    psi = np.triu(psi) + np.triu(psi, 1).T
    tau = np.triu(tau) + np.triu(tau, 1).T
    return exp_sym(psi), tau


def frame_from_angles(angles):
    return rotation_from_angles(*angles)


__all__ = ["SHEAR", "exp_sym", "frame_from_angles", "initial_state", "log_spd", "pack_state",
           "random_rotation", "unpack_state"]
