"""Figures 2-5 of Gao, Hu & Ponte Castañeda (J. Fluid Mech. 687, 2011), section 5, re-made.

An initially circular, stress-free neo-Hookean cylinder in unit simple shear (2-D model).

* **fig2** — time course at G = 0.2 from ``softparticles.simulate``: (a) the orientation θ of
  the long axis and the aspect ratio ω = b/a, (b) the stresses τ₁₁, τ₂₂, τ₁₂ in the particle's
  principal axes. They settle on the closed-form steady state (5.1), (5.2) (dotted lines); τ₁₂
  stays zero throughout.
* **fig3** — steady ω, θ (a) and the lab-frame stresses τ₁₁, τ₂₂, τ₁₂ (b) against G: the closed
  forms (5.1)-(5.4) rotated back by θ (lines; in lab axes they reduce to τ₁₁ = 4G, τ₂₂ = 0,
  τ₁₂ = 2), with Newton solutions of (4.5), (4.6), (4.10) (``steady_state_curve``) and the ends
  of long integrations (``simulate``) as symbols.
* **fig4** — the deformation number D = (a − b)/(a + b) against G: (5.5) D = G/√(1 + G²), the
  linear theory D = G (dashed), engine points.
* **fig5** — the dilute-suspension rheology (5.8): intrinsic viscosity μ′ = 2(1 − G²) (a) and
  first normal stress difference N₁ = 8G (b), engine points over the curves (the paper's
  figure 5 adds FEM results at finite concentration, not reproduced here).

The engine agrees with the closed forms to ~1e-12 (Newton) and ~1e-8 (integration to t = 300);
the script prints the largest deviations. Each figure's data is written next to its PNG as
``figN.parquet`` (long format, a ``source`` column: ``closed_form``, ``newton``,
``simulate``).

Usage: ``python studies/paper_2d.py [--quick] [--out DIR]`` (default
``studies/output/paper_2d/``); ``--quick`` runs a few points only (CI smoke test).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # sibling module of the study scripts; selects matplotlib's Agg backend
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from softparticles import simulate
from softparticles.steady import steady_state_curve

DEFAULT_OUT = _common.OUTPUT_ROOT / "paper_2d"
G_MAX = 2.0
STYLE = {
    "newton": dict(ls="none", marker="o", ms=5, mfc="none", mew=1.2),
    "simulate": dict(ls="none", marker="x", ms=7, mew=1.5),
}
LABEL = {"newton": "Newton, (4.5)-(4.6)", "simulate": "simulate, t = 300"}


def closed_form(G) -> pd.DataFrame:
    """Steady state (5.1)-(5.5), (5.8), with the stresses also in lab axes.

    Parameters
    ----------
    G : array_like
        Values of G.

    Returns
    -------
    pandas.DataFrame
        Columns ``G, omega, theta, tau_aa, tau_bb, D12, W12, D, mu_int, N1`` and the lab-frame
        ``tau_11, tau_22, tau_12`` (the principal stresses rotated back by theta).
    """
    G = np.asarray(G, dtype=float)
    s = np.sqrt(1.0 + G**2)
    theta = 0.5 * np.arctan(1.0 / G)
    t_aa, t_bb = 2.0 * (s + G), 2.0 * (G - s)
    c, n = np.cos(theta), np.sin(theta)
    return pd.DataFrame({
        "G": G, "omega": (s - G) ** 2, "theta": theta, "tau_aa": t_aa, "tau_bb": t_bb,
        "D12": G * s, "W12": 0.5 + G**2, "D": G / s, "mu_int": 2.0 * (1.0 - G**2),
        "N1": 8.0 * G, "tau_11": t_aa * c * c + t_bb * n * n, "tau_22": t_aa * n * n + t_bb * c * c,
        "tau_12": (t_aa - t_bb) * c * n,
    })


def steady_table(quick: bool) -> pd.DataFrame:
    """Closed form (dense), Newton and long-integration steady states, one long table."""
    dense = closed_form(np.linspace(0.005, G_MAX, 400)).assign(source="closed_form")
    g_newton = np.linspace(0.1, G_MAX, 5 if quick else 20)
    newton = steady_state_curve(g_newton, dim=2)
    newton = newton.rename(columns={"omega1": "omega"}).assign(source="newton")
    g_sim = [0.2, 1.0] if quick else [0.05, 0.2, 0.5, 0.8, 1.2, 1.6, 2.0]
    rows = []
    for g in g_sim:
        end = simulate(g, dim=2, t_end=300.0, n_out=2, rtol=1e-10, atol=1e-12).iloc[-1]
        rows.append({"G": g, "omega": end.omega1, "theta": end.theta, "tau_aa": end.tau_aa,
                     "tau_bb": end.tau_bb, "D": end.D, "mu_int": end.mu_int, "N1": end.N1,
                     "tau_11": end.tau_11, "tau_22": end.tau_22, "tau_12": end.tau_12})
    sim = pd.DataFrame(rows).assign(source="simulate")
    cols = ["source", "G", "omega", "theta", "tau_aa", "tau_bb", "tau_11", "tau_22", "tau_12",
            "D", "mu_int", "N1"]
    return pd.concat([dense[cols], newton[cols], sim[cols]], ignore_index=True)


def deviations(table: pd.DataFrame) -> dict:
    """Largest |engine - closed form| per source over omega, theta, stresses, D, mu', N1."""
    out = {}
    for source in ("newton", "simulate"):
        part = table[table.source == source]
        ref = closed_form(part.G.to_numpy())
        cols = ["omega", "theta", "tau_aa", "tau_bb", "tau_11", "tau_22", "tau_12", "D",
                "mu_int", "N1"]
        out[source] = float(np.max(np.abs(part[cols].to_numpy() - ref[cols].to_numpy())))
    return out


def _engine_points(ax, table, column, color, labelled=True):
    """Newton and simulate symbols for one column (labelled for the legend or not)."""
    for source in ("newton", "simulate"):
        part = table[table.source == source]
        ax.plot(part.G, part[column], color=color, **STYLE[source],
                label=LABEL[source] if labelled else None)


def fig2(out: Path, quick: bool) -> pd.DataFrame:
    """Time course at G = 0.2 (figure 2)."""
    G = 0.2
    df = simulate(G, dim=2, t_end=8.0, n_out=161 if quick else 801, rtol=1e-10, atol=1e-12)
    data = df[["t", "theta", "omega1", "tau_aa", "tau_bb", "tau_ab"]].rename(
        columns={"omega1": "omega"})
    ref = closed_form([G]).iloc[0]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    ax1.plot(data.t, data.theta, color="C0", label=r"$\theta$ (rad)")
    ax1.plot(data.t, data.omega, color="C1", label=r"$\omega = b/a$")
    for value, color in ((ref.theta, "C0"), (ref.omega, "C1")):
        ax1.axhline(value, color=color, ls=":", lw=1)
    ax1.plot([], [], color="k", ls=":", lw=1, label="steady state (5.1)")
    ax1.set(xlabel=r"$t\,\dot\gamma$", ylabel=r"$\theta$, $\omega$",
            title=r"(a) orientation and aspect ratio, $G = 0.2$")
    ax1.legend()
    for col, color, label in (("tau_aa", "C0", r"$\tau_{11}$"), ("tau_bb", "C1", r"$\tau_{22}$"),
                              ("tau_ab", "C2", r"$\tau_{12}$")):
        ax2.plot(data.t, data[col], color=color, label=label)
    for value, color in ((ref.tau_aa, "C0"), (ref.tau_bb, "C1")):
        ax2.axhline(value, color=color, ls=":", lw=1)
    ax2.plot([], [], color="k", ls=":", lw=1, label="steady state (5.2)")
    ax2.axhline(0.0, color="0.6", lw=0.6)
    ax2.set(xlabel=r"$t\,\dot\gamma$", ylabel=r"$\tau^p / (\mu_f\dot\gamma)$",
            title="(b) particle stress, principal axes")
    ax2.legend(loc="center right", bbox_to_anchor=(1.0, 0.63))
    fig.suptitle("Figure 2: 2-D circular particle in simple shear, time course")
    fig.savefig(out / "fig2.png")
    plt.close(fig)
    data = data.assign(G=G)
    data.to_parquet(out / "fig2.parquet", index=False)
    return data


def fig3(out: Path, table: pd.DataFrame) -> None:
    """Steady omega, theta and lab-frame stresses against G (figure 3)."""
    dense = table[table.source == "closed_form"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for col, color, label in (("theta", "C0", r"$\theta$ (rad)"), ("omega", "C1", r"$\omega$")):
        ax1.plot(dense.G, dense[col], color=color, label=f"{label}, (5.1)")
        _engine_points(ax1, table, col, color, labelled=False)
    _legend_sources(ax1)
    ax1.set(xlabel="$G$", ylabel=r"$\theta$, $\omega$", xlim=(0, G_MAX), ylim=(0, 1.02),
            title="(a) steady orientation and aspect ratio")
    for col, color, label in (("tau_11", "C0", r"$\tau_{11}$"), ("tau_22", "C1", r"$\tau_{22}$"),
                              ("tau_12", "C2", r"$\tau_{12}$")):
        ax2.plot(dense.G, dense[col], color=color, label=f"{label}, (5.2) in lab axes")
        _engine_points(ax2, table, col, color, labelled=False)
    _legend_sources(ax2)
    ax2.set(xlabel="$G$", ylabel=r"$\tau^p / (\mu_f\dot\gamma)$", xlim=(0, G_MAX),
            title="(b) steady particle stress, laboratory axes")
    fig.suptitle("Figure 3: steady states of the 2-D particle")
    fig.savefig(out / "fig3.png")
    plt.close(fig)
    table[["source", "G", "omega", "theta", "tau_11", "tau_22", "tau_12", "tau_aa",
           "tau_bb"]].to_parquet(out / "fig3.parquet", index=False)


def _legend_sources(ax):
    """Legend with black entries for the two kinds of engine symbols."""
    for source in ("newton", "simulate"):
        ax.plot([], [], color="k", **STYLE[source], label=LABEL[source])
    ax.legend(fontsize=8)


def fig4(out: Path, table: pd.DataFrame) -> None:
    """Deformation number against G (figure 4)."""
    dense = table[table.source == "closed_form"]
    fig, ax = plt.subplots(figsize=(5.8, 4.4), constrained_layout=True)
    ax.plot(dense.G, dense.D, color="C0", label=r"(5.5) $D = G/\sqrt{1+G^2}$")
    ax.plot(dense.G, dense.G, color="C0", ls="--", lw=1, label="linear theory $D = G$")
    _engine_points(ax, table, "D", "C3")
    ax.set(xlabel="$G$", ylabel=r"$D = (a-b)/(a+b)$", xlim=(0, G_MAX), ylim=(0, 1),
           title="Figure 4: deformation number (2-D)")
    ax.legend(fontsize=8)
    fig.savefig(out / "fig4.png")
    plt.close(fig)
    table[["source", "G", "D"]].to_parquet(out / "fig4.parquet", index=False)


def fig5(out: Path, table: pd.DataFrame) -> None:
    """Dilute-suspension intrinsic viscosity and first normal stress difference (figure 5)."""
    dense = table[table.source == "closed_form"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    ax1.plot(dense.G, dense.mu_int, color="C0", label=r"(5.8) $\mu' = 2(1-G^2)$")
    _engine_points(ax1, table, "mu_int", "C3")
    ax1.axhline(0.0, color="0.6", lw=0.6)
    ax1.axvline(1.0, color="0.6", lw=0.6, ls="--")
    ax1.annotate("neutral, $G = 1$", (1.0, 0.0), xytext=(1.1, 0.9), fontsize=8)
    ax1.set(xlabel="$G$", ylabel=r"$\mu'_{\mathrm{eff}}$", xlim=(0, G_MAX),
            title="(a) intrinsic viscosity")
    ax1.legend(fontsize=8)
    ax2.plot(dense.G, dense.N1, color="C0", label=r"(5.8) $N_1 = 8G$")
    _engine_points(ax2, table, "N1", "C3")
    ax2.set(xlabel="$G$", ylabel=r"$N_1$", xlim=(0, G_MAX),
            title="(b) first normal stress difference")
    ax2.legend(fontsize=8)
    fig.suptitle("Figure 5: dilute rheology of the 2-D suspension (per volume fraction)")
    fig.savefig(out / "fig5.png")
    plt.close(fig)
    table[["source", "G", "mu_int", "N1"]].to_parquet(out / "fig5.parquet", index=False)


def main(argv=None) -> int:
    """Run the study; returns the exit status."""
    args = _common.parse_args(DEFAULT_OUT.name, __doc__.split("\n\n")[0], argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    # Coarser PNGs in quick mode: rendering dominates the smoke test's run time.
    with plt.rc_context({"savefig.dpi": 60 if args.quick else 120}):
        fig2(out, args.quick)
        table = steady_table(args.quick)
        fig3(out, table)
        fig4(out, table)
        fig5(out, table)
    dev = deviations(table)
    print(f"paper_2d: largest deviation from (5.1)-(5.8): Newton {dev['newton']:.2e}, "
          f"simulate {dev['simulate']:.2e}")
    print(f"paper_2d: wrote fig2-fig5 (.png, .parquet) to {out} in "
          f"{time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
