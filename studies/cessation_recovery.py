"""Recovery after cessation of shear: D(t) for a few G, and the recovery time against G.

An initially spherical (3-D) or circular (2-D) particle is sheared until ``t_off = 40``
(long enough to reach the steady tank-treading state at every G shown), then the flow stops
(the cessation protocol). Figures:

* ``recovery_D.png``: the deformation D(t - t_off) of a 3-D particle for G = 0.1, 0.3, 1, 3
  (``simulate``), on a log scale, with the linear relaxation ``D(t_off) exp(-(t - t_off) /
  lambda)``, ``lambda = 3 G / 2`` (docs/linear-viscoelasticity.md);
* ``recovery_time.png``: the recovery time (D falls to 1/e of its value at t_off) against G
  in 2-D and 3-D (a study of 40 G log-spaced in [1e-2, 10] per dimension; ``--quick``: 8),
  with the linear limits ``3 G / 2`` and ``G``.

What it shows: at small G the recovery is the linear relaxation; a strongly deformed particle
(large G) recovers more slowly than the linear time, its stress relaxing faster than its
shape near the end, and in 3-D the recovery from the large deformations at G > 1 takes
several linear times.

Run: ``python studies/cessation_recovery.py [--quick] [--out DIR] [--threads N]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # sibling module of the study scripts

NAME = "cessation_recovery"
T_OFF = 40.0
G_CURVES = (0.1, 0.3, 1.0, 3.0)
RELAXATION_OVER_G = {2: 1.0, 3: 1.5}


def spec(dim: int, quick: bool) -> dict:
    """The study of one dimension: 40 G values (8 with quick)."""
    return {
        "study": {"name": f"{NAME}_{dim}d", "dim": dim},
        "parameters": {
            "G": {"log": [1e-2, 10.0], "n": 8 if quick else 40},
            "protocol": "cessation",
            "t_off": T_OFF,
        },
        # G = 10 in 3-D comes within rest_tol of its rest shape about 415 after t_off.
        "integration": {"t_end": T_OFF + 600.0, "rtol": 1e-8, "atol": 1e-11},
        "classification": {"rest_tol": 1e-6},
    }


def curves(quick: bool):
    """D(t) after cessation of a 3-D particle for each G of :data:`G_CURVES`."""
    from softparticles import simulate

    out = {}
    for G in G_CURVES[:2] if quick else G_CURVES:
        lam = RELAXATION_OVER_G[3] * G
        t = T_OFF + np.linspace(0.0, 8.0 * lam, 200)
        df = simulate(G, protocol="cessation", t_off=T_OFF, t_end=t[-1],
                      t_eval=np.concatenate([[0.0], t]), rtol=1e-10, atol=1e-13)
        out[G] = df.iloc[1:]
    return out


def main(argv=None) -> int:
    """Run the studies and draw the figures."""
    import matplotlib.pyplot as plt

    args = _common.parse_args(NAME, __doc__.splitlines()[0], argv)
    args.out.mkdir(parents=True, exist_ok=True)
    results, seconds = {}, {}
    for dim in (2, 3):
        results[dim], seconds[dim] = _common.run(spec(dim, args.quick), args.out / f"{dim}d",
                                                 args)

    fig, ax = plt.subplots(figsize=(6, 4.2), layout="constrained")
    for (G, df), colour in zip(curves(args.quick).items(), plt.cm.viridis(np.linspace(0, 0.85, 4)),
                               strict=False):
        s = df.t.to_numpy() - T_OFF
        d = np.abs(df.D.to_numpy())
        lam = RELAXATION_OVER_G[3] * G
        ax.semilogy(s / lam, d, color=colour, label=f"G = {G:g}")
        ax.semilogy(s / lam, d[0] * np.exp(-s / lam), color=colour, ls=":", lw=1)
    ax.set_xlabel(r"$(t - t_\mathrm{off}) / \lambda$,  $\lambda = 3G/2$")
    ax.set_ylabel("D")
    ax.set_ylim(bottom=1e-6)
    ax.set_title("3-D sphere after cessation of shear (dotted: linear relaxation)")
    ax.legend()
    _common.save(fig, args.out, "recovery_D.png")

    fig, ax = plt.subplots(figsize=(6, 4.2), layout="constrained")
    for dim, marker in ((2, "s"), (3, "o")):
        df = results[dim].sort_values("G")
        ax.loglog(df.G, df.recovery_time, marker, ms=4, label=f"{dim}-D")
        ax.loglog(df.G, RELAXATION_OVER_G[dim] * df.G, "k:" if dim == 3 else "k--", lw=1,
                  label=f"linear: {'3G/2' if dim == 3 else 'G'}")
    ax.set_xlabel("G")
    ax.set_ylabel(r"recovery time (D to $1/e$ of D($t_\mathrm{off}$))")
    ax.legend()
    _common.save(fig, args.out, "recovery_time.png")

    lines = [f"# {NAME}", ""]
    for dim in (2, 3):
        df = results[dim]
        lines.append(f"{dim}-D: {len(df)} cases, {seconds[dim]:.0f} s (this run; resumed parts "
                     f"are not re-run); regimes: "
                     + ", ".join(f"{k} {v}" for k, v in df.regime.value_counts().items() if v))
    _common.summary(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
