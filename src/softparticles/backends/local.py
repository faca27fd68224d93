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
from pathlib import Path

from ..study import evaluate as evaluation
from ..study import plan, sampling, sink
from ..study.evaluate import validate_threads
from ..study.progress import Progress, compile_notice, format_duration
from ..study.refine import Refinement
from ..study.spec import to_toml

#: Studies larger than this print their size and an estimated run time first.
LARGE_STUDY = 1_000_000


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
        Report progress on stderr after each chunk: a bar in a terminal or notebook, a plain
        line every 10 s otherwise (:class:`softparticles.study.progress.Progress`).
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
    with Progress(lay.n_cases, lay.n_cases - todo_cases, spec["study"]["name"],
                  progress) as report:
        _run_chunks(spec, sink.run_order(todo, lay.n_chunks),
                    lambda chunk: sampling.chunk_cases(spec, chunk),
                    lambda chunk, results: sink.write_chunk(out, spec, chunk, results),
                    evaluate, threads, report)


def _run_levels(spec: dict, out: Path, evaluate, threads, progress: bool) -> None:
    """The levels of a refine study in order, each level's missing chunks, then the next level.

    Each level's node set comes from the results of the levels before it as read back from
    disk, so finished levels are replayed from their parts, never re-run.
    """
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

    with Progress(lay.n_cases, lay.n_cases - todo_cases, f"{spec['study']['name']} L{level}",
                  progress) as report:
        _run_chunks(spec, sink.run_order(todo, lay.n_chunks),
                    lambda chunk: plan.lattice.cases(chunk_ids(chunk)), write, evaluate,
                    threads, report)


def _run_chunks(spec: dict, order, cases_of, write, evaluate, threads, report) -> None:
    """Evaluate and write each chunk of ``order``: ``write(chunk, evaluate(cases_of(chunk)))``.

    Before the first chunk, says what it will compile (the batch kernel only).
    """
    for i, chunk in enumerate(order):
        cases = cases_of(chunk)
        if i == 0 and evaluation.runs_kernels(evaluate):
            notice = compile_notice(spec, cases)
            if notice:
                report.note(notice)
        write(chunk, evaluation.call_evaluate(evaluate, spec, cases, threads))
        report.update(len(cases))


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
    estimate = plan.calibrate(spec, evaluate, threads, announce=True)
    print(f"{spec['study']['name']}: {lay.n_cases:,} cases in {lay.n_chunks:,} chunks of "
          f"{lay.chunk_size}, {todo_cases:,} still to run; estimated run time "
          f"{format_duration(estimate.seconds_per_case * todo_cases)} on "
          f"{estimate.threads} thread(s), from a calibration run of {estimate.cases} cases "
          "spread over the study (a rough guide: the cost per case depends on the regime)",
          file=sys.stderr)
