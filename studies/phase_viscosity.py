"""Phase diagrams of viscous (Kelvin-Voigt) particles in simple shear over (G, kappa).

3-D, initially stress-free: a sphere and prolate spheroids of a/b = a/c = 2 and 4 with the long
axis along the flow (in the shear plane); G log-spaced in [1e-2, 10] x viscosity ratio kappa
log-spaced in [1e-2, 1e2], 64 x 64 x 3 = 12,288 cases, t_end 400 (``--quick``: 6 x 5 x 3,
t_end 120). Maps of the regime and of the window-averaged intrinsic viscosity mu' over the
(G, kappa) plane, one panel per initial shape (mu' only where the particle is steady,
trembling or tumbling, its colours saturating at +-4).

What it shows, and what it is checked against (``summary.md``):

* The sphere reaches Roscoe's (1967) steady tank-treading state with solid viscosity: its mu'
  is compared with :func:`softparticles.roscoe_steady_state` on the steady cells. Above
  kappa ~ 2 Roscoe's branch ends at a finite deformation (cos 2 theta = 1 in his (80)), which
  the steady states approach as G grows; there the approach is a swinging of the orientation
  that decays on the elastic relaxation time ~ (3 + 2 kappa) G / 2, so for large kappa G the
  particle still swings at t_end ("trembling" with ``amp_ratio`` just below 1, or
  "undetermined").
* The prolate spheroids tumble at small G and tremble at larger G; a more viscous particle
  deforms more slowly, so tumbling reaches to larger G as kappa grows, and at large kappa the
  particle tumbles at every G near Jeffery's period 2 pi (r + 1/r): the tumbling periods at
  the largest kappa are compared with it (kappa = 100 is not rigid: the period follows the
  mean shape, within a few per cent of Jeffery's at small G).

Run: ``python studies/phase_viscosity.py [--quick] [--out DIR] [--threads N] [--overwrite]``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # sibling module of the study scripts

NAME = "phase_viscosity"
SHAPES = (1.0, 2.0, 4.0)  # initial a/b = a/c
#: The colours of the mu' map saturate at +-MU_CLIP.
MU_CLIP = 4.0


def spec(quick: bool) -> dict:
    """The study: 64 x 64 x 3 cases (6 x 5 x 3 with quick)."""
    n_g, n_k = (6, 5) if quick else (64, 64)
    return {
        "study": {"name": NAME, "dim": 3},
        "parameters": {
            "G": {"log": [1e-2, 10.0], "n": n_g},
            "viscosity_ratio": {"log": [1e-2, 1e2], "n": n_k},
            "a_over_b": list(SHAPES),
            "aspect_c": "aspect_b",
            "flow": "shear",
        },
        # Slow dynamics at large kappa G (relaxation time ~ (3 + 2 kappa) G / 2): a long
        # window, after a transient that covers the first swings.
        "integration": {"t_end": 120.0 if quick else 400.0, "rtol": 1e-6, "atol": 1e-9},
        "classification": {"transient": 40.0 if quick else 100.0, "periods": 3},
    }


def settled_mu(df):
    """``df`` with mu'_mean NaN (grey) where it is no property of the flow.

    Cells that stretch without bound or are still undetermined at t_end have a window mean of
    a transient (down to about -70); masking them keeps the colour scale on the steady and
    periodic states.
    """
    out = df.copy()
    out.loc[~out["regime"].isin(["steady", "trembling", "tumbling"]), "mu_int_mean"] = math.nan
    out["mu_int_mean"] = out["mu_int_mean"].clip(-MU_CLIP, MU_CLIP)
    return out


def roscoe_check(df, every: int = 4) -> tuple[int, float]:
    """Largest |mu'_window - mu'_Roscoe| over the sphere's steady cells (a sub-grid of them)."""
    from softparticles import roscoe_steady_state

    sphere = df[(df["a_over_b"] == 1.0) & (df["regime"] == "steady")]
    gs = sorted(sphere["G"].unique())[::every]
    ks = sorted(sphere["viscosity_ratio"].unique())[::every]
    picked = sphere[sphere["G"].isin(gs) & sphere["viscosity_ratio"].isin(ks)]
    worst = 0.0
    for row in picked.itertuples():
        ref = roscoe_steady_state(row.G, viscosity_ratio=row.viscosity_ratio)
        worst = max(worst, abs(row.mu_int_mean - ref.mu_int))
    return len(picked), worst


def swinging_line(df) -> str:
    """The sphere's 'trembling' cells: their amplitude ratio (< 1: a swinging that decays)."""
    part = df[(df["a_over_b"] == 1.0) & (df["regime"] == "trembling")]
    if part.empty:
        return "- sphere: no trembling cells"
    return (f"- sphere, {len(part)} trembling cells (kappa >= {part['viscosity_ratio'].min():.3g})"
            f": amplitude ratio over the window {part['amp_ratio'].min():.2f} to "
            f"{part['amp_ratio'].max():.2f}, median {part['amp_ratio'].median():.2f} (< 1: the "
            "swinging decays towards the steady state)")


def jeffery_check(df) -> list[str]:
    """Tumbling periods of the prolate spheroids at the largest kappa against Jeffery's."""
    lines = []
    top = df["viscosity_ratio"].max()
    for r in SHAPES[1:]:
        part = df[(df["a_over_b"] == r) & (df["viscosity_ratio"] == top)
                  & (df["regime"] == "tumbling")]
        if part.empty:
            continue
        jeffery = 2.0 * math.pi * (r + 1.0 / r)
        err = (part["period"] / jeffery - 1.0).abs()
        lines.append(f"- a/b = {r:g}, kappa = {top:g}: {len(part)} tumbling cells of "
                     f"{int((df['a_over_b'] == r).sum() / df['viscosity_ratio'].nunique())}, "
                     f"period / Jeffery's 2 pi (r + 1/r) = {jeffery:.4f} - 1: up to "
                     f"{err.max():.1e} (G up to {part['G'].max():.3g})")
    return lines


def main(argv=None) -> int:
    """Run the study and draw its maps."""
    from softparticles.plots import phase_diagram

    args = _common.parse_args(NAME, __doc__.splitlines()[0], argv)
    args.out.mkdir(parents=True, exist_ok=True)
    df, seconds = _common.run(spec(args.quick), args.out, args)
    fig = phase_diagram(df, "G", "viscosity_ratio", color="regime", facet="a_over_b")
    _common.save(fig, args.out, "regime.png")
    fig = phase_diagram(settled_mu(df), "G", "viscosity_ratio", color="mu_int_mean",
                        facet="a_over_b")
    fig.text(0.01, 0.97, f"colours saturate at |mu'| = {MU_CLIP:g}; grey: stretching or "
             "undetermined at t_end", fontsize=8, color="0.3", va="top")
    _common.save(fig, args.out, "mu_int.png")
    counts = df.groupby(["a_over_b", "regime"], observed=True).size().unstack(fill_value=0)
    n_checked, worst = roscoe_check(df, every=1 if args.quick else 4)
    _common.summary(args.out, [
        f"# {NAME}", "", f"{len(df):,} cases, {seconds:.0f} s (this run; resumed parts are not "
        "re-run)", "", _common.markdown_table(counts), "",
        f"- sphere, steady cells: window mean mu' against Roscoe with solid viscosity on "
        f"{n_checked} cells: largest difference {worst:.1e}",
        swinging_line(df),
        *jeffery_check(df),
    ])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
