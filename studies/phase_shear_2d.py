"""Phase diagram of an elastic elliptic cylinder (2-D) in simple shear.

Initial b/a in (0.05, 1] x G log-spaced in [1e-3, 10], initial long-axis angle 0 and 45 degrees
(200 x 200 x 2 = 80,000 cases; ``--quick``: 12 x 10 x 2). Maps: regime, period (full tumbling
turn, or trembling period), window-averaged intrinsic viscosity mu' (for G <= 1.5, where its
variation across regimes shows on one colour scale) and first normal stress difference N1.

What it shows: at small G the particle is nearly rigid and tumbles (Jeffery orbits; period
2 pi (r + 1/r) for axis ratio r); softer particles (larger G) keep a bounded orientation and
tremble, the boundary moving to larger G for more elongated initial shapes; initially round
particles reach the steady tank-treading state of (5.1). It agrees with what the notes record
for b/a = 0.5 (tumbling up to G = 0.3, trembling at 0.5 and 1) and b/a = 0.25 (still tumbling at
G = 1), and with Sanagavarapu, Subramanian & Nott (JFM 2022), who describe initially spheroidal
elastic particles as tumbling or trembling depending on G and the initial aspect ratio.

Run: ``python studies/phase_shear_2d.py [--quick] [--out DIR] [--threads N]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # sibling module of the study scripts

NAME = "phase_shear_2d"


def spec(quick: bool) -> dict:
    """The study: 200 x 200 x 2 cases (12 x 10 x 2 with quick)."""
    n_g, n_b = (12, 10) if quick else (200, 200)
    return {
        "study": {"name": NAME, "dim": 2},
        "parameters": {
            "G": {"log": [1e-3, 10.0], "n": n_g},
            "aspect_b": {"linear": [0.05, 1.0], "n": n_b},
            "theta0_deg": [0.0, 45.0],
            "flow": "shear",
        },
        # Long runs at small G and slender shapes: a full Jeffery turn of r = 20 takes 126.
        "integration": {"t_end": 60.0 if quick else 600.0, "rtol": 1e-6, "atol": 1e-9},
        "classification": {"transient": 20.0, "periods": 2 if quick else 3},
    }


def main(argv=None) -> int:
    """Run the study and draw its maps."""
    from softparticles.plots import phase_diagram

    args = _common.parse_args(NAME, __doc__.splitlines()[0], argv)
    args.out.mkdir(parents=True, exist_ok=True)
    df, seconds = _common.run(spec(args.quick), args.out, args)
    # mu' falls like 2(1 - G^2) at large G: its map is drawn for G <= 1.5, where the
    # structure across regimes is visible on one colour scale.
    maps = (("regime", "regime.png", df), ("period", "period.png", df),
            ("mu_int_mean", "mu_int.png", df[df["G"] <= 1.5]), ("N1_mean", "N1.png", df))
    for column, name, part in maps:
        fig = phase_diagram(part, "G", "aspect_b", color=column, facet="theta0_deg")
        _common.save(fig, args.out, name)
    counts = df.groupby(["theta0_deg", "regime"], observed=True).size().unstack(fill_value=0)
    _common.summary(args.out, [
        f"# {NAME}", "", f"{len(df):,} cases, {seconds:.0f} s (this run; resumed parts are not "
        "re-run)", "", _common.markdown_table(counts),
    ])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
