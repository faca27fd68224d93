"""Regimes across flow types: the mixed flows L0 = [[0, 1, 0], [lam, 0, 0], [0, 0, 0]] x G.

lam = -1 is solid rotation, 0 simple shear, 1 planar extension (at rate 1 along the diagonals;
the extension rate of the flow is sqrt(lam) for lam > 0). Two initial shapes in 3-D: a sphere
and a prolate spheroid (b/a = c/a = 0.5, long axis along x1), 81 lam x 60 G (log-spaced in
[1e-2, 10]) each, 9,720 cases (``--quick``: 9 x 6 x 2).

Maps: regime over (lam, G) for both shapes, with the critical G of the bounded/unbounded
boundary marked: for every lam the smallest G whose case is ``stretching`` (G_c(lam)), the
particle then stretching without bound. In extension-dominated flows steady states stop
existing above G_c (the notes and the seed paper's section 7); G_c falls as the flow becomes
more extensional. In rotation-dominated flows (lam < 0) material lines do not stretch
indefinitely: particles reach a steady state or keep oscillating (trembling/tumbling for the
spheroid), and large-G spheres approach their state slowly ("undetermined" by t_end).

Run: ``python studies/phase_flow_type.py [--quick] [--out DIR] [--threads N]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # sibling module of the study scripts

NAME = "phase_flow_type"
SHAPES = {"sphere": (1.0, 1.0), "prolate": (0.5, 0.5)}


def spec(shape: str, quick: bool) -> dict:
    """The study for one initial shape."""
    aspect_b, aspect_c = SHAPES[shape]
    return {
        "study": {"name": f"{NAME}_{shape}", "dim": 3},
        "parameters": {
            "G": {"log": [1e-2, 10.0], "n": 6 if quick else 60},
            "aspect_b": aspect_b,
            "aspect_c": aspect_c,
            "flow": "mixed",
            "lam": {"linear": [-1.0, 1.0], "n": 9 if quick else 81},
        },
        "integration": {"t_end": 60.0 if quick else 150.0, "rtol": 1e-6, "atol": 1e-9},
        "classification": {"transient": 20.0, "periods": 2},
    }


def critical_g(df: pd.DataFrame) -> pd.DataFrame:
    """Smallest G classed ``stretching`` for each lam (NaN where none stretches)."""
    stretching = df[df["regime"] == "stretching"]
    crit = stretching.groupby("lam")["G"].min()
    return crit.reindex(np.sort(df["lam"].unique())).rename("G_c").reset_index()


def main(argv=None) -> int:
    """Run both shapes and draw the maps with the critical-G curve."""
    from matplotlib.figure import Figure

    from softparticles.plots import phase_diagram

    args = _common.parse_args(NAME, __doc__.splitlines()[0], argv)
    args.out.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(14, 5), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    lines = [f"# {NAME}", ""]
    for ax, shape in zip(axes, SHAPES, strict=True):
        df, seconds = _common.run(spec(shape, args.quick), args.out / shape, args)
        phase_diagram(df, "lam", "G", ax=ax)
        crit = critical_g(df)
        key = ax.get_legend()  # the regime colours, right of the panel
        (line,) = ax.plot(crit["lam"], crit["G_c"], "k.-", lw=1, ms=3,
                          label="G_c (first stretching)")
        handles = [*key.legend_handles, line] if key is not None else [line]
        labels = [*(t.get_text() for t in key.get_texts()), line.get_label()] if key else None
        ax.legend(handles=handles, labels=labels, title="regime", loc="upper left",
                  bbox_to_anchor=(1.02, 1.0), fontsize="small")
        ax.set_title(f"{shape} (b/a = {SHAPES[shape][0]}, c/a = {SHAPES[shape][1]})")
        crit.to_csv(args.out / f"critical_G_{shape}.csv", index=False)
        counts = df.groupby("regime", observed=True).size().to_frame("cases")
        lines += [f"## {shape}: {len(df):,} cases, {seconds:.0f} s", "",
                  _common.markdown_table(counts), "",
                  "G_c at lam = 0.25, 0.5, 1: " + ", ".join(
                      f"{row.G_c:.3g}" for row in crit[crit["lam"].round(6).isin(
                          [0.25, 0.5, 1.0])].itertuples()), ""]
    _common.save(fig, args.out, "regime.png")
    _common.summary(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
