"""Gent particles in uniaxial extension: steady stretch and extensional viscosity against G.

3-D, an initially spherical, stress-free Gent particle (extensibility Jm in {5, 10, 20, 50,
inf}; inf is the neo-Hookean solid) in uniaxial extension at unit rate, G log-spaced in
[0.03, 100]: a study of 48 x 5 = 240 cases (``--quick``: 8 x 5), t_end 120, and the Newton
steady states of :func:`softparticles.steady_state_curve` for each Jm (dense in G).

Figure ``stretch.png``: (a) the steady stretch a (the semi-axis along the extension; the
particle is a prolate spheroid b = c = a^(-1/2)), (b) the intrinsic extensional viscosity
``(Xi_11 - Xi_22) / (2 (D0_11 - D0_22)) = N1 / 3``, normalised so that a rigid sphere gives
Einstein's 5/2 (both per volume fraction). Lines: Newton; markers: the study's steady cases
(window means). The dashed line marks the neo-Hookean fold G_c, where its steady branch ends:
above it the neo-Hookean particle stretches without bound (the study's cases there end
"stretching"), while every finite Jm keeps a steady state, its stretch bounded by the limit
``a^2 + 2/a - 3 = Jm`` (dotted): the suspension is extension-thickening, its extensional
viscosity rising with G to a plateau that grows with Jm (the stress that holds the particle at
its limiting shape, ``P tau_e = D0``).

Checked (``summary.md``): the study's steady stretch against the Newton line; the Newton
stretch against the scalar equation of the steady state, ``D0 = P tau_e`` (D^p = 0), is a test
of the suite (``tests/test_materials.py``).

Run: ``python studies/gent_extension.py [--quick] [--out DIR] [--threads N] [--overwrite]``.
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # sibling module of the study scripts; selects matplotlib's Agg backend
import numpy as np

NAME = "gent_extension"
JM = (5.0, 10.0, 20.0, 50.0, math.inf)
G_RANGE = (0.03, 100.0)
#: D0_11 - D0_22 of uniaxial extension at unit rate.
RATE_DIFFERENCE = 1.5


def spec(quick: bool) -> dict:
    """The study: 48 x 5 cases (8 x 5 with quick)."""
    return {
        "study": {"name": NAME, "dim": 3, "material": "gent"},
        "parameters": {
            "G": {"log": list(G_RANGE), "n": 8 if quick else 48},
            "Jm": list(JM),
            "flow": "uniaxial_extension",
        },
        "integration": {"t_end": 120.0, "rtol": 1e-8, "atol": 1e-10},
        "classification": {"transient": 20.0, "steady_tol": 1e-7},
    }


def newton_curves(quick: bool) -> dict:
    """Steady states along G for each Jm, and the neo-Hookean fold (``G_reached``)."""
    from softparticles import steady_state_curve

    grid = np.geomspace(*G_RANGE, 40 if quick else 200)
    curves = {}
    for jm in JM:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the neo-Hookean branch ends: NaN rows after it
            curves[jm] = steady_state_curve(grid, flow="uniaxial_extension", material="gent",
                                            Jm=jm)
    return curves


def stretch_of(omega1):
    """The stretch a of the unit-volume prolate spheroid b = c = a^(-1/2), from b/a = a^(-3/2)."""
    return np.asarray(omega1, dtype=float) ** (-2.0 / 3.0)


def figure(df, curves):
    """The two panels: stretch and extensional viscosity against G."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.6), constrained_layout=True)
    ax_a, ax_v = fig.subplots(1, 2)
    colors = ("#0072B2", "#009E73", "#E69F00", "#CC79A7", "#000000")
    g_fold = curves[math.inf].attrs["G_reached"]
    for jm, color in zip(JM, colors, strict=True):
        label = "neo-Hookean" if math.isinf(jm) else f"$J_m$ = {jm:g}"
        curve = curves[jm][curves[jm].converged]
        ax_a.plot(curve.G, curve.a, color=color, label=label)
        ax_v.plot(curve.G, curve.N1 / (2.0 * RATE_DIFFERENCE), color=color, label=label)
        part = df[(df["Jm"] == jm) & (df["regime"] == "steady")]
        ax_a.plot(part.G, stretch_of(part.omega1_mean), ls="none", marker="o", ms=5,
                  mfc="none", color=color)
        ax_v.plot(part.G, part.N1_mean / (2.0 * RATE_DIFFERENCE), ls="none", marker="o", ms=5,
                  mfc="none", color=color)
        if math.isfinite(jm):  # the limit of stretch: a^2 + 2/a - 3 = Jm
            from scipy.optimize import brentq

            a_max = brentq(lambda a, jm=jm: a * a + 2.0 / a - 3.0 - jm, 1.0 + 1e-12, 1e3)
            ax_a.axhline(a_max, color=color, ls=":", lw=0.8)
    for ax in (ax_a, ax_v):
        ax.axvline(g_fold, color="0.4", ls="--", lw=1.0)
        ax.set_xscale("log")
        ax.set_xlabel("G")
    ax_a.text(g_fold * 1.08, 0.97, f"neo-Hookean fold\nG = {g_fold:.4f}", va="top",
              transform=ax_a.get_xaxis_transform(), fontsize=8, color="0.3")
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    for ax in (ax_a, ax_v):
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax_a.set_ylabel("steady stretch a (semi-axis along the extension)")
    ax_v.set_ylabel("intrinsic extensional viscosity $N_1 / 3$")
    ax_v.axhline(2.5, color="0.6", lw=0.8)
    ax_a.legend(fontsize=8, loc="upper left")
    ax_a.set_title("(a) stretch: lines Newton, circles the study", fontsize=10)
    ax_v.set_title("(b) extensional viscosity (2.5: Einstein)", fontsize=10)
    fig.suptitle("Gent particles in uniaxial extension: initially spherical, steady states")
    return fig


def main(argv=None) -> int:
    """Run the study and the Newton curves, draw and check them."""
    args = _common.parse_args(NAME, __doc__.splitlines()[0], argv)
    args.out.mkdir(parents=True, exist_ok=True)
    df, seconds = _common.run(spec(args.quick), args.out, args)
    curves = newton_curves(args.quick)
    _common.save(figure(df, curves), args.out, "stretch.png")
    lines = [f"# {NAME}", "", f"{len(df):,} cases, {seconds:.0f} s (this run; resumed parts "
             "are not re-run)", "",
             f"neo-Hookean fold (end of the Newton branch): G_c = "
             f"{curves[math.inf].attrs['G_reached']:.6f}", ""]
    counts = df.groupby(["Jm", "regime"], observed=True).size().unstack(fill_value=0)
    lines += [_common.markdown_table(counts), ""]
    from softparticles import steady_state

    for jm in JM:
        part = df[(df["Jm"] == jm) & (df["regime"] == "steady")]
        worst = 0.0
        for row in part.itertuples():
            s = steady_state(row.G, flow="uniaxial_extension", material="gent", Jm=jm)
            worst = max(worst, abs(stretch_of(row.omega1_mean) / s.a - 1.0))
        lines.append(f"- Jm = {jm:g}: {len(part)} steady cases, stretch against Newton: "
                     f"largest relative difference {worst:.1e}")
    _common.summary(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
