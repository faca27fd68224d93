"""Phase diagrams of elastic ellipsoids (3-D) in simple shear, in and out of the flow plane.

Three families of initial (stress-free) shapes, each over G (log-spaced in [1e-2, 10]), the
axis ratio r and the initial orientation of the long axis a (azimuth theta0 in the flow plane,
elevation phi0 towards the vorticity axis x3):

* prolate: b/a = c/a = r;
* oblate: b/a = 1, c/a = r (the short axis c starts along x3, tilted with the frame);
* triaxial: b/a = sqrt(r), c/a = r.

60 G x 16 r x 12 phi0 x 3 theta0 = 34,560 cases per family, 103,680 in all (``--quick``: a few
dozen). Maps: regime over (G, r) for the in-plane start (phi0 = 0) and a tilted one
(phi0 = 45 deg); and, at r = 0.3, regime and the *orbit* over (G, phi0). The orbit is read off
the final elevation phi of axis a (a heuristic, in ``orbit_class``): ``in-plane`` (|phi| < 10
deg: the long axis tumbles or trembles in the flow plane, the orbit drifted there), ``rolling``
(|phi| > 80 deg: the long axis along the vorticity, log-rolling), ``kayaking`` (in between:
tumbling on a tilted orbit). Jeffery orbits of rigid spheroids are neutrally stable; elasticity
makes them drift.

Compare: Sanagavarapu, Subramanian & Nott (JFM 2022) report, for elastic particles that start
spheroidal, tumbling at small G, trembling at larger G, and a state that stretches
indefinitely while aligning with the flow; the seed paper's authors (PRL 2012, JFM 2013)
describe the same tumbling-trembling transition.

Run: ``python studies/phase_shear_3d.py [--quick] [--out DIR] [--threads N]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # sibling module of the study scripts

NAME = "phase_shear_3d"
FAMILIES = ("prolate", "oblate", "triaxial")
REFERENCE_RATIO = 0.3


def ratios(quick: bool) -> np.ndarray:
    """Axis ratios r of the grid (always includes REFERENCE_RATIO)."""
    return np.array([0.3, 0.6]) if quick else np.round(np.linspace(0.1, 0.85, 16), 2)


def spec(family: str, quick: bool) -> dict:
    """The study of one shape family."""
    r = ratios(quick)
    aspect_b = {"prolate": r, "oblate": np.ones(1), "triaxial": np.sqrt(r)}[family]
    aspect_c = r
    params = {
        "G": {"log": [1e-2, 10.0], "n": 5 if quick else 60},
        "theta0_deg": [0.0] if quick else [0.0, 30.0, 60.0],
        "phi0_deg": [0.0, 45.0] if quick else [0.0, 8.0, 16.0, 24.0, 32.0, 40.0, 45.0, 52.0,
                                              60.0, 70.0, 80.0, 88.0],
        "flow": "shear",
    }
    if family == "oblate":
        params.update(aspect_b=1.0, aspect_c=[float(v) for v in aspect_c])
    else:
        # b/a and c/a vary together: one grid axis would make a b x c product, so the ratio is
        # the product's diagonal, run as separate small grids (see main()).
        params.update(aspect_b=float(aspect_b[0]), aspect_c=float(aspect_c[0]))
    return {
        "study": {"name": f"{NAME}_{family}", "dim": 3},
        "parameters": params,
        "integration": {"t_end": 60.0 if quick else 200.0, "rtol": 1e-6, "atol": 1e-9},
        "classification": {"transient": 20.0, "periods": 2},
    }


def orbit_class(df: pd.DataFrame) -> pd.Series:
    """Heuristic orbit of axis a from its final elevation (see the module docstring)."""
    phi = np.degrees(np.abs(df["phi_final"].to_numpy()))
    orbit = np.where(phi < 10.0, "in-plane", np.where(phi > 80.0, "rolling", "kayaking"))
    orbit = np.where(df["regime"].isin(["failed", "undetermined"]), "undetermined", orbit)
    return pd.Series(orbit, index=df.index, dtype="string")


def run_family(family: str, args) -> tuple[pd.DataFrame, float]:
    """All cases of one family (the diagonal families as one small study per ratio)."""
    base = spec(family, args.quick)
    if family == "oblate":
        df, seconds = _common.run(base, args.out / family, args)
        df["r"] = df["aspect_c"]
        return df, seconds
    frames, total = [], 0.0
    for r in ratios(args.quick):
        one = {**base, "study": {**base["study"], "name": f"{base['study']['name']}_r{r:g}"},
               "parameters": {**base["parameters"], "aspect_c": float(r),
                              "aspect_b": float(r if family == "prolate" else np.sqrt(r))}}
        df, seconds = _common.run(one, args.out / family / f"r{r:g}", args)
        df["r"] = r
        frames.append(df)
        total += seconds
    return pd.concat(frames, ignore_index=True), total


def main(argv=None) -> int:
    """Run the three families and draw their maps."""
    from matplotlib.figure import Figure

    from softparticles.plots import phase_diagram

    args = _common.parse_args(NAME, __doc__.splitlines()[0], argv)
    args.out.mkdir(parents=True, exist_ok=True)
    lines = [f"# {NAME}", ""]
    for family in FAMILIES:
        df, seconds = run_family(family, args)
        df["orbit"] = orbit_class(df)
        lines += [f"## {family}: {len(df):,} cases, {seconds:.0f} s", ""]
        start = df[df["theta0_deg"] == 0.0]
        fig = Figure(figsize=(14, 4.6), layout="constrained")
        axes = fig.subplots(1, 2, sharey=True)
        for ax, phi0 in zip(axes, (0.0, 45.0), strict=True):
            part = start[start["phi0_deg"] == phi0].drop(columns=["aspect_b", "aspect_c"])
            phase_diagram(part, "G", "r", ax=ax)
            ax.set_title(f"{family}: φ₀ = {phi0:g}°, θ₀ = 0°")
            ax.set_ylabel("r (initial axis ratio)")
        _common.save(fig, args.out, f"{family}_regime.png")
        ref = df[(np.isclose(df["r"], REFERENCE_RATIO)) & (df["theta0_deg"] == 0.0)]
        fig = Figure(figsize=(14, 4.6), layout="constrained")
        axes = fig.subplots(1, 2, sharey=True)
        for ax, column in zip(axes, ("regime", "orbit"), strict=True):
            phase_diagram(ref.drop(columns=["aspect_b", "aspect_c", "r"]), "G", "phi0_deg",
                          color=column, ax=ax)
            ax.set_title(f"{family}, r = {REFERENCE_RATIO}: {column}")
        _common.save(fig, args.out, f"{family}_out_of_plane.png")
        counts = df.groupby(["regime", "orbit"], observed=True).size().unstack(fill_value=0)
        lines += [_common.markdown_table(counts), ""]
    _common.summary(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
