"""Far-field flows: named velocity gradients and the checks every user-given one must pass.

Convention: ``L0[i, j] = du_i/dx_j`` at unit rate; x1 is the flow direction, x2 the gradient
direction and x3 the vorticity direction of simple shear.
"""

from __future__ import annotations

import numpy as np

from .checks import finite_float, real_array

FLOWS = ("shear", "planar_extension", "uniaxial_extension", "biaxial_extension", "mixed")

_NAMED = {
    "shear": [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    "planar_extension": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.0]],
    "uniaxial_extension": [[1.0, 0.0, 0.0], [0.0, -0.5, 0.0], [0.0, 0.0, -0.5]],
    "biaxial_extension": [[-1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.5]],
}

TRACE_TOLERANCE = 1e-12


def named_velocity_gradient(flow: str, lam: float | None = None) -> np.ndarray:
    """Velocity gradient (3x3) of a named flow at unit rate.

    Parameters
    ----------
    flow : str
        One of :data:`FLOWS`. ``"mixed"`` is ``[[0, 1, 0], [lam, 0, 0], [0, 0, 0]]``: lam = 0
        simple shear, 1 planar extension (at rate 1 along the diagonals), -1 solid rotation.
    lam : float, optional
        Flow-type parameter in [-1, 1], required for ``"mixed"`` and refused otherwise.
    """
    if not isinstance(flow, str) or flow not in FLOWS:
        raise ValueError(f"flow: unknown flow {flow!r}; expected one of {', '.join(FLOWS)}")
    if flow == "mixed":
        if lam is None:
            raise ValueError("lam: the 'mixed' flow needs lam in [-1, 1]")
        return mixed_velocity_gradients(np.array([finite_float(lam, "lam")]))[0]
    if lam is not None:
        raise ValueError(f"lam: only the 'mixed' flow takes lam, not {flow!r}")
    return np.array(_NAMED[flow], dtype=float)


def mixed_velocity_gradients(lam) -> np.ndarray:
    """Velocity gradients (m, 3, 3) of the ``"mixed"`` flow, ``[[0, 1, 0], [lam, 0, 0], 0]``.

    Vectorised over ``lam`` (m values in [-1, 1]); valid in 2-D and 3-D as they are.
    """
    lam = np.asarray(lam, dtype=float).reshape(-1)
    outside = ~((lam >= -1.0) & (lam <= 1.0))
    if outside.any():
        raise ValueError(f"lam: must lie in [-1, 1], got {lam[outside][0]}")
    out = np.zeros((lam.size, 3, 3))
    out[:, 0, 1] = 1.0
    out[:, 1, 0] = lam
    return out


def check_velocity_gradient(l0, dim: int, name: str = "velocity_gradient") -> np.ndarray:
    """Validate a user velocity gradient and return it as a 3x3 float array.

    A 2x2 matrix is accepted for ``dim=2``; a 3x3 matrix in 2-D contributes its upper-left
    block, which must be traceless on its own, and nothing else.
    """
    arr = real_array(l0, name, "a matrix of numbers")
    if arr.shape not in ((3, 3), (2, 2)):
        raise ValueError(f"{name}: expected a 3x3 (or, in 2-D, 2x2) matrix, got shape {arr.shape}")
    if arr.shape == (2, 2) and dim == 3:
        raise ValueError(f"{name}: a 2x2 matrix needs dim=2; give a 3x3 matrix for dim=3")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    out = np.zeros((3, 3))
    if dim == 2:
        block = arr[:2, :2]
        if arr.shape == (3, 3) and np.any(arr[2, :] != 0.0) | np.any(arr[:, 2] != 0.0):
            raise ValueError(
                f"{name}: a 2-D (plane) flow may not have x3 components; the third row and "
                "column must be zero"
            )
        out[:2, :2] = block
    else:
        out[:, :] = arr
    scale = max(1.0, float(np.max(np.abs(out))))
    trace = float(np.trace(out))
    if abs(trace) > TRACE_TOLERANCE * scale:
        what = "its x1-x2 block " if dim == 2 else ""
        raise ValueError(
            f"{name}: {what}must be traceless (incompressible flow), trace = {trace:.3g}"
        )
    if not np.any(out):
        raise ValueError(f"{name}: the velocity gradient is zero (no flow)")
    return out


def resolve_flow(flow, lam, velocity_gradient, dim: int) -> np.ndarray:
    """The 3x3 velocity gradient of a flow given by name or explicitly, validated for ``dim``."""
    if velocity_gradient is not None:
        if lam is not None:
            raise ValueError("lam: not used with an explicit velocity_gradient")
        return check_velocity_gradient(velocity_gradient, dim)
    l0 = named_velocity_gradient(flow, lam)
    try:
        return check_velocity_gradient(l0, dim, name="flow")
    except ValueError:
        raise ValueError(
            f"flow: {flow!r} has no plane (2-D) version; use dim=3 or a plane flow"
        ) from None
