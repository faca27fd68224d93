"""Adaptive refinement against a full grid: the 2-D shear tumbling/trembling boundary.

An elastic elliptic cylinder in simple shear, started with its long axis along the flow,
tumbles at small G and small b/a and trembles otherwise. ``refine_shear_2d.toml`` resolves the
boundary in (G, b/a) -- G log-spaced in [0.01, 10], b/a in [0.1, 1] -- at the resolution of a
grid of 1024 x 1024 cells (1025**2 = 1,050,625 points): a 17 x 17 coarse grid refined to depth
6. This script runs it, then a full grid of 129 x 129 points (a resolution a full grid can
afford here), times both in the same process after one untimed warm-up case (which loads or
compiles the kernels), and compares the boundaries at the full grid's resolution: every edge
between neighbouring full-grid points of different regime must have the refined boundary
within one full-grid cell.

    python studies/refine_shear_2d.py            # about two minutes on 2 cores
    python studies/refine_shear_2d.py --quick    # smoke test: coarse 5 x 5, depth 2, t_end 60

Writes under ``studies/output/refine_shear_2d/`` (``quick/`` in it with ``--quick``): the
datasets ``refined/`` and ``full_grid/`` (recomputed on every run, so that the times are
honest), ``refine_shear_2d.png`` (both phase diagrams with their boundaries) and
``summary.md`` (case counts, times, boundary agreement). Exit status 1 if the boundaries
disagree.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np

import softparticles
from softparticles.study import evaluate as evaluation
from softparticles.study import load, read_spec, sampling
from softparticles.study.progress import format_duration
from softparticles.study.refine import (
    COORDINATE_COLUMNS,
    Lattice,
    boundary_midpoints,
    distance_to,
    grid_coordinates,
)
from softparticles.study.spec import tomllib

HERE = Path(__file__).resolve().parent
STUDY = HERE / "refine_shear_2d.toml"
OUTPUT = HERE / "output" / "refine_shear_2d"
AXES = ("G", "aspect_b")
#: Full grid points per axis: 1024 / 128 = 8 finest lattice spacings per full-grid cell.
FULL_POINTS = 129
#: --quick: a tiny refinement, compared with the full grid of its own finest resolution.
QUICK = {"coarse": 5, "max_depth": 2, "t_end": 60.0}


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke test: coarse 5 x 5, depth 2, t_end 60 (a few seconds)")
    parser.add_argument("--threads", type=int, default=None, help="numba threads")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"output directory (default {OUTPUT.relative_to(HERE.parent)}, "
                        "quick/ in it with --quick)")
    return parser.parse_args(argv)


def study_files(quick: bool) -> tuple[dict, dict, int]:
    """Raw specs of the refinement and of the full grid, and the full grid's points per axis."""
    refined = tomllib.loads(STUDY.read_text(encoding="utf-8"))
    refined.pop("plot")  # this script draws its own figure
    if quick:
        for name in AXES:
            refined["parameters"][name]["n"] = QUICK["coarse"]
        refined["sampling"]["max_depth"] = QUICK["max_depth"]
        refined["integration"]["t_end"] = QUICK["t_end"]
    lattice = Lattice(read_spec(refined)[0])
    points = lattice.shape[0] if quick else FULL_POINTS
    full = copy.deepcopy(refined)
    del full["sampling"]
    full["study"]["name"] = f"{refined['study']['name']}_full_grid"
    for name in AXES:
        full["parameters"][name]["n"] = points
    return refined, full, points


def warm_up(raw: dict) -> None:
    """Evaluate one case, untimed: loads the compiled kernels (or compiles them once)."""
    spec = read_spec(raw)[0]
    evaluation.evaluate_chunk(sampling.cases(spec, 0, 1), 2, spec["integration"],
                          spec["classification"])


def timed_run(raw: dict, out: Path, threads) -> tuple[float, object]:
    start = time.perf_counter()
    softparticles.run_study(raw, out=out, threads=threads, overwrite=True, progress=False)
    return time.perf_counter() - start, load(out)


def compare_boundaries(refined, full, points: int) -> dict:
    """Boundaries of both datasets in full-grid cells, and regimes at the shared nodes."""
    lattice = Lattice(refined.attrs["spec"])
    fine = refined[list(COORDINATE_COLUMNS[:2])].to_numpy()
    coarse = grid_coordinates(full, AXES)
    cell = (lattice.shape[0] - 1) // (points - 1)  # finest spacings per full-grid cell
    # Both boundaries in full-grid cell units of the (log-)transformed axes.
    refined_boundary = boundary_midpoints(fine, refined["regime"]) / cell
    full_boundary = boundary_midpoints(coarse, full["regime"])
    full_to_refined = distance_to(full_boundary, refined_boundary)
    refined_to_full = distance_to(refined_boundary, full_boundary)
    on_lattice = {tuple(node): regime for node, regime in zip(fine, refined["regime"],
                                                                 strict=True)}
    shared = [(on_lattice[node], regime) for node, regime in
              zip(map(tuple, coarse * cell), full["regime"], strict=True) if node in on_lattice]
    return {
        "full_edges": len(full_boundary), "refined_edges": len(refined_boundary),
        "full_within": int(np.sum(full_to_refined <= 1.0)),
        "full_worst": float(full_to_refined.max(initial=0.0)),
        "refined_within": int(np.sum(refined_to_full <= 1.0)),
        "refined_worst": float(refined_to_full.max(initial=0.0)),
        "shared": len(shared), "shared_same": sum(a == b for a, b in shared),
        "cell": cell,
    }


def draw(refined, full, titles: list[str], path: Path) -> None:
    from matplotlib.figure import Figure

    from softparticles.plots import phase_diagram

    fig = Figure(figsize=(14.5, 5.6), layout="constrained")
    for axis, df, title in zip(fig.subplots(1, 2), (refined, full), titles, strict=True):
        phase_diagram(df, *AXES, ax=axis, boundary=True)
        axis.set_title(title, fontsize="medium")
    fig.savefig(path, dpi=150)


def percent(part: int, whole: int) -> str:
    return f"{100.0 * part / whole:.1f} %" if whole else "-"


def summary_text(refined, full, times, points: int, check: dict, quick: bool) -> str:
    lattice = Lattice(refined.attrs["spec"])
    finest = lattice.shape[0]
    per_full_case = times["full"] / len(full)
    levels = refined["refine_level"].value_counts().sort_index()
    counts = refined["regime"].value_counts()
    lines = [
        "# Adaptive refinement vs full grid: 2-D shear, G x initial b/a"
        + (" (--quick)" if quick else ""),
        "",
        f"G log-spaced in [0.01, 10], b/a in [0.1, 1], theta0 = 0, t_end = "
        f"{refined.attrs['spec']['integration']['t_end']:g}. Times measured in this run, after "
        "an untimed warm-up case; they include writing the Parquet parts.",
        "",
        "| run | points per axis | cases | run time | per case |",
        "|---|---|---|---|---|",
        f"| refined: coarse {lattice.coarse_shape[0]} x {lattice.coarse_shape[1]}, depth "
        f"{lattice.max_depth} | {finest} (finest) | {len(refined):,} | {times['refined']:.1f} s "
        f"| {1e3 * times['refined'] / len(refined):.2f} ms |",
        f"| full grid | {points} | {len(full):,} | {times['full']:.1f} s | "
        f"{1e3 * per_full_case:.2f} ms |",
    ]
    if points != finest:
        lines.append(f"| full grid at the refined resolution (estimate from the full grid's "
                     f"time per case) | {finest} | {finest**2:,} | "
                     f"~{format_duration(per_full_case * finest**2)} | |")
    lines += [
        "",
        f"The refinement evaluated {percent(len(refined), finest**2)} of the cases of a full "
        f"grid of its resolution, and {len(refined) / len(full):.2f} times the cases of the "
        f"{points} x {points} grid.",
        "",
        f"Mean right-hand-side evaluations per case: refined {refined['n_rhs'].mean():,.0f}, "
        f"full grid {full['n_rhs'].mean():,.0f} (the cost per case depends on the regime mix: "
        "deep tumbling at small G is the most expensive; the machine may also be shared).",
        "",
        "Cases per level: " + ", ".join(f"L{level} {count:,}" for level, count in
                                        levels.items()) + ".",
        "Regimes (refined): " + ", ".join(f"{name} {count:,}" for name, count in counts.items()
                                          if count) + ".",
        "",
        f"## Boundary agreement at the full grid's resolution (1 cell = {check['cell']} finest "
        f"lattice spacing{'s' if check['cell'] > 1 else ''})",
        "",
        f"* full-grid edges across which the regime changes: {check['full_edges']:,}; with the "
        f"refined boundary within one cell: {check['full_within']:,} "
        f"({percent(check['full_within'], check['full_edges'])}); farthest: "
        f"{check['full_worst']:.2f} cells.",
        f"* refined boundary edges (finest lattice): {check['refined_edges']:,}; with the "
        f"full grid's boundary within one cell: {check['refined_within']:,} "
        f"({percent(check['refined_within'], check['refined_edges'])}); farthest: "
        f"{check['refined_worst']:.2f} cells.",
        f"* nodes evaluated by both runs: {check['shared']:,}, of the same regime: "
        f"{check['shared_same']:,}.",
        "",
        f"Result: {'the boundaries agree' if agree(check) else 'the boundaries DISAGREE'}.",
        "",
    ]
    return "\n".join(lines)


def agree(check: dict) -> bool:
    """Every full-grid boundary edge has the refined boundary within one full-grid cell."""
    return check["full_within"] == check["full_edges"]


def main(argv=None) -> int:
    args = parse_args(argv)
    out = args.out or (OUTPUT / "quick" if args.quick else OUTPUT)
    out.mkdir(parents=True, exist_ok=True)
    refined_raw, full_raw, points = study_files(args.quick)
    warm_up(full_raw)
    times = {}
    times["refined"], refined = timed_run(refined_raw, out / "refined", args.threads)
    times["full"], full = timed_run(full_raw, out / "full_grid", args.threads)
    check = compare_boundaries(refined, full, points)
    finest = Lattice(refined.attrs["spec"]).shape[0]
    draw(refined, full, [f"refined to {finest} x {finest} points: {len(refined):,} cases, "
                         f"{times['refined']:.1f} s",
                         f"full grid {points} x {points}: {len(full):,} cases, "
                         f"{times['full']:.1f} s"], out / "refine_shear_2d.png")
    text = summary_text(refined, full, times, points, check, args.quick)
    (out / "summary.md").write_text(text, encoding="utf-8")
    print(text)
    print(f"wrote {out / 'refine_shear_2d.png'} and {out / 'summary.md'}")
    return 0 if agree(check) else 1


if __name__ == "__main__":
    sys.exit(main())
