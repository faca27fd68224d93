"""Local backend: the remaining chunks of a study, one after another, in this process.

Parallelism is inside a chunk (the batch kernel's ``prange`` over its cases), so ``threads``
only sets ``numba.set_num_threads`` for the run. Each chunk's part file is written atomically
as soon as the chunk is done; Ctrl-C discards only the chunk in progress.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

import numpy as np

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
        :func:`softparticles.engine.evaluate_chunk` (looked up at call time) by default.

    Returns
    -------
    pathlib.Path
        The absolute output directory.
    """
    out = Path(out).absolute()
    threads = validate_threads(threads)
    if evaluate is None:
        from .. import engine  # the kernels compile on the first call only

        evaluate = engine.evaluate_chunk
    sink.prepare(out, spec, to_toml(spec) if spec_text is None else spec_text, overwrite)
    lay = sampling.layout(spec)
    todo = sink.remaining_chunks(out, spec)
    todo_cases = sum(stop - start for start, stop in map(lay.bounds, todo))

    from tqdm import tqdm

    try:
        with _numba_threads(threads):
            if lay.n_cases > LARGE_STUDY and todo:
                _announce(spec, lay, todo_cases, evaluate, threads)
            with tqdm(total=lay.n_cases, initial=lay.n_cases - todo_cases, unit=" cases",
                      desc=spec["study"]["name"], disable=not progress,
                      dynamic_ncols=True) as bar:
                for chunk in todo:
                    cases = sampling.chunk_cases(spec, chunk)
                    results = _evaluate(evaluate, spec, cases, threads)
                    sink.write_chunk(out, spec, chunk, results)
                    bar.update(len(cases))
    except KeyboardInterrupt:
        print(f"\ninterrupted: {len(sink.part_files(out))} of {lay.n_chunks} chunks are safely "
              f"in {out}; the chunk in progress was discarded. Run the same command again to "
              "resume.", file=sys.stderr)
        raise
    return out


def _evaluate(evaluate, spec: dict, cases, threads):
    return evaluate(cases, spec["study"]["dim"], dict(spec["integration"]),
                    dict(spec["classification"]), threads)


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
    _evaluate(evaluate, spec, sample.iloc[:1], threads)  # compiles or loads the cache: untimed
    start = time.perf_counter()
    _evaluate(evaluate, spec, sample, threads)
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
