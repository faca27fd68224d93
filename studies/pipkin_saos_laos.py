"""Oscillatory shear of a soft sphere, from SAOS to LAOS: Pipkin diagram, Lissajous figures, moduli.

An initially spherical neo-Hookean particle (3-D) in oscillatory shear ``g = cos(omega t)`` of
unit rate amplitude: strain amplitude ``gamma_0 = 1/omega`` and Deborah number ``De = omega
G``, so ``G = De gamma_0``. The Pipkin plane gamma_0 in [1e-2, 10] x De in [1e-2, 1e2] is a log
grid of 61 x 81 points (``--quick``: 7 x 9), with the same step in both (a twentieth of a
decade), so that a given particle and rate amplitude (fixed G) lies on a diagonal. Figures:

* ``pipkin_eta_prime.png``, ``pipkin_moduli_ratio.png``, ``pipkin_I3.png``: the intrinsic
  dynamic viscosity eta', the ratio G'/G'' = eta''/eta' and log10 of the third-harmonic ratio
  I3/I1 over the Pipkin plane, with the lines of G = 0.01, 0.1, 1, 10 (dashed);
* ``pipkin_along_G.png``: eta', eta'' and I3/I1 along those lines, against De;
* ``lissajous_elastic.png``, ``lissajous_viscous.png``: Lissajous-Bowditch figures, Xi_12
  against the strain and against the rate over the last of many cycles, at gamma_0 = 0.1, 1,
  10 x De = 0.1, 1, 10 (``simulate``);
* ``moduli.png``: at small amplitude (gamma_0 = 1e-3) against De, 2-D and 3-D, the intrinsic
  complex viscosity eta', eta'' and the intrinsic moduli in units of the particle's modulus
  eta_s, ``G' / eta_s = De eta''`` and ``G'' / eta_s = De eta'`` (the ``G_prime`` column,
  omega eta'' in the study's units of fluid viscosity x rate amplitude, times G), with the
  closed form of docs/linear-viscoelasticity.md overlaid.

What it shows: at small strain the suspension is the single-relaxation-time fluid of the
linear theory, Einstein's 5/2 at low De and a negative intrinsic viscosity (-5/3, the
particles' cavities) at high De, G' > G'' above De ~ 1; the linear region ends near
gamma_0 ~ 1 at high De, and, at low De, where G = De gamma_0 approaches the steady shear
thinning of the particle (mu' changing sign near G = 0.88), so that the boundary of the linear
region is a line of constant G there. The nonlinearity I3/I1 grows like gamma_0^2 and is
largest at large De and gamma_0; the Lissajous figures go from ellipses to distorted loops.

Run: ``python studies/pipkin_saos_laos.py [--quick] [--out DIR] [--threads N]``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # sibling module of the study scripts

NAME = "pipkin_saos_laos"
G_LINES = (0.01, 0.1, 1.0, 10.0)
LISSAJOUS_STRAIN = (0.1, 1.0, 10.0)
LISSAJOUS_DE = (0.1, 1.0, 10.0)
SAOS_STRAIN = 1e-3


def pipkin_spec(quick: bool) -> dict:
    """The Pipkin study: 61 x 81 (7 x 9 with quick) cases on equal log steps."""
    n_gamma, n_de = (7, 9) if quick else (61, 81)
    return {
        "study": {"name": f"{NAME}_pipkin", "dim": 3},
        "parameters": {
            "strain_amplitude": {"log": [1e-2, 10.0], "n": n_gamma},
            "De": {"log": [1e-2, 1e2], "n": n_de},
            "protocol": "oscillatory",
        },
        "integration": {"t_end": math.inf, "rtol": 1e-7, "atol": 1e-10, "max_steps": 10**7},
        "classification": {"periodic_tol": 1e-5, "max_cycles": 500},
    }


def moduli_spec(dim: int, quick: bool) -> dict:
    """The small-amplitude study of one dimension: 41 De values (9 with quick)."""
    return {
        "study": {"name": f"{NAME}_moduli_{dim}d", "dim": dim},
        "parameters": {
            "strain_amplitude": SAOS_STRAIN,
            "De": {"log": [1e-2, 1e2], "n": 9 if quick else 41},
            "protocol": "oscillatory",
        },
        "integration": {"t_end": math.inf, "rtol": 1e-9, "atol": 1e-12, "max_steps": 10**7},
        "classification": {"periodic_tol": 1e-7, "max_cycles": 2000},
    }


def complex_viscosity(dim, De):
    """eta* = eta' - i eta'' of the linearised model (docs/linear-viscoelasticity.md)."""
    eta_0, eta_inf, lam_over_g = (2.5, -5.0 / 3.0, 1.5) if dim == 3 else (2.0, -2.0, 1.0)
    return eta_inf + (eta_0 - eta_inf) / (1.0 + 1j * lam_over_g * np.asarray(De))


def lissajous(quick: bool):
    """The last cycle of Xi_12, strain and rate at each (gamma_0, De) of the Lissajous grid."""
    from softparticles import simulate

    strains = LISSAJOUS_STRAIN[1:] if quick else LISSAJOUS_STRAIN
    des = LISSAJOUS_DE[1:] if quick else LISSAJOUS_DE
    out = {}
    for gamma0 in strains:
        for de in des:
            omega = 1.0 / gamma0
            period = 2.0 * math.pi / omega
            cycles = 8 + math.ceil(3.0 * de)  # the transient decays by exp(-2 pi / (1.5 De))
            t = (cycles - 1) * period + np.linspace(0.0, period, 201)
            df = simulate(de * gamma0, protocol="oscillatory", strain_amplitude=gamma0,
                          t_end=t[-1], t_eval=np.concatenate([[0.0], t]), rtol=1e-9,
                          atol=1e-12)
            out[gamma0, de] = df.iloc[1:]
    return out


def _lissajous_figure(curves, x: str, xlabel: str):
    import matplotlib.pyplot as plt

    strains = sorted({k[0] for k in curves})
    des = sorted({k[1] for k in curves})
    fig, axes = plt.subplots(len(strains), len(des), figsize=(2.6 * len(des), 2.4 * len(strains)),
                             layout="constrained", squeeze=False)
    for i, gamma0 in enumerate(reversed(strains)):
        for j, de in enumerate(des):
            ax = axes[i, j]
            df = curves[gamma0, de]
            ax.plot(df[x], df.Xi_12, lw=1.2)
            ax.set_title(rf"$\gamma_0$ = {gamma0:g}, De = {de:g}", fontsize=9)
            ax.tick_params(labelsize=7)
            if i == len(strains) - 1:
                ax.set_xlabel(xlabel)
            if j == 0:
                ax.set_ylabel(r"$\Xi_{12}$")
    return fig


def _overlay_g_lines(fig, df):
    ax = fig.axes[0]
    de = np.geomspace(df.De.min(), df.De.max(), 50)
    for g in G_LINES:
        gamma0 = g / de
        keep = (gamma0 >= df.strain_amplitude.min()) & (gamma0 <= df.strain_amplitude.max())
        if keep.any():
            ax.plot(de[keep], gamma0[keep], "k--", lw=0.8)
            k = np.flatnonzero(keep)[len(np.flatnonzero(keep)) // 2]
            ax.annotate(f"G={g:g}", (de[k], gamma0[k]), fontsize=7)


def main(argv=None) -> int:
    """Run the studies and draw the figures."""
    import matplotlib.pyplot as plt

    from softparticles.plots import phase_diagram

    args = _common.parse_args(NAME, __doc__.splitlines()[0], argv)
    args.out.mkdir(parents=True, exist_ok=True)
    seconds = {}
    pipkin, seconds["pipkin"] = _common.run(pipkin_spec(args.quick), args.out / "pipkin", args)
    pipkin = pipkin.assign(moduli_ratio=pipkin.eta_double_prime / pipkin.eta_prime,
                           log10_I3_I1=np.log10(pipkin.I3_I1))
    for column, name in (("eta_prime", "pipkin_eta_prime.png"),
                         ("moduli_ratio", "pipkin_moduli_ratio.png"),
                         ("log10_I3_I1", "pipkin_I3.png")):
        fig = phase_diagram(pipkin, "De", "strain_amplitude", color=column, logx=True, logy=True)
        _overlay_g_lines(fig, pipkin)
        _common.save(fig, args.out, name)

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), layout="constrained")
    for g, colour in zip(G_LINES, plt.cm.viridis(np.linspace(0, 0.85, len(G_LINES))),
                         strict=True):
        line = pipkin[np.isclose(pipkin.G, g, rtol=1e-6)].sort_values("De")
        if line.empty:
            continue
        for ax, column in zip(axes, ("eta_prime", "eta_double_prime", "I3_I1"), strict=True):
            ax.plot(line.De, line[column], "o-", ms=3, color=colour, label=f"G = {g:g}")
    for ax, label in zip(axes, ("eta'", "eta''", "I3/I1"), strict=True):
        ax.set_xscale("log")
        ax.set_xlabel("De")
        ax.set_ylabel(label)
    axes[2].set_yscale("log")
    axes[0].legend(fontsize=8)
    _common.save(fig, args.out, "pipkin_along_G.png")

    curves = lissajous(args.quick)
    _common.save(_lissajous_figure(curves, "strain", r"strain $\gamma$"), args.out,
                 "lissajous_elastic.png")
    _common.save(_lissajous_figure(curves, "rate", r"rate $\dot\gamma$"), args.out,
                 "lissajous_viscous.png")

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), layout="constrained", sharex=True)
    moduli = {}
    de = np.geomspace(1e-2, 1e2, 200)
    for col, dim in enumerate((2, 3)):
        df, seconds[f"moduli {dim}-D"] = _common.run(moduli_spec(dim, args.quick),
                                                     args.out / f"moduli_{dim}d", args)
        df = df.sort_values("De")
        moduli[dim] = df
        eta = complex_viscosity(dim, de)
        top, bottom = axes[0, col], axes[1, col]
        top.plot(df.De, df.eta_prime, "o", ms=4, label="η' (engine)")
        top.plot(df.De, df.eta_double_prime, "s", ms=4, label="η'' (engine)")
        top.plot(de, eta.real, "k-", lw=1, label="closed form")
        top.plot(de, -eta.imag, "k--", lw=1)
        top.set_title(f"{dim}-D, " + r"$\gamma_0$" + f" = {SAOS_STRAIN:g}")
        # The moduli in units of the particle's modulus: G' / eta_s = De eta'', and so on.
        bottom.plot(df.De, df.De * df.eta_double_prime, "o", ms=4, label="G' (engine)")
        bottom.plot(df.De, df.De * df.eta_prime, "s", ms=4, label="G'' (engine)")
        bottom.plot(de, de * -eta.imag, "k-", lw=1, label="closed form")
        bottom.plot(de, de * eta.real, "k--", lw=1)
        bottom.set_yscale("symlog", linthresh=1e-3)
        bottom.set_xlabel("De = ω G")
        for ax in (top, bottom):
            ax.set_xscale("log")
    axes[0, 0].set_ylabel("intrinsic viscosity")
    axes[1, 0].set_ylabel(r"intrinsic moduli / $\eta_s$")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    _common.save(fig, args.out, "moduli.png")

    lines = [f"# {NAME}", ""]
    lines.append(f"Pipkin: {len(pipkin):,} cases, {seconds['pipkin']:.0f} s; regimes: "
                 + ", ".join(f"{k} {v}" for k, v in pipkin.regime.value_counts().items() if v))
    for dim, df in moduli.items():
        eta = complex_viscosity(dim, df.De.to_numpy())
        worst = np.max(np.abs(df.eta_prime - eta.real + 1j * (df.eta_double_prime + eta.imag))
                       / np.abs(eta))
        lines.append(f"moduli {dim}-D: {len(df)} cases, {seconds[f'moduli {dim}-D']:.0f} s; "
                     f"largest relative departure from the closed form {worst:.1e}")
    lines.append("(times of this run; resumed parts are not re-run)")
    _common.summary(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
