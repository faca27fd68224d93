"""Draw the figures of README.md and docs/: ``overview.png`` and ``regimes.png``.

Run from the repository root (it runs a few short trajectories, a 1,200-case 2-D study in a
temporary directory and a steady-state curve; the first run compiles the kernels)::

    .venv/bin/python docs/figures/make_figures.py

The regime of every example trajectory drawn in ``regimes.png`` is checked with the study
engine's classification (the same cases as a one-row-each study), so the labels in the
picture are what a study reports for them.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

import softparticles as sp
from softparticles.plots import REGIME_COLORS

HERE = Path(__file__).resolve().parent

#: The particle of overview.png's first panel (trembling) and the times drawn: one cycle.
OVERVIEW_G, OVERVIEW_ASPECT = 0.5, 0.5
OVERVIEW_TIMES = (27.0, 28.0, 29.0, 30.0, 32.0, 34.0)

#: The four regimes drawn in regimes.png: (regime, G, initial b/a, flow, t_end, times drawn).
EXAMPLES = (
    ("steady", 0.3, 1.0, "shear", 40.0, (0.0, 2.0, 5.0, 40.0)),
    ("trembling", 1.0, 0.5, "shear", 60.0, (11.0, 13.0, 15.0, 17.0)),
    ("tumbling", 0.05, 0.5, "shear", 40.0, (0.0, 3.0, 6.0, 9.0)),
    ("stretching", 1.0, 1.0, "planar_extension", 3.0, (0.0, 0.5, 1.0, 1.5)),
)


def axes_of(aspect_b: float) -> tuple[float, float]:
    """Semi-axes (a, b) of unit area with b/a = ``aspect_b`` (the studies' initial shape)."""
    return aspect_b ** -0.5, aspect_b ** 0.5


def draw_shapes(ax, df, times, color, overlay=False):
    """The particle's outline at ``times``, faint to strong: side by side, or one over another.

    Side by side, the outlines are spaced by the longest of them, so none overlap.
    """
    rows = [df.iloc[int(np.argmin(np.abs(df.t.to_numpy() - t)))] for t in times]
    spacing = 0.0 if overlay else 2.0 * max(row.a for row in rows) + 0.4
    for k, row in enumerate(rows):
        angle = 0.0 if math.isnan(row.theta) else math.degrees(row.theta)
        alpha = 0.35 + 0.65 * k / max(len(rows) - 1, 1)
        ax.add_patch(Ellipse((k * spacing, 0.0), 2 * row.a, 2 * row.b, angle=angle,
                             facecolor=color, edgecolor="black", linewidth=0.6, alpha=alpha))
    reach = max(row.a for row in rows) + 0.2
    if overlay:
        ax.text(0.0, -1.4, "t = " + ", ".join(f"{row.t:g}" for row in rows), ha="center",
                va="top", fontsize=7)
    else:
        for k, row in enumerate(rows):
            ax.text(k * spacing, -1.4, f"t = {row.t:g}", ha="center", va="top", fontsize=7)
    ax.set_xlim(-reach, (len(rows) - 1) * spacing + reach)
    ax.set_ylim(-2.0, 1.4)
    ax.set_aspect("equal", adjustable="box")
    ax.axis("off")


def check_regimes(workdir: Path) -> None:
    """Each example, run as a study case, gets the regime its panel is labelled with."""
    for regime, g, aspect_b, flow, _, _ in (*EXAMPLES, ("trembling", OVERVIEW_G,
                                                         OVERVIEW_ASPECT, "shear", 0, ())):
        spec = {"study": {"name": f"figure_{regime}_{g:g}", "dim": 2},
                "parameters": {"G": g, "aspect_b": aspect_b, "flow": flow},
                "integration": {"t_end": 300.0}}
        out = sp.run_study(spec, out=workdir / f"{regime}_{g:g}", progress=False)
        found = sp.load(out)["regime"].iloc[0]
        if found != regime:
            sys.exit(f"regimes.png: the {regime} example is classified {found!r}")


def regimes_figure(path: Path) -> None:
    """One column per regime: the particle's outline at a few times, and theta (or a/b)."""
    fig, grid = plt.subplots(2, 4, figsize=(10.0, 3.9), height_ratios=(1.0, 1.25))
    for col, (regime, g, aspect_b, flow, t_end, times) in enumerate(EXAMPLES):
        df = sp.simulate(g, flow=flow, dim=2, axes=axes_of(aspect_b), t_end=t_end, n_out=1201)
        shapes, signal = grid[0, col], grid[1, col]
        start = "circle" if aspect_b == 1.0 else f"b/a = {aspect_b:g}"
        shapes.set_title(f"{regime}\nG = {g:g}, {start}, {flow.replace('_', ' ')}",
                         fontsize=9)
        draw_shapes(shapes, df, times, REGIME_COLORS[regime], overlay=regime == "stretching")
        if regime == "stretching":
            signal.semilogy(df.t, df.a / df.b, color="black", linewidth=1.0)
            signal.set_ylabel("a/b", fontsize=8)
        else:
            signal.plot(df.t, np.degrees(df.theta), color="black", linewidth=1.0)
            signal.set_ylabel("θ (deg)", fontsize=8)
        signal.set_xlabel("t (1/rate)", fontsize=8)
        signal.tick_params(labelsize=7)
        signal.set_xlim(0.0, t_end)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def overview_figure(path: Path, workdir: Path) -> None:
    """One trajectory, a study's regime map and the steady rheology, side by side."""
    fig = plt.figure(figsize=(10.0, 3.6))
    left = fig.add_axes((0.01, 0.12, 0.30, 0.76))
    middle = fig.add_axes((0.40, 0.16, 0.25, 0.70))
    right = fig.add_axes((0.73, 0.16, 0.25, 0.70))

    # (a) One particle: an initially elliptic, stress-free cylinder in simple shear, over one
    # cycle of its trembling (shape and angle oscillate while the material tank-treads).
    df = sp.simulate(OVERVIEW_G, dim=2, axes=axes_of(OVERVIEW_ASPECT), t_end=40.0, n_out=801)
    rows = [df.iloc[int(np.argmin(np.abs(df.t.to_numpy() - t)))] for t in OVERVIEW_TIMES]
    dx = 2.0 * max(row.a for row in rows) + 0.3
    dy = 4.4
    for k, row in enumerate(rows):
        x, y = (k % 3) * dx, -(k // 3) * dy
        left.add_patch(Ellipse((x, y), 2 * row.a, 2 * row.b, angle=math.degrees(row.theta),
                               facecolor=REGIME_COLORS["trembling"], edgecolor="black",
                               linewidth=0.7))
        left.text(x, y - 1.9, f"t = {row.t:g}", ha="center", va="top", fontsize=8)
    top, bottom = 2.2, -dy - 2.9
    for y, sign in ((top, 1.0), (bottom, -1.0)):  # the shear flow u1 = x2, above and below
        left.annotate("", xy=(dx + sign * 1.5 * dx, y), xytext=(dx, y),
                      arrowprops={"arrowstyle": "->", "linewidth": 0.8})
    left.text(2.6 * dx, top + 0.3, "u₁ = x₂", fontsize=8, ha="right", va="bottom")
    left.set_xlim(-0.6 * dx, 2.6 * dx)
    left.set_ylim(bottom - 0.6, top + 1.2)
    left.set_aspect("equal", adjustable="box")
    left.axis("off")
    left.set_title(f"one particle: sp.simulate\n(2-D, G = {OVERVIEW_G:g}, b/a = "
                   f"{OVERVIEW_ASPECT:g} at t = 0: trembling)", fontsize=9)

    # (b) A study: the regime of every (G, initial b/a) of a 2-D shear grid.
    spec = {"study": {"name": "overview", "dim": 2},
            "parameters": {"G": {"log": [0.01, 10.0], "n": 40},
                           "aspect_b": {"linear": [0.1, 1.0], "n": 30}},
            "integration": {"t_end": 150.0}}
    data = sp.load(sp.run_study(spec, out=workdir / "overview", progress=False))
    gs, bs = np.sort(data.G.unique()), np.sort(data.aspect_b.unique())
    labels = list(REGIME_COLORS)
    table = data.pivot(index="aspect_b", columns="G", values="regime").loc[bs, gs]
    codes = np.vectorize(labels.index)(table.astype(str).to_numpy())
    cmap = matplotlib.colors.ListedColormap(list(REGIME_COLORS.values()))
    g_edges = np.sqrt(gs[1:] * gs[:-1])
    g_edges = np.concatenate([[gs[0] ** 2 / g_edges[0]], g_edges, [gs[-1] ** 2 / g_edges[-1]]])
    b_mid = 0.5 * (bs[1:] + bs[:-1])
    b_edges = np.concatenate([[2 * bs[0] - b_mid[0]], b_mid, [2 * bs[-1] - b_mid[-1]]])
    middle.pcolormesh(g_edges, b_edges, codes, cmap=cmap, vmin=-0.5, vmax=len(labels) - 0.5)
    middle.set_xscale("log")
    middle.set_xlabel("G", fontsize=8)
    middle.set_ylabel("initial b/a", fontsize=8)
    middle.tick_params(labelsize=7)
    middle.set_title(f"a study: sp.run_study\n(2-D shear, {len(data):,} cases)", fontsize=9)
    shown = [r for r in labels if (data.regime == r).any()]
    handles = [matplotlib.patches.Patch(color=REGIME_COLORS[r], label=r) for r in shown]
    middle.legend(handles=handles, fontsize=7, loc="lower right", framealpha=0.9)

    # (c) Rheology of the dilute suspension: steady states of initially round particles (3-D).
    curve = sp.steady_state_curve(np.geomspace(0.02, 3.0, 60))
    right.plot(curve.G, curve.mu_int, color="black", label="\u03bc\u2032 (intrinsic viscosity)")
    right.plot(curve.G, curve.N1, color="#0072B2", label="N₁")
    right.plot(curve.G, curve.N2, color="#D55E00", label="N₂")
    right.axhline(0.0, color="grey", linewidth=0.5)
    right.set_xscale("log")
    right.set_ylim(-6.0, 10.0)
    right.set_xlabel("G", fontsize=8)
    right.tick_params(labelsize=7)
    right.legend(fontsize=7, loc="upper left")
    right.set_title("rheology: sp.steady_state_curve\n(3-D, initially spherical)", fontsize=9)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main() -> None:
    """Check the examples' regimes, then draw both figures next to this script."""
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        check_regimes(workdir)
        regimes_figure(HERE / "regimes.png")
        overview_figure(HERE / "overview.png", workdir)
    print(f"wrote {HERE / 'regimes.png'} and {HERE / 'overview.png'}")


if __name__ == "__main__":
    main()
