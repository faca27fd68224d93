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


def model_rhs(dim, G, l0=SHEAR, shape_tensors=0, protocol="steady", viscosity_ratio=0.0,
              material=0, Jm=np.inf, **protocol_params):
    """``f(y, t)`` of the package's right-hand side (a compiled kernel) for the flow ``l0``.

    A steady flow by default; ``protocol`` and its parameters (``omega``, ``t_off``) as for
    ``pack_params``. ``material`` is a ``codes.MATERIAL_*`` (``Jm`` its Gent extensibility).
    """
    from softparticles.codes import PROTOCOL_LABELS, model_code
    from softparticles.kernels.model.layout import new_workspace
    from softparticles.kernels.model.params import pack_params
    from softparticles.kernels.model.rhs import compiled_rhs

    kernel = compiled_rhs(model_code(dim, shape_tensors, material,
                                     PROTOCOL_LABELS.index(protocol)))
    params = pack_params(G, l0, viscosity_ratio, Jm, **protocol_params)
    ws = new_workspace()

    def f(y, t=0.0):
        out = np.empty_like(y)
        kernel(float(t), np.ascontiguousarray(y, dtype=float), out, params, ws)
        return out

    f.ws = ws  # after a call: the principal axes (ws[0]), D^p (ws[2]) and W^p (ws[3])
    return f


def run_trajectory(dim, stepper, G, y0, frame, mu0, t_out, rtol=1e-10, atol=1e-12, h_fixed=0.0,
                   max_steps=10**7, l0=SHEAR, h_max=np.inf, protocol="steady",
                   viscosity_ratio=0.0, material=0, Jm=np.inf, **protocol_params):
    """The trajectory kernel from ``y0``; returns ``(status, y_out, stats)``.

    A steady flow by default; ``protocol`` and its parameters, the material and viscosity
    ratio as for :func:`model_rhs`.
    """
    from softparticles.codes import PROTOCOL_LABELS, model_code
    from softparticles.kernels.drivers.trajectory import N_OBSERVABLES, integrate_trajectory
    from softparticles.kernels.model.params import pack_params

    t_out = np.asarray(t_out, dtype=float)
    m, n = len(t_out), y0.size
    y_out = np.full((m, n), np.nan)
    stats = np.zeros(4, dtype=np.int64)
    status = integrate_trajectory(
        model_code(dim, 0, material, PROTOCOL_LABELS.index(protocol)), stepper,
        pack_params(G, l0, viscosity_ratio, Jm, **protocol_params),
        np.ascontiguousarray(y0, dtype=float),
        np.ascontiguousarray(frame, dtype=float), mu0, t_out, rtol, atol, h_max, max_steps,
        h_fixed, y_out, np.full((m, 3, 3), np.nan), np.full((m, 3), np.nan),
        np.full((m, 3, 3), np.nan), np.full(m, np.nan), np.full((m, N_OBSERVABLES), np.nan),
        stats)
    return status, y_out, stats


def bind_model(kernel, dim, shape_tensors=0):
    """``kernel`` with its first argument, the model variant, bound to a compile-time constant.

    The kernels take the model (``codes.model_code``) as a literal; called from Python with a
    plain int they would not compile. The wrapper takes the kernel's other arguments.
    """
    import inspect

    import numba

    from softparticles.codes import model_code

    names = list(inspect.signature(kernel.py_func).parameters)[1:]
    source = f"def bound({', '.join(names)}):\n    return kernel(MODEL, {', '.join(names)})\n"
    namespace = {"kernel": kernel, "MODEL": model_code(dim, shape_tensors)}
    exec(compile(source, f"<{kernel.py_func.__name__} bound>", "exec"), namespace)
    return numba.njit(namespace["bound"])


__all__ = ["SHEAR", "bind_model", "exp_sym", "frame_from_angles", "initial_state", "log_spd",
           "model_rhs", "pack_state", "random_rotation", "run_trajectory", "unpack_state"]
