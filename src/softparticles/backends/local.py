"""Local backend: the remaining chunks of a study, one after another, in this process.

Parallelism is inside a chunk (the batch kernel's ``prange`` over its cases), so ``threads``
only sets ``numba.set_num_threads`` for the run. Each chunk's part file is written atomically
as soon as the chunk is done; Ctrl-C discards only the chunk in progress.

A ``refine`` study runs level after level (:class:`softparticles.study.refine.Refinement`):
each level's cases in chunks like a grid's, then its results are read back from disk to plan
the next level, so a resumed run replays the finished levels from their part files.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

import numpy as np

from ..study import evaluate as evaluation
from ..study import sampling, sink
from ..study.spec import to_toml

#: Studies larger than this print their size and an estimated run time first.
LARGE_STUDY = 1_000_000
#: Calibration run of a large study: this many cases per thread, after one warm-up case.
CALIBRATION_CASES_PER_THREAD = 4


def validate_threads(threads) -> int | None:
    """``None``, or an integer from 1 to ``numba.config.NUMBA_NUM_THREADS``."""
    if threads is None:
        return None
    import numba

    limit = numba.config.NUMBA_NUM_THREADS
    if (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
            or not 1 <= threads <= limit):
        raise ValueError(f"threads: must be an integer from 1 to {limit} "
                         f"(numba.config.NUMBA_NUM_THREADS), got {threads!r}")
    return int(threads)


def run_local(spec: dict, out, *, spec_text: str | None = None, threads: int | None = None,
              overwrite: bool = False, progress: bool = True, evaluate=None) -> Path:
    """Run the chunks of a validated spec that are not on disk yet.

    Parameters
    ----------
    spec : dict
        Validated spec (:func:`softparticles.study.spec.read_spec`).
    out : str or os.PathLike
        Output directory.
    spec_text : str, optional
        Text stored as ``_spec.toml`` (the study file); a TOML rendering of ``spec`` if None.
    threads : int, optional
        numba thread count for the run (restored afterwards); passed on to ``evaluate``.
    overwrite : bool
        Replace a study already in ``out``.
    progress : bool
        Show a tqdm progress bar, updated after each chunk.
    evaluate : callable, optional
        ``evaluate(cases, dim, integration, classification, threads) -> DataFrame``;
        :func:`softparticles.study.evaluate.evaluate_chunk` (looked up at call time) by default.

    Returns
    -------
    pathlib.Path
        The absolute output directory.
    """
    out = Path(out).absolute()
    threads = validate_threads(threads)
    if evaluate is None:
        evaluate = evaluation.evaluate_chunk  # looked up now: tests may replace it
    sink.check_target(out, spec, overwrite)  # a wrong directory is refused before locking it
    with sink.writer_lock(out):
        _prepare_and_run(spec, out, spec_text, threads, overwrite, progress, evaluate)
    return out


def _prepare_and_run(spec, out, spec_text, threads, overwrite, progress, evaluate) -> None:
    prepared = sink.prepare(out, spec, to_toml(spec) if spec_text is None else spec_text,
                            overwrite)
    for line in prepared.messages(out):
        print(line, file=sys.stderr)
    refine = spec["sampling"]["method"] == "refine"
    try:
        with _numba_threads(threads):
            if refine:
                _run_levels(spec, out, evaluate, threads, progress)
            else:
                _run_grid(spec, out, evaluate, threads, progress)
    except KeyboardInterrupt:
        sink.finish(out, spec)
        if refine:
            saved = sink.level_part_files(out)
            levels = sorted({level for level, _ in saved})
            done = (f"{len(saved)} part files of level(s) {', '.join(map(str, levels))}"
                    if saved else "no chunks")
        else:
            done = f"{len(sink.part_files(out))} of {sampling.layout(spec).n_chunks} chunks"
        print(f"\ninterrupted: {done} are safely in {out}; the chunk in progress was "
              "discarded. Run the same command again to resume.", file=sys.stderr)
        raise
    sink.finish(out, spec)


def _run_grid(spec: dict, out: Path, evaluate, threads, progress: bool) -> None:
    """The chunks of a grid, random or Sobol' study that are not on disk yet."""
    lay = sampling.layout(spec)
    todo = sink.remaining_chunks(out, spec)
    todo_cases = todo.n_cases(lay)
    if lay.n_cases > LARGE_STUDY and todo:
        _announce(spec, lay, todo_cases, evaluate, threads)
    with _progress_bar(lay.n_cases, lay.n_cases - todo_cases, spec["study"]["name"],
                       progress) as bar:
        _run_chunks(spec, todo, lambda chunk: sampling.chunk_cases(spec, chunk),
                    lambda chunk, results: sink.write_chunk(out, spec, chunk, results),
                    evaluate, threads, bar)


def _run_levels(spec: dict, out: Path, evaluate, threads, progress: bool) -> None:
    """The levels of a refine study in order, each level's missing chunks, then the next level.

    Each level's node set comes from the results of the levels before it as read back from
    disk, so finished levels are replayed from their parts, never re-run.
    """
    from ..study.refine import Refinement

    plan = Refinement(spec)
    levels = []
    while not plan.finished:
        lay = sampling.layout_of(spec, plan.case_ids().size)
        levels.append({"level": plan.level, **lay._asdict()})
        sink.record_levels(out, spec, levels)
        _run_level(spec, out, plan, lay, evaluate, threads, progress)
        plan.advance(sink.read_level(out, spec, plan.level, ["case_id", plan.criterion]))
    sink.record_levels(out, spec, levels, complete=True)


def _run_level(spec: dict, out: Path, plan, lay: sampling.Layout, evaluate, threads,
               progress: bool) -> None:
    """The chunks of the current level of ``plan`` that are not on disk yet."""
    level, case_ids = plan.level, plan.case_ids()
    todo = sink.remaining_level_chunks(out, spec, level, case_ids, lay)
    todo_cases = todo.n_cases(lay)

    def chunk_ids(chunk):
        return case_ids[slice(*lay.bounds(chunk))]

    def write(chunk, results):
        sink.write_level_chunk(out, spec, level, chunk, results, chunk_ids(chunk))

    with _progress_bar(lay.n_cases, lay.n_cases - todo_cases,
                       f"{spec['study']['name']} L{level}", progress) as bar:
        _run_chunks(spec, todo, lambda chunk: plan.lattice.cases(chunk_ids(chunk)), write,
                    evaluate, threads, bar)


def _run_chunks(spec: dict, todo, cases_of, write, evaluate, threads, bar) -> None:
    """Evaluate and write each chunk of ``todo``: ``write(chunk, evaluate(cases_of(chunk)))``."""
    for chunk in todo:
        cases = cases_of(chunk)
        write(chunk, evaluation.call_evaluate(evaluate, spec, cases, threads))
        bar.update(len(cases))


def _progress_bar(total: int, initial: int, desc: str, progress: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit=" cases", desc=desc, disable=not progress,
                dynamic_ncols=True)


@contextlib.contextmanager
def _numba_threads(threads: int | None):
    """Use ``threads`` numba threads inside the block, then restore the previous count."""
    if threads is None:
        yield
        return
    import numba

    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def _announce(spec: dict, lay: sampling.Layout, todo_cases: int, evaluate, threads) -> None:
    """Print the size of a large study and a run time estimated from a timed calibration run."""
    import numba

    n_threads = threads or numba.get_num_threads()
    sample = sampling.spread_cases(spec, CALIBRATION_CASES_PER_THREAD * n_threads)
    # Untimed: compiles the kernels or loads them from the cache.
    evaluation.call_evaluate(evaluate, spec, sample.iloc[:1], threads)
    start = time.perf_counter()
    evaluation.call_evaluate(evaluate, spec, sample, threads)
    per_case = (time.perf_counter() - start) / len(sample)
    print(f"{spec['study']['name']}: {lay.n_cases:,} cases in {lay.n_chunks:,} chunks of "
          f"{lay.chunk_size}, {todo_cases:,} still to run; estimated run time "
          f"{format_duration(per_case * todo_cases)} on {n_threads} thread(s), from a "
          f"calibration run of {len(sample)} cases spread over the study (a rough guide: the "
          "cost per case depends on the regime)", file=sys.stderr)


def format_duration(seconds: float) -> str:
    """``'42 s'``, ``'12 min'``, ``'3.2 h'`` or ``'4.5 days'``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    if seconds < 48 * 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"
