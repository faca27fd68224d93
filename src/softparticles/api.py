"""``simulate``: one particle's trajectory as a pandas DataFrame."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd

from . import checks
from .codes import (
    PROTOCOL_LABELS,
    STATUS_BUDGET,
    STATUS_LABELS,
    STATUS_MAX_ASPECT,
    STATUS_OK,
    model_code,
)
from .compilation import announce, compiling_message, trajectory_kernel_state
from .flows import resolve_flow
from .settings import METHODS, STEPPER_LABELS, stepper_codes, stiff_threshold, stiffness_G

SHAPE_TENSOR_METHODS = {"closed_form": 0, "quadrature": 1}
#: Most output times of one trajectory: each takes about 1 kB while the table is built.
MAX_OUTPUT_TIMES = 1_000_000


def output_times(count: int, name: str) -> int:
    """``count`` output times, refused beyond :data:`MAX_OUTPUT_TIMES` (before allocating)."""
    if count > MAX_OUTPUT_TIMES:
        raise ValueError(f"{name}: at most {MAX_OUTPUT_TIMES:,} output times (each takes about "
                         f"1 kB of memory while the table is built), got {count:,}")
    return count


class IntegrationWarning(UserWarning):
    """The integration stopped before ``t_end`` (see ``DataFrame.attrs['status']``)."""


class AngleUnitWarning(UserWarning):
    """Orientation angles in radians larger than 2 pi: probably degrees meant as radians."""


def initial_state(dim, axes, frame, tau0=None):
    """Initial ODE state ``(Psi, tau)`` and labelled log squared axes for the kernels.

    Parameters
    ----------
    dim : int
    axes : float64[dim]
        Semi-axes a, b[, c].
    frame : float64[3, 3]
        Columns are the directions of a, b, c.
    tau0 : float64[3, 3], optional
        Initial stress ``tau`` (lab frame); zero by default.

    Returns
    -------
    y0 : float64[6] or float64[12]
    mu0 : float64[3]
        ``2 log(axes)`` (third entry 0 in 2-D).
    """
    from .kernels.model import initial
    from .kernels.model.layout import n_state

    mu0 = np.zeros(3)
    mu0[:dim] = 2.0 * np.log(axes)
    y0 = np.empty(n_state(dim))
    tau = np.zeros((3, 3)) if tau0 is None else np.ascontiguousarray(tau0, dtype=np.float64)
    initial.initial_state(dim, np.ascontiguousarray(frame, dtype=np.float64), mu0, tau,
                          np.empty((3, 3)), y0)
    return y0, mu0


def simulate(
    G,
    flow="shear",
    *,
    velocity_gradient=None,
    lam=None,
    axes=None,
    orientation=None,
    orientation_deg=None,
    t_end=50.0,
    t_eval=None,
    n_out=501,
    rtol=1e-8,
    atol=1e-10,
    dim=3,
    tau0=None,
    h_max=math.inf,
    max_steps=2_000_000,
    max_aspect=1e4,
    max_cpu_seconds=math.inf,
    shape_tensors="closed_form",
    method="auto",
    stiff_below_G=None,
    protocol="steady",
    omega=None,
    strain_amplitude=None,
    t_off=None,
    viscosity_ratio=0.0,
    material="neo_hookean",
    Jm=None,
):
    """Integrate one soft particle in a uniform flow and return its trajectory.

    The particle is elastic (the seed paper's neo-Hookean solid, or Gent's finitely extensible
    one) and may have a solid viscosity (Kelvin-Voigt: stress ``-p I + 2 kappa D + tau_e``).

    The far field is ``L0(t) = g(t) L_hat``: ``L_hat`` the velocity gradient of ``flow`` (or
    ``velocity_gradient``) at unit rate, ``g`` the flow protocol's time dependence.

    Parameters
    ----------
    G : float
        Ratio of viscous to elastic stress, ``mu_f * rate / eta_s`` (2.13), of the rate (its
        amplitude in an oscillatory flow); > 0.
    flow : str
        Named flow at unit rate: ``"shear"`` (u1 = x2), ``"planar_extension"``,
        ``"uniaxial_extension"``, ``"biaxial_extension"`` or ``"mixed"`` (needs ``lam``).
    velocity_gradient : array_like, optional
        Any traceless ``L0[i, j] = du_i/dx_j`` (3x3, or 2x2 with ``dim=2``) instead of ``flow``.
    lam : float, optional
        Flow-type parameter of ``"mixed"``: ``L0 = [[0, 1, 0], [lam, 0, 0], [0, 0, 0]]``.
    axes : sequence of float, optional
        Initial semi-axes (a, b[, c]); a sphere (circle) by default. The initial shape is
        stress-free unless ``tau0`` is given.
    orientation : array_like, optional
        Initial directions of axes a, b, c as the columns of a rotation matrix, or angles
        ``(theta, phi, psi)`` in radians with ``R = Rz(theta) Ry(-phi) Rx(psi)`` (``theta`` only
        in 2-D). Angles beyond 2 pi in magnitude warn (:class:`AngleUnitWarning`): they are
        most likely degrees, which ``orientation_deg`` takes.
    orientation_deg : array_like, optional
        The same angles ``(theta, phi, psi)`` in degrees, as on the command line and in study
        files; give ``orientation`` or ``orientation_deg``, not both.
    t_end : float
        Final time (units of 1/rate).
    t_eval : array_like, optional
        Output times in [0, t_end]; ``n_out`` evenly spaced times by default.
    n_out : int
        Number of output times when ``t_eval`` is not given.
    rtol, atol : float
        Relative and absolute tolerances of the stepper's error control (the stepper is chosen
        by ``method``).
    dim : int
        3 for an ellipsoid, 2 for an elliptic cylinder in the x1-x2 plane.
    tau0 : array_like, optional
        Initial elastic extra stress (lab frame) of the initial shape relative to the (then
        different) stress-free reference shape: for the neo-Hookean material
        ``tau0 = (B0 - I) / G`` with ``B0`` the left Cauchy-Green tensor, which must be
        positive definite; for the Gent material ``tau0 = f (B0 - I) / G``, which needs
        ``I1 - 3 = tr(B0) - 3`` below ``Jm``.
    h_max : float
        Largest step.
    max_steps : int
        Budget of attempted steps.
    max_aspect : float
        The integration stops (status ``"max_aspect"``) once the aspect ratio a_max/a_min
        exceeds this, > 1: the particle is stretching without bound, as a study classifies it.
        ``math.inf`` follows it as far as the steps allow.
    max_cpu_seconds : float
        CPU-time budget (status ``"budget"`` when it runs out); ``math.inf``: none.
    shape_tensors : str
        ``"closed_form"`` (Carlson integrals) or ``"quadrature"`` (eq. 3.17 on the sphere,
        slow, for cross-checks; 3-D only).
    method : str
        Stepper: ``"dop853"`` (explicit Dormand-Prince 8(5,3)), ``"dopri5"`` (explicit
        Dormand-Prince 5(4)), ``"rodas4"`` (linearly implicit Rosenbrock, for the stiff stress
        relaxation at small G) or ``"auto"``: rodas4 when ``G < stiff_below_G``, else dop853 —
        the same rule as the batch engine.
    stiff_below_G : float, optional
        Threshold of ``"auto"``; by default ``softparticles.settings.STIFF_BELOW_G[dim]`` (0.01
        in 2-D, 0.003 in 3-D: about where RODAS4 and DOP853 break even at rtol 1e-6). With a
        viscosity ratio kappa it is compared with ``G (1 + 2 kappa / 3)`` (3-D) or
        ``G (1 + kappa)`` (2-D): the particle's viscosity slows the stiff stress relaxation
        (``settings.stiffness_G``).
    protocol : str
        Time dependence ``g(t)`` of the flow: ``"steady"`` (g = 1 from t = 0), ``"oscillatory"``
        (g = cos(omega t): the rate amplitude is the unit, the strain amplitude 1/omega; give
        ``omega`` or ``strain_amplitude``), ``"cessation"`` (g = 1 until ``t_off``, then 0) or
        ``"rest"`` (g = 0: a particle given an initial stress ``tau0`` relaxes). Every protocol
        works with every material and viscosity ratio.
    omega : float, optional
        Angular frequency of the oscillatory protocol, in units of the rate amplitude; > 0.
    strain_amplitude : float, optional
        Strain amplitude ``gamma_0 = 1/omega`` of the oscillatory protocol, instead of
        ``omega``; > 0.
    t_off : float, optional
        Time at which the cessation protocol stops the flow, in (0, t_end].
    viscosity_ratio : float
        kappa >= 0, the particle's (Kelvin-Voigt) viscosity over the fluid's; 0 (default) is
        the seed paper's purely elastic particle, large values approach a rigid one (Jeffery
        tumbling at any G). The polarization is ``Xi = tau_e + 2 (kappa - 1) D^p`` and
        ``(I + 2 (kappa - 1) P) D^p = D0 - P tau_e`` replaces (3.19).
    material : str
        ``"neo_hookean"`` (default, the seed paper's particle) or ``"gent"``: Gent's finitely
        extensible solid, ``tau_e = Jm / (Jm - (I1 - 3)) (B - I) / G``, which stiffens as
        ``I1 - 3 = tr B - 3`` approaches ``Jm``.
    Jm : float, optional
        The Gent extensibility (> 0; ``inf`` is the neo-Hookean solid); required with
        ``material="gent"`` and refused otherwise.

    Returns
    -------
    pandas.DataFrame
        One row per output time; the columns are documented in ``docs/python-api.md``
        ("Trajectory columns"); the ``tau_*`` columns are the elastic stress ``tau_e`` and the
        ``Xi_*`` columns ``tau_e + 2 (kappa - 1) D^p``; ``rate`` (the applied rate g(t)) and
        ``strain`` (the applied strain, the time integral of g) come last.
        ``attrs`` holds ``status`` (``codes.STATUS``), ``n_steps``, ``n_rejected``, ``n_rhs``,
        ``G``, ``dim``, ``velocity_gradient``, ``method`` (the stepper used),
        ``viscosity_ratio``, ``material`` and ``Jm`` (None for the neo-Hookean material),
        ``protocol``, ``omega`` and ``t_off`` (None where the protocol has none).
    """
    # Every argument is checked before the kernels are imported or compiled, with the rules
    # (and messages) of the study spec's fields: softparticles.checks.
    dim = checks.dimension(dim)
    G = checks.positive_float(G, "G")
    kappa = checks.viscosity_ratio(viscosity_ratio)
    material_code, jm = checks.material(material, Jm)
    l0 = resolve_flow(flow, lam, velocity_gradient, dim)
    axes = checks.semi_axes(np.ones(dim) if axes is None else axes, dim)
    frame = _initial_frame(orientation, orientation_deg, dim)
    t_end = checks.positive_float(t_end, "t_end")
    rtol = checks.relative_tolerance(rtol, "rtol")
    atol = checks.positive_float(atol, "atol")
    h_max = checks.step_limit(h_max, "h_max")
    max_steps = checks.positive_int(max_steps, "max_steps")
    omega, t_off = checks.protocol_parameters(protocol, omega, strain_amplitude, t_off, t_end)
    max_aspect = checks.aspect_limit(max_aspect, "max_aspect")
    max_cpu_seconds = checks.time_budget(max_cpu_seconds, "max_cpu_seconds")
    shape_tensors = checks.choice(shape_tensors, "shape_tensors", tuple(SHAPE_TENSOR_METHODS))
    if shape_tensors == "quadrature" and dim == 2:
        raise ValueError("shape_tensors: 'quadrature' integrates over the sphere and is 3-D "
                         "only; use 'closed_form' with dim=2")
    method = checks.choice(method, "method", METHODS)
    if stiff_below_G is not None:
        stiff_below_G = checks.nonnegative_float(stiff_below_G, "stiff_below_G")
    stepper = int(stepper_codes(method, stiffness_G(G, kappa, dim),
                                stiff_threshold(stiff_below_G, dim)))
    method = STEPPER_LABELS[stepper]
    extra_row = False  # t_end appended to t_eval only to integrate that far, not reported
    if t_eval is None:
        n_out = output_times(checks.positive_int(n_out, "n_out"), "n_out")
        t_out = np.linspace(0.0, t_end, max(n_out, 2))
    else:
        t_out = checks.real_array(t_eval, "t_eval", "an array of times").reshape(-1)
        output_times(t_out.size, "t_eval")
        if t_out.size == 0 or not np.all(np.isfinite(t_out)):
            raise ValueError("t_eval: must be a non-empty array of finite times")
        if np.any(np.diff(t_out) < 0.0) or t_out[0] < 0.0 or t_out[-1] > t_end:
            raise ValueError("t_eval: times must be non-decreasing and lie in [0, t_end]")
        if t_out[-1] < t_end:
            t_out = np.append(t_out, t_end)
            extra_row = True
    if tau0 is not None:
        tau0 = _initial_stress_state(tau0, dim, G, jm)

    model = model_code(dim, SHAPE_TENSOR_METHODS[shape_tensors], material_code,
                       PROTOCOL_LABELS.index(protocol))
    if trajectory_kernel_state(model, stepper) == "compile":  # say so once, before the wait
        announce(("trajectory", model, stepper),
                 compiling_message(f"{dim}-D trajectory kernel", [method]))
    from .kernels.drivers.trajectory import N_OBSERVABLES, integrate_trajectory
    from .kernels.model.params import pack_params

    y0, mu0 = initial_state(dim, axes, frame, tau0)
    n_state = y0.size
    m = t_out.size
    y_out = np.full((m, n_state), np.nan)
    frame_out = np.full((m, 3, 3), np.nan)
    mu_out = np.full((m, 3), np.nan)
    xi_out = np.full((m, 3, 3), np.nan)
    theta_out = np.full(m, np.nan)
    obs_out = np.full((m, N_OBSERVABLES), np.nan)
    stats = np.zeros(4, dtype=np.int64)
    params = pack_params(G, l0, kappa, jm, **({} if omega is None else {"omega": omega}),
                         **({} if t_off is None else {"t_off": t_off}))
    status = integrate_trajectory(
        model, stepper, params, y0, np.ascontiguousarray(frame), mu0, t_out, rtol,
        atol, h_max, max_steps, 0.0, y_out, frame_out, mu_out, xi_out, theta_out, obs_out, stats,
        max_aspect, max_cpu_seconds,
    )
    rows = int(stats[3]) - (1 if extra_row and stats[3] == m else 0)
    df = trajectory_frame(dim, t_out[:rows], y_out[:rows], frame_out[:rows], mu_out[:rows],
                          xi_out[:rows], theta_out[:rows], obs_out[:rows],
                          G_over_Jm=G / jm)
    df.attrs.update(
        status=STATUS_LABELS[status], n_steps=int(stats[0]), n_rejected=int(stats[1]),
        n_rhs=int(stats[2]), G=G, dim=dim, velocity_gradient=l0.tolist(), method=method,
        viscosity_ratio=kappa, material=material, Jm=None if Jm is None else jm,
        protocol=protocol, omega=omega, t_off=t_off,
    )
    if status != STATUS_OK:
        t_last = t_out[stats[3] - 1] if stats[3] else 0.0
        why = {STATUS_MAX_ASPECT: f": the aspect ratio exceeded max_aspect = {max_aspect:g} "
                                  "(the particle stretches without bound)",
               STATUS_BUDGET: f": the CPU-time budget max_cpu_seconds = {max_cpu_seconds:g} "
                              "ran out"}.get(status, "")
        warnings.warn(
            f"integration stopped at t = {t_last:.6g} with status "
            f"{STATUS_LABELS[status]!r}{why}; the trajectory is truncated",
            IntegrationWarning,
            stacklevel=2,
        )
    return df


def _initial_stress_state(tau0, dim: int, G: float, Jm: float) -> np.ndarray:
    """The state's ``tau = (B0 - I) / G`` (3x3) of a given initial elastic stress ``tau0``.

    Neo-Hookean (``Jm = inf``): ``tau0`` itself. Gent: ``tau_e = f tau`` with
    ``f = 1 / (1 - G tr(tau) / Jm)``, so ``f = 1 + G tr(tau_e) / Jm`` and ``tau = tau_e / f``;
    ``f > 0`` is ``I1 - 3 < Jm``.
    """
    tau0 = checks.symmetric_tensor(tau0, dim, "tau0")
    if math.isfinite(Jm):
        f = 1.0 + G * float(np.trace(tau0)) / Jm
        if not f > 0.0:
            raise ValueError(f"tau0: beyond the Gent extensibility limit (I1 - 3 must stay "
                             f"below Jm = {Jm:g})")
        tau0 = tau0 / f
    finger = np.eye(dim) + G * tau0[:dim, :dim]
    if np.min(np.linalg.eigvalsh(finger)) <= 0.0:
        raise ValueError("tau0: I + G tau0 must be positive definite (a neo-Hookean stress)"
                         if not math.isfinite(Jm) else
                         "tau0: the left Cauchy-Green tensor it implies is not positive "
                         "definite")
    return tau0


def _initial_frame(orientation, orientation_deg, dim: int) -> np.ndarray:
    """The initial frame from ``orientation`` (radians or a matrix) or ``orientation_deg``."""
    if orientation_deg is not None:
        if orientation is not None:
            raise ValueError("orientation_deg: give orientation (radians, or a rotation "
                             "matrix) or orientation_deg (degrees), not both")
        try:
            degrees = np.asarray(orientation_deg, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"orientation_deg: expected angles theta[, phi, psi] in degrees, "
                             f"got {orientation_deg!r}") from None
        if degrees.ndim > 1:
            raise ValueError("orientation_deg: expected angles theta[, phi, psi] in degrees; "
                             "give a rotation matrix as orientation")
        return checks.orientation(np.radians(degrees), dim, "orientation_deg")
    if orientation is not None:
        try:
            angles = np.asarray(orientation, dtype=float)
        except (TypeError, ValueError):
            angles = None  # checks.orientation names the problem
        if (angles is not None and angles.ndim <= 1
                and np.any(np.abs(angles[np.isfinite(angles)]) > 2.0 * math.pi)):
            warnings.warn(
                f"orientation: angles {angles.tolist()} are in radians and exceed 2 pi in "
                f"magnitude; if they are degrees, pass orientation_deg={angles.tolist()}",
                AngleUnitWarning, stacklevel=3)
    return checks.orientation(orientation, dim)


def trajectory_frame(dim, t, y, frame, mu, xi, theta, obs, G_over_Jm=0.0):
    """Assemble the output DataFrame from the kernel's per-row arrays.

    ``obs`` holds the kernels' observables per row (``kernels.analysis.sampler.OBSERVABLES``:
    omega1, omega2, mu_int, N1, N2, phi, psi, rate, strain); the rest is presentation:
    semi-axes, D, the tensors as columns, and NaN for angles that an equal pair of axes leaves
    undefined. The ``tau`` columns are the elastic stress: the state's ``tau`` times the Gent
    factor ``1 / (1 - (G / Jm) tr tau)`` when ``G_over_Jm`` is not 0. The applied rate and
    strain come last.
    """
    from .kernels.analysis.sampler import OBSERVABLES
    from .kernels.analysis.tracking import DEGENERATE

    observable = {name: obs[:, k] for k, name in enumerate(OBSERVABLES)}
    n = t.size
    axes = np.exp(0.5 * mu)
    a, b = axes[:, 0], axes[:, 1]
    nan = np.full(n, np.nan)
    c = axes[:, 2] if dim == 3 else nan
    cols = {"t": t, "a": a, "b": b, "c": c, "omega1": observable["omega1"],
            "omega2": observable["omega2"]}
    # Angles are undefined for an axis that equals another in length.
    a_degenerate = np.abs(mu[:, 0] - mu[:, 1]) < DEGENERATE
    if dim == 3:
        a_degenerate |= np.abs(mu[:, 0] - mu[:, 2]) < DEGENERATE
        bc_degenerate = a_degenerate | (np.abs(mu[:, 1] - mu[:, 2]) < DEGENERATE)
    cols["theta"] = np.where(a_degenerate, np.nan, theta)
    if dim == 3:
        cols["phi"] = np.where(a_degenerate, np.nan, observable["phi"])
        cols["psi"] = np.where(bc_degenerate, np.nan, observable["psi"])
    else:
        cols["phi"] = nan
        cols["psi"] = nan
    cols["D"] = (a - b) / (a + b)

    shape = np.einsum("nij,nj,nkj->nik", frame, np.exp(mu), frame)
    tau = np.zeros((n, 3, 3))
    if dim == 2:
        tau[:, 0, 0], tau[:, 1, 1] = y[:, 3], y[:, 4]
        tau[:, 0, 1] = tau[:, 1, 0] = y[:, 5]
    else:
        for k, (i, j) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
            tau[:, i, j] = tau[:, j, i] = y[:, 6 + k]
    if G_over_Jm != 0.0:  # Gent: tau_e = f tau (kernels.model.materials.gent)
        tau *= (1.0 / (1.0 - G_over_Jm * np.trace(tau, axis1=1, axis2=2)))[:, None, None]
    tau_body = np.einsum("nai,nab,nbj->nij", frame, tau, frame)
    lab = ("1", "2", "3")
    body = ("a", "b", "c")
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    for name, arr, labels in (("A", shape, lab), ("tau", tau, lab), ("tau", tau_body, body),
                              ("Xi", xi, lab)):
        for i, j in pairs:
            col = arr[:, i, j]
            if dim == 2 and (i == 2 or j == 2):
                col = nan
            cols[f"{name}_{labels[i]}{labels[j]}"] = col
    for name in ("mu_int", "N1", "N2", "rate", "strain"):
        cols[name] = observable[name]
    return pd.DataFrame(cols)
