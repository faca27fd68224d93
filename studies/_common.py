"""Shared plumbing of the scripts in studies/: arguments, running a study, saving figures.

Each script builds its study as a dict (the same content as a TOML study file), runs it with
:func:`softparticles.run_study` into ``studies/output/<name>/`` (rerunning resumes), and draws
its maps with :func:`softparticles.plots.phase_diagram`. ``--quick`` shrinks the study to a
smoke test for CI.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

OUTPUT_ROOT = Path(__file__).resolve().parent / "output"


def parse_args(name: str, description: str, argv=None) -> argparse.Namespace:
    """The scripts' options: --quick, --out DIR, --threads N, --no-progress, --overwrite."""
    parser = argparse.ArgumentParser(prog=f"{name}.py", description=description)
    parser.add_argument("--quick", action="store_true", help="tiny version, for smoke tests")
    parser.add_argument("--out", type=Path, default=OUTPUT_ROOT / name,
                        help="output directory (default studies/output/%(prog)s)")
    parser.add_argument("--threads", type=int, default=None, help="numba threads")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--overwrite", action="store_true",
                        help="recompute when the output holds another study or engine revision "
                             "(otherwise such a directory is refused and a matching one resumed)")
    return parser.parse_args(argv)


def run(spec: dict, out: Path, args: argparse.Namespace):
    """Run (or resume) ``spec`` into ``out / "data"``; return the loaded results and seconds."""
    import softparticles as sp

    start = time.perf_counter()
    data = sp.run_study(spec, out=out / "data", threads=args.threads,
                        progress=not args.no_progress, overwrite=args.overwrite)
    seconds = time.perf_counter() - start
    return sp.load(data), seconds


def save(fig, out: Path, name: str) -> Path:
    """Save a figure as ``out/name`` (PNG, 150 dpi) and return the path."""
    path = out / name
    fig.savefig(path, dpi=150)
    print(f"wrote {path}")
    return path


def summary(out: Path, lines: list[str]) -> None:
    """Write ``out/summary.md`` (and print it)."""
    text = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(text)
    print(text)


def markdown_table(frame) -> str:
    """A pandas DataFrame as a Markdown table (index included), without extra dependencies."""
    index_name = frame.index.name or ""
    header = [str(index_name), *map(str, frame.columns)]
    rows = [[str(i), *(f"{v:,}" if isinstance(v, int) else str(v) for v in row)]
            for i, row in zip(frame.index, frame.itertuples(index=False), strict=True)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
