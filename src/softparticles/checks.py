"""Argument checks shared by the Python API, the CLI and study files.

Every check raises ``ValueError`` whose message starts with the name of the offending argument
(or the dotted study-file field), before any compiled code runs. ``simulate`` and the study
spec validate the same setting with the same function, so they accept the same values and
word their errors alike. Numbers are real numbers (Python or numpy, or a 0-d numeric array):
strings, booleans and None are refused rather than converted.
"""

from __future__ import annotations

import difflib
import math
import numbers

import numpy as np

#: Smallest relative tolerance: below it, steps are limited by double-precision rounding.
MIN_RTOL = 1e-14


def _shown(value, limit: int = 60) -> str:
    """``repr(value)``, shortened for an error message."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def real(value, name: str) -> float:
    """A real number as float: int, float, numpy number or 0-d numeric array (bools refused)."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        return float(value)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: expected a number, got {_shown(value)}")
    return float(value)


def finite_float(value, name: str) -> float:
    """A finite real number."""
    out = real(value, name)
    if not math.isfinite(out):
        raise ValueError(f"{name}: must be finite, got {out}")
    return out


def positive_float(value, name: str) -> float:
    """A finite number > 0."""
    out = finite_float(value, name)
    if out <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {out}")
    return out


def nonnegative_float(value, name: str) -> float:
    """A finite number >= 0."""
    out = finite_float(value, name)
    if out < 0.0:
        raise ValueError(f"{name}: must be >= 0, got {out}")
    return out


def relative_tolerance(value, name: str = "rtol") -> float:
    """A relative tolerance in ``[MIN_RTOL, 1)``."""
    out = positive_float(value, name)
    if not MIN_RTOL <= out < 1.0:
        raise ValueError(f"{name}: must lie in [1e-14, 1), got {out}")
    return out


def step_limit(value, name: str = "h_max") -> float:
    """A largest step: a number > 0, or inf (also the string ``"inf"`` of a JSON spec)."""
    if isinstance(value, str) and value == "inf":
        return math.inf
    try:
        out = real(value, name)
    except ValueError:
        raise ValueError(f"{name}: expected a number > 0 (inf for no limit), got "
                         f"{_shown(value)}") from None
    if not out > 0.0:
        raise ValueError(f"{name}: must be > 0 (inf for no limit), got {out}")
    return out


def end_time(value, name: str = "t_end") -> float:
    """An end time: a number > 0, or inf (also ``"inf"``) where another limit ends the run.

    The messages of a finite value are those of :func:`positive_float` (simulate's t_end),
    so that a study's t_end and simulate's are refused in the same words; whether inf is
    allowed depends on the study's protocol (``study.spec``).
    """
    if isinstance(value, str) and value == "inf":
        return math.inf
    out = real(value, name)
    if math.isnan(out):
        raise ValueError(f"{name}: must be finite, got {out}")
    if not out > 0.0:
        raise ValueError(f"{name}: must be > 0, got {out}")
    return out


def aspect_limit(value, name: str = "max_aspect") -> float:
    """A limit on the aspect ratio a_max/a_min: a number > 1, or inf (no limit)."""
    out = step_limit(value, name)
    if not out > 1.0:
        raise ValueError(f"{name}: must be > 1 (inf for no limit), got {out}")
    return out


def time_budget(value, name: str = "max_cpu_seconds") -> float:
    """A CPU-time budget in seconds: a number > 0, or inf (no budget).

    A finite budget needs the per-thread CPU clock (Linux and macOS).
    """
    out = step_limit(value, name)
    if math.isfinite(out):
        from .kernels.drivers.clock import HAS_THREAD_CLOCK  # plain Python: nothing compiles
        if not HAS_THREAD_CLOCK:
            raise ValueError(f"{name}: a CPU-time budget needs a per-thread CPU clock, which "
                             "this platform lacks; leave it at inf (max_steps bounds the work)")
    return out


def choice(value, name: str, options) -> str:
    """One of the strings ``options``, with a "did you mean" for a near miss."""
    if not isinstance(value, str) or value not in options:
        close = difflib.get_close_matches(value, options, n=1, cutoff=0.5) if isinstance(
            value, str) else []
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"{name}: expected one of {', '.join(options)}, got "
                         f"{_shown(value)}{hint}")
    return value


def real_array(value, name: str, what: str = "an array of numbers") -> np.ndarray:
    """A float64 array from numbers (strings, booleans and other objects refused)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # e.g. ragged nested lists
        raise ValueError(f"{name}: expected {what}, got {_shown(value)}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name}: expected {what}, got {_shown(value)}")
    return arr.astype(float)


def boolean(value, name: str) -> bool:
    """``True`` or ``False`` (numbers and strings refused)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: expected true or false, got {value!r}")
    return bool(value)


def positive_int(value, name: str) -> int:
    """An integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if value < 1:
        raise ValueError(f"{name}: must be >= 1, got {value}")
    return int(value)


def nonnegative_int(value, name: str) -> int:
    """An integer >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if value < 0:
        raise ValueError(f"{name}: must be >= 0, got {value}")
    return int(value)


def dimension(value) -> int:
    """2 or 3."""
    if isinstance(value, bool) or value not in (2, 3):
        raise ValueError(f"dim: must be 2 or 3, got {value!r}")
    return int(value)


def semi_axes(value, dim: int, name: str = "axes") -> np.ndarray:
    """Initial semi-axes (a, b[, c]): ``dim`` finite positive numbers."""
    arr = real_array(value, name, f"{dim} positive numbers").reshape(-1)
    if arr.size != dim:
        raise ValueError(f"{name}: expected {dim} semi-axes for dim={dim}, got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"{name}: semi-axes must be finite and > 0, got {arr.tolist()}")
    return arr


def rotation_from_angles(theta: float, phi: float = 0.0, psi: float = 0.0) -> np.ndarray:
    """Rotation ``Rz(theta) @ Ry(-phi) @ Rx(psi)`` (radians).

    Its first column, the direction of axis a, has azimuth theta in the x1-x2 plane and
    elevation phi towards x3; psi rolls axes b and c about a.
    """
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(phi), math.sin(phi)
    cs, ss = math.cos(psi), math.sin(psi)
    rz = np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cs, -ss], [0.0, ss, cs]])
    return rz @ ry @ rx


def orientation(value, dim: int, name: str = "orientation") -> np.ndarray:
    """Initial frame as a 3x3 rotation whose columns are the directions of axes a, b, c.

    Accepts None (axes along x1, x2, x3), a rotation matrix (2x2 in 2-D, or 3x3), or angles in
    radians: ``theta`` (2-D, a number or 1-tuple) or ``(theta, phi, psi)`` (3-D; shorter tuples
    pad with zeros), see :func:`rotation_from_angles`.
    """
    if value is None:
        return np.eye(3)
    arr = real_array(value, name, "a rotation matrix or angles")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    if arr.ndim <= 1:
        angles = arr.reshape(-1)
        if dim == 2 and angles.size != 1:
            raise ValueError(f"{name}: in 2-D give one angle theta, got {angles.size} values")
        if angles.size > 3 or angles.size == 0:
            raise ValueError(f"{name}: expected 1 to 3 angles (theta, phi, psi), got {angles.size}")
        padded = np.zeros(3)
        padded[: angles.size] = angles
        return rotation_from_angles(*padded)
    if arr.shape == (2, 2):
        if dim != 2:
            raise ValueError(f"{name}: a 2x2 rotation needs dim=2")
        full = np.eye(3)
        full[:2, :2] = arr
        arr = full
    elif arr.shape != (3, 3):
        raise ValueError(f"{name}: expected a 3x3 rotation matrix, got shape {arr.shape}")
    if np.max(np.abs(arr.T @ arr - np.eye(3))) > 1e-8:
        raise ValueError(f"{name}: the matrix is not orthogonal (columns must be orthonormal)")
    if np.linalg.det(arr) < 0.0:
        raise ValueError(f"{name}: the matrix is a reflection (det = -1); give a rotation")
    if dim == 2 and (np.any(arr[2, :2] != 0.0) or np.any(arr[:2, 2] != 0.0)):
        raise ValueError(f"{name}: a 2-D particle can only be rotated about x3")
    return arr


def symmetric_tensor(value, dim: int, name: str) -> np.ndarray:
    """A symmetric dim x dim (or 3x3) matrix, returned as 3x3."""
    arr = real_array(value, name, f"a {dim}x{dim} symmetric matrix of numbers")
    if arr.shape == (dim, dim):
        full = np.zeros((3, 3))
        full[:dim, :dim] = arr
        arr = full
    if arr.shape != (3, 3):
        raise ValueError(f"{name}: expected a {dim}x{dim} symmetric matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    if np.max(np.abs(arr - arr.T)) > 1e-12 * max(1.0, float(np.max(np.abs(arr)))):
        raise ValueError(f"{name}: must be symmetric")
    if dim == 2 and (np.any(arr[2, :] != 0.0) or np.any(arr[:, 2] != 0.0)):
        raise ValueError(f"{name}: a 2-D stress has no x3 components")
    return 0.5 * (arr + arr.T)


#: The flow protocols of ``simulate`` (``codes.PROTOCOL``), spelled out so that checking them
#: imports nothing compiled.
PROTOCOLS = ("steady", "oscillatory", "cessation", "rest")


def protocol_parameters(protocol, omega, strain_amplitude, t_off, t_end=math.inf):
    """``(omega, t_off)`` of a flow protocol, each None where the protocol has none.

    ``oscillatory`` takes ``omega`` or ``strain_amplitude = 1/omega`` (> 0, not both);
    ``cessation`` takes ``t_off`` in (0, t_end]; the others take neither.
    """
    if not isinstance(protocol, str) or protocol not in PROTOCOLS:
        raise ValueError(f"protocol: expected one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    if protocol == "oscillatory":
        if (omega is None) == (strain_amplitude is None):
            raise ValueError("omega: the oscillatory protocol takes omega or strain_amplitude "
                             "(= 1/omega), one of them")
        if omega is not None:
            omega = positive_float(omega, "omega")
        else:
            omega = 1.0 / positive_float(strain_amplitude, "strain_amplitude")
    else:
        for name, value in (("omega", omega), ("strain_amplitude", strain_amplitude)):
            if value is not None:
                raise ValueError(f"{name}: only the oscillatory protocol takes {name}, "
                                 f"not {protocol!r}")
    if protocol == "cessation":
        if t_off is None:
            raise ValueError("t_off: the cessation protocol needs t_off, the time the flow stops")
        t_off = positive_float(t_off, "t_off")
        if t_off > t_end:
            raise ValueError(f"t_off: must not exceed t_end = {t_end}, got {t_off}")
    elif t_off is not None:
        raise ValueError(f"t_off: only the cessation protocol takes t_off, not {protocol!r}")
    return omega, t_off


def viscosity_ratio(value, name: str = "viscosity_ratio") -> float:
    """The Kelvin-Voigt viscosity ratio kappa (particle / fluid): a finite number >= 0."""
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected a number >= 0, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number >= 0, got {value!r}") from None
    if math.isnan(out):
        raise ValueError(f"{name}: must be a number >= 0, got NaN")
    if math.isinf(out):
        raise ValueError(f"{name}: must be finite (a rigid particle is the limit of a large "
                         f"viscosity ratio, e.g. 1e6), got {out}")
    if out < 0.0:
        raise ValueError(f"{name}: must be >= 0 (particle viscosity / fluid viscosity), got {out}")
    return out


def material(value, Jm=None, name: str = "material") -> tuple[int, float]:
    """The material's code and its extensibility: ``(codes.MATERIAL_*, Jm)``.

    ``value`` is a label of ``codes.MATERIAL`` (``"neo_hookean"``, ``"gent"``). The Gent
    material needs ``Jm`` > 0 (``inf``: the neo-Hookean limit); the neo-Hookean one takes none
    (its ``Jm`` is returned as ``inf``).
    """
    from .codes import MATERIAL_GENT, MATERIAL_LABELS

    if not isinstance(value, str) or value not in MATERIAL_LABELS:
        raise ValueError(f"{name}: expected one of {', '.join(MATERIAL_LABELS)}, got {value!r}")
    code = MATERIAL_LABELS.index(value)
    if code != MATERIAL_GENT:
        if Jm is not None:
            raise ValueError(f"Jm: only material 'gent' has an extensibility Jm; {value!r} takes "
                             f"none (got Jm = {Jm!r})")
        return code, math.inf
    if Jm is None:
        raise ValueError("Jm: material 'gent' needs its extensibility Jm (the limit of I1 - 3), "
                         "a number > 0 or inf")
    return code, extensibility(Jm)


def extensibility(value, name: str = "Jm") -> float:
    """The Gent extensibility Jm: a number > 0, ``inf`` allowed (the neo-Hookean limit)."""
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected a number > 0, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number > 0, got {value!r}") from None
    if math.isnan(out) or not out > 0.0:
        raise ValueError(f"{name}: must be > 0 (the limit of I1 - 3; inf for no limit), got {out}")
    return out
