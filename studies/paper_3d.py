"""Figures 6-9 of Gao, Hu & Ponte Castañeda (J. Fluid Mech. 687, 2011), section 6, re-made.

An initially spherical, stress-free neo-Hookean particle in unit simple shear (3-D model).

* **fig6** — time course at G = 0.4 (``softparticles.simulate``): (a) aspect ratios
  ω₁ = b/a, ω₂ = c/a and the angle θ, (b) semi-axes a, b, c (initial radius 1; c, along the
  vorticity, grows slightly above 1), (c) principal stresses τ₁₁, τ₂₂, τ₃₃ (τ₁₂ stays zero).
  Dotted lines: the Newton steady state, which the integration reaches to ~1e-10.
* **fig7** — steady states against G: (a) ω₁, ω₂, (b) θ, (c) D = (a − b)/(a + b) with the
  small-G slope D = 1.25 G (the paper reads 1.24 off its figure), (d) τ₁₁, τ₂₂, τ₃₃ (principal
  axes). Lines: Newton solutions of (4.5)-(4.7), (4.9) (``steady_state_curve``); circles:
  Roscoe's (1967) solution with zero solid viscosity (``softparticles.roscoe``), which agrees
  with the lines to ~1e-13; crosses: ends of long integrations.
* **fig8** — steady rheology of the dilute suspension: (a) intrinsic viscosity μ′ (Einstein's
  5/2 as G → 0), changing sign at the neutral G₀ ≈ 0.8774 (marked; the paper: "approximately
  0.88"), (b) normal stress differences N₁ > 0 > N₂, |N₂| about a tenth of N₁. Same symbols as
  figure 7 (Roscoe's rheology here is (4.18) evaluated on his steady state).
* **fig9** — time courses of μ′ (a) and N₁ (b) for G = 0.2, 0.88 and 1.5, with their steady
  values dotted: the overshoot of μ′ before it settles (section 6).

Each figure's data is written next to its PNG as ``figN.parquet`` (long format: a ``source``
column ``newton``, ``roscoe``, ``simulate`` for the steady figures, ``G`` for the time
courses). The script prints the neutral G and the largest deviations between the methods.

Usage: ``python studies/paper_3d.py [--quick] [--out DIR]`` (default
``studies/output/paper_3d/``); ``--quick`` runs a few points only (CI smoke test).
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
from softparticles.roscoe import roscoe_curve
from softparticles.steady import neutral_G, steady_state, steady_state_curve

DEFAULT_OUT = _common.OUTPUT_ROOT / "paper_3d"
G_MAX = 2.0
STEADY_COLUMNS = ["omega1", "omega2", "theta", "a", "b", "c", "D", "tau_aa", "tau_bb",
                  "tau_cc", "mu_int", "N1", "N2"]
ROSCOE = dict(ls="none", marker="o", ms=6, mfc="none", mew=1.2)
SIMULATE = dict(ls="none", marker="x", ms=7, mew=1.5)
T_SIM = 200.0


def steady_table(quick: bool) -> pd.DataFrame:
    """Newton (dense), Roscoe and long-integration steady states in one long table."""
    g_dense = np.linspace(0.005, G_MAX, 40 if quick else 250)
    newton = steady_state_curve(g_dense)
    if not newton.converged.all():
        raise RuntimeError(f"paper_3d: steady states missing: {newton.attrs['failure']}")
    roscoe = roscoe_curve([0.2, 0.88, 1.5] if quick else np.linspace(0.1, G_MAX, 14))
    rows = []
    for g in ([0.4, 1.5] if quick else [0.05, 0.2, 0.4, 0.88, 1.5]):
        end = simulate(g, t_end=T_SIM, n_out=2, rtol=1e-10, atol=1e-12).iloc[-1]
        rows.append({"G": g, **{c: end[c] for c in STEADY_COLUMNS}})
    sim = pd.DataFrame(rows)
    roscoe = roscoe.assign(a=roscoe.alpha1, b=roscoe.alpha2, c=roscoe.alpha3)
    cols = ["source", "G", *STEADY_COLUMNS]
    return pd.concat([newton.assign(source="newton")[cols], roscoe.assign(source="roscoe")[cols],
                      sim.assign(source="simulate")[cols]], ignore_index=True)


def deviations(table: pd.DataFrame) -> dict:
    """Largest |X - Newton| over the steady columns for X = Roscoe, simulate (same G)."""
    out = {}
    for source in ("roscoe", "simulate"):
        part = table[table.source == source]
        ref = pd.DataFrame([steady_state(g).as_dict() for g in part.G])
        out[source] = float(np.max(np.abs(part[STEADY_COLUMNS].to_numpy()
                                          - ref[STEADY_COLUMNS].to_numpy())))
    return out


def _steady_panel(ax, table, columns, labels, colors):
    """Newton lines, Roscoe circles and simulate crosses for several columns."""
    newton = table[table.source == "newton"]
    roscoe = table[table.source == "roscoe"]
    sim = table[table.source == "simulate"]
    for col, label, color in zip(columns, labels, colors, strict=True):
        ax.plot(newton.G, newton[col], color=color, label=label)
        ax.plot(roscoe.G, roscoe[col], color=color, **ROSCOE)
        ax.plot(sim.G, sim[col], color=color, **SIMULATE)
    ax.plot([], [], color="k", **ROSCOE, label="Roscoe (1967), $\\eta_1 = 0$")
    ax.plot([], [], color="k", **SIMULATE, label=f"simulate, t = {T_SIM:g}")
    ax.set(xlabel="$G$", xlim=(0, G_MAX))
    ax.legend(fontsize=8)


def fig6(out: Path, quick: bool) -> None:
    """Time course at G = 0.4 (figure 6)."""
    G = 0.4
    df = simulate(G, t_end=10.0, n_out=201 if quick else 1001, rtol=1e-10, atol=1e-12)
    ref = steady_state(G)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3), constrained_layout=True)
    panels = (
        (("omega1", r"$\omega_1 = b/a$"), ("omega2", r"$\omega_2 = c/a$"),
         ("theta", r"$\theta$ (rad)")),
        (("a", "$a/r_0$"), ("b", "$b/r_0$"), ("c", "$c/r_0$")),
        (("tau_aa", r"$\tau_{11}$"), ("tau_bb", r"$\tau_{22}$"), ("tau_cc", r"$\tau_{33}$"),
         ("tau_ab", r"$\tau_{12}$")),
    )
    titles = ("(a) aspect ratios and orientation", "(b) principal stretches",
              "(c) particle stress, principal axes")
    ylabels = (r"$\omega_1$, $\omega_2$, $\theta$", "semi-axes / initial radius",
               r"$\tau^p / (\mu_f\dot\gamma)$")
    legend_at = ({"loc": "upper right"}, {"loc": "center right", "bbox_to_anchor": (1.0, 0.72)},
                 {"loc": "center right"})
    for ax, panel, title, ylabel, where in zip(axes, panels, titles, ylabels, legend_at,
                                               strict=True):
        for k, (col, label) in enumerate(panel):
            ax.plot(df.t, df[col], color=f"C{k}", label=label)
            if col != "tau_ab":
                ax.axhline(getattr(ref, col), color=f"C{k}", ls=":", lw=1)
        ax.plot([], [], color="k", ls=":", lw=1, label="Newton steady state")
        ax.set(xlabel=r"$t\,\dot\gamma$", ylabel=ylabel, title=title)
        ax.legend(fontsize=8, **where)
    axes[1].axhline(1.0, color="0.6", lw=0.6)
    axes[2].axhline(0.0, color="0.6", lw=0.6)
    fig.suptitle("Figure 6: initially spherical particle in simple shear, $G = 0.4$")
    fig.savefig(out / "fig6.png")
    plt.close(fig)
    cols = ["t", "omega1", "omega2", "theta", "a", "b", "c", "tau_aa", "tau_bb", "tau_cc",
            "tau_ab"]
    df[cols].assign(G=G).to_parquet(out / "fig6.parquet", index=False)


def fig7(out: Path, table: pd.DataFrame) -> None:
    """Steady deformation against G (figure 7)."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.4), constrained_layout=True)
    (ax1, ax2), (ax3, ax4) = axes
    _steady_panel(ax1, table, ["omega1", "omega2"], [r"$\omega_1 = b/a$", r"$\omega_2 = c/a$"],
                  ["C0", "C1"])
    ax1.set(ylabel=r"$\omega_1$, $\omega_2$", ylim=(0, 1.02), title="(a) aspect ratios")
    _steady_panel(ax2, table, ["theta"], [r"$\theta$"], ["C0"])
    ax2.set(ylabel=r"$\theta$ (rad)", title=r"(b) orientation in the $x_1$-$x_2$ plane")
    _steady_panel(ax3, table, ["D"], [r"$D$, Newton"], ["C0"])
    g = np.linspace(0.0, 0.7, 2)
    ax3.plot(g, 1.25 * g, color="C0", ls="--", lw=1, label=r"$D = 1.25\,G$ (small $G$)")
    ax3.legend(fontsize=8)
    ax3.set(ylabel=r"$D = (a-b)/(a+b)$", ylim=(0, 1), title="(c) deformation number")
    _steady_panel(ax4, table, ["tau_aa", "tau_bb", "tau_cc"],
                  [r"$\tau_{11}$", r"$\tau_{22}$", r"$\tau_{33}$"], ["C0", "C1", "C2"])
    ax4.axhline(0.0, color="0.6", lw=0.6)
    ax4.set(ylabel=r"$\tau^p / (\mu_f\dot\gamma)$", title="(d) particle stress, principal axes")
    fig.suptitle("Figure 7: steady deformation of an initially spherical particle "
                 "(lines: Newton)")
    fig.savefig(out / "fig7.png")
    plt.close(fig)
    table[["source", "G", "omega1", "omega2", "theta", "a", "b", "c", "D", "tau_aa", "tau_bb",
           "tau_cc"]].to_parquet(out / "fig7.parquet", index=False)


def fig8(out: Path, table: pd.DataFrame, g0: float) -> None:
    """Steady rheology against G, with the neutral G (figure 8)."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    _steady_panel(ax1, table, ["mu_int"], [r"$\mu'_{\mathrm{eff}}$, Newton"], ["C0"])
    ax1.axhline(0.0, color="0.6", lw=0.6)
    ax1.axhline(2.5, color="0.6", lw=0.6, ls=":")
    ax1.axvline(g0, color="C3", lw=0.8, ls="--")
    ax1.plot([g0], [0.0], marker="D", color="C3", ms=6, ls="none",
             label=f"neutral $G_0 = {g0:.4f}$")
    ax1.annotate(f"$G_0 = {g0:.4f}$", (g0, 0.0), xytext=(g0 + 0.08, 0.6), color="C3",
                 fontsize=9)
    ax1.annotate("Einstein, 5/2", (G_MAX, 2.5), xytext=(G_MAX - 0.3, 2.65), fontsize=8,
                 color="0.4")
    ax1.legend(fontsize=8, loc="lower left")
    ax1.set(ylabel=r"$\mu'_{\mathrm{eff}}$", title="(a) intrinsic viscosity",
            ylim=(None, 3.2))
    _steady_panel(ax2, table, ["N1", "N2"], ["$N_1$", "$N_2$"], ["C0", "C1"])
    ax2.axhline(0.0, color="0.6", lw=0.6)
    ax2.set(ylabel="$N_1$, $N_2$", title="(b) normal stress differences")
    fig.suptitle("Figure 8: steady rheology of a dilute suspension of initially spherical "
                 "particles (per volume fraction)")
    fig.savefig(out / "fig8.png")
    plt.close(fig)
    data = table[["source", "G", "mu_int", "N1", "N2"]]
    neutral = pd.DataFrame({"source": ["neutral_G"], "G": [g0], "mu_int": [0.0],
                            "N1": [np.nan], "N2": [np.nan]})
    pd.concat([data, neutral], ignore_index=True).to_parquet(out / "fig8.parquet", index=False)


def fig9(out: Path, quick: bool) -> None:
    """Time courses of the rheology (figure 9)."""
    g_values = (0.2, 0.88, 1.5)
    frames = []
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    for k, g in enumerate(g_values):
        df = simulate(g, t_end=40.0, n_out=201 if quick else 1001, rtol=1e-10, atol=1e-12)
        ref = steady_state(g)
        frames.append(df[["t", "mu_int", "N1", "N2"]].assign(G=g))
        for ax, col, value in ((ax1, "mu_int", ref.mu_int), (ax2, "N1", ref.N1)):
            ax.plot(df.t, df[col], color=f"C{k}", label=f"$G = {g:g}$")
            ax.axhline(value, color=f"C{k}", ls=":", lw=1)
    for ax in (ax1, ax2):
        ax.plot([], [], color="k", ls=":", lw=1, label="steady (Newton)")
        ax.set(xlabel=r"$t\,\dot\gamma$")
    ax1.legend(fontsize=8, loc="lower right", ncol=2)
    ax2.legend(fontsize=8, loc="upper right")
    ax1.axhline(0.0, color="0.6", lw=0.6)
    ax1.annotate(r"$\mu' = -5/3$ at $t = 0^+$: a stress-free particle", (0.0, -5 / 3),
                 xytext=(4.0, -1.55), fontsize=8, color="0.3",
                 arrowprops=dict(arrowstyle="->", color="0.5", lw=0.8))
    ax1.set(ylabel=r"$\mu'_{\mathrm{eff}}$", title="(a) intrinsic viscosity", ylim=(-5.8, 2.9))
    ax2.set(ylabel="$N_1$", title="(b) first normal stress difference")
    fig.suptitle("Figure 9: rheology of the suspension in time, initially spherical particles")
    fig.savefig(out / "fig9.png")
    plt.close(fig)
    pd.concat(frames, ignore_index=True).to_parquet(out / "fig9.parquet", index=False)


def main(argv=None) -> int:
    """Run the study; returns the exit status."""
    args = _common.parse_args(DEFAULT_OUT.name, __doc__.split("\n\n")[0], argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    # Coarser PNGs in quick mode: rendering dominates the smoke test's run time.
    with plt.rc_context({"savefig.dpi": 60 if args.quick else 120}):
        fig6(out, args.quick)
        table = steady_table(args.quick)
        g0 = neutral_G()
        fig7(out, table)
        fig8(out, table, g0)
        fig9(out, args.quick)
    dev = deviations(table)
    print(f"paper_3d: neutral G (mu' = 0) = {g0:.10f}")
    print(f"paper_3d: largest deviation from Newton: Roscoe {dev['roscoe']:.2e}, "
          f"simulate (t = {T_SIM:g}) {dev['simulate']:.2e}")
    print(f"paper_3d: wrote fig6-fig9 (.png, .parquet) to {out} in "
          f"{time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
