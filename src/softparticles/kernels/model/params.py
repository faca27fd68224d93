"""The physical parameters of one case, packed in one float64 vector.

Every kernel of the model reads its parameters from one vector, laid out by
:data:`PARAM_NAMES`; the offsets ``P_<NAME>`` are generated from that tuple. A new parameter is a
new name here (and a keyword of :func:`pack_params`).

* ``G``: the viscous/elastic stress ratio ``mu_f rate / eta_s`` (2.13), and ``two_over_g``,
  its ``2 / G`` of (4.4), which the right-hand side uses (kept so that no evaluation divides);
* ``L0_ij``: the far-field velocity gradient ``du_i/dx_j`` at unit rate, row-major; the flow
  protocol scales it in time (:mod:`.flow`);
* ``viscosity_ratio``: kappa, the Kelvin-Voigt particle's viscosity over the fluid's (0: the
  seed's purely elastic particle), and ``viscous_contrast``, its ``2 (kappa - 1)``: the
  polarization is ``Xi = tau_e + 2 (kappa - 1) D^p`` and (3.19) becomes
  ``(I + 2 (kappa - 1) P) D^p = D0 - P tau_e`` (:mod:`.polarization`). At kappa = 0 it is
  exactly -2, and the kernels' ``x + (-2) y`` are then exactly the seed's ``x - 2 y``;
* ``Jm``: the Gent material's extensibility (``inf``: no limit; unused by other materials), and
  ``G_over_Jm``, its ``G / Jm``, with which ``(I1 - 3) / Jm = (G / Jm) tr tau``
  (:mod:`.materials.gent`);
* ``omega``, ``t_off``: the flow protocol's angular frequency (oscillatory: ``g = cos(omega
  t)``) and cessation time (cessation: ``g = 0`` from ``t_off`` on), in units of the rate and
  of 1/rate; ignored by the protocols that do not use them (:mod:`.protocols`).
"""

from __future__ import annotations

import numpy as np

PARAM_NAMES = (
    "G", "two_over_g",
    "L0_11", "L0_12", "L0_13", "L0_21", "L0_22", "L0_23", "L0_31", "L0_32", "L0_33",
    "viscosity_ratio", "viscous_contrast", "Jm", "G_over_Jm",
    # The flow protocol's parameters.
    "omega", "t_off",
)
N_PARAMS = len(PARAM_NAMES)
PARAM_INDEX = {name: i for i, name in enumerate(PARAM_NAMES)}

P_G = PARAM_INDEX["G"]
P_TWO_OVER_G = PARAM_INDEX["two_over_g"]
P_L0 = PARAM_INDEX["L0_11"]  # L0[i, j] at P_L0 + 3 i + j
P_VISCOSITY_RATIO = PARAM_INDEX["viscosity_ratio"]
P_VISCOUS_CONTRAST = PARAM_INDEX["viscous_contrast"]
P_JM = PARAM_INDEX["Jm"]
P_G_OVER_JM = PARAM_INDEX["G_over_Jm"]
P_OMEGA = PARAM_INDEX["omega"]
P_T_OFF = PARAM_INDEX["t_off"]


def pack_params(G, velocity_gradient, viscosity_ratio=0.0, Jm=np.inf, *, omega=np.nan,
                t_off=np.inf) -> np.ndarray:
    """The parameter vector (or one row per case) of :data:`PARAM_NAMES`.

    Parameters
    ----------
    G : float or float64[n]
    velocity_gradient : float64[3, 3] or float64[n, 3, 3]
    viscosity_ratio : float or float64[n]
        kappa >= 0 (checked by the callers, ``checks.viscosity_ratio``).
    Jm : float or float64[n]
        The Gent extensibility, > 0 or ``inf``.
    omega : float or float64[n], optional
        Angular frequency of the oscillatory protocol (unused by the others).
    t_off : float or float64[n], optional
        Cessation time of the cessation protocol (unused by the others).

    Returns
    -------
    float64[N_PARAMS] or float64[n, N_PARAMS]
    """
    g = np.asarray(G, dtype=np.float64)
    l0 = np.asarray(velocity_gradient, dtype=np.float64)
    kappa = np.broadcast_to(np.asarray(viscosity_ratio, dtype=np.float64), g.shape)
    jm = np.broadcast_to(np.asarray(Jm, dtype=np.float64), g.shape)
    out = np.empty((*g.shape, N_PARAMS))
    out[..., P_G] = g
    out[..., P_TWO_OVER_G] = 2.0 / g
    out[..., P_L0:P_L0 + 9] = l0.reshape(*g.shape, 9)
    out[..., P_VISCOSITY_RATIO] = kappa
    out[..., P_VISCOUS_CONTRAST] = 2.0 * (kappa - 1.0)
    out[..., P_JM] = jm
    # G/Jm is 0 without an extensibility limit (also for the G = inf of research tests).
    out[..., P_G_OVER_JM] = np.divide(g, jm, out=np.zeros(g.shape), where=np.isfinite(jm))
    out[..., P_OMEGA] = omega
    out[..., P_T_OFF] = t_off
    return out
