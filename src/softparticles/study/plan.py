"""A run planned but not made: cases, chunks, estimated time and disk size (``--dry-run``).

:func:`dry_run` says what ``softparticles run`` would do with a study and an output directory
without writing anything: how many cases and chunks, how many are still to run (a directory
holding part of the study is resumed), and, from a short timed calibration run of cases
spread over the study (:func:`calibrate`, the one a large run prints before it starts), the
run time and the size of the dataset on disk.
"""

from __future__ import annotations

import io
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pyarrow.parquet as pq

from . import evaluate as evaluation
from . import sampling, sink
from .progress import compile_notice, format_duration
from .refine import Refinement
from .schema import is_refine
from .spec import read_spec, resolve_output

#: Calibration run: this many cases per thread, after one untimed warm-up case.
CALIBRATION_CASES_PER_THREAD = 4
#: Seconds, monotonic, for timing the calibration (tests replace it).
clock = time.perf_counter


class Calibration(NamedTuple):
    """What a timed run of a few cases spread over a study measured."""

    #: Cases timed, and the numba threads they ran on.
    cases: int
    threads: int
    #: Wall time per case on ``threads`` threads (the first call, which compiles, untimed).
    seconds_per_case: float
    #: Size of a part file: fixed (footer, schema, metadata) and per case (compressed rows).
    part_bytes: int
    bytes_per_case: float


def calibrate(spec: dict, evaluate=None, threads: int | None = None, *,
              announce: bool = False) -> Calibration:
    """Time a few cases spread over the study, and the size of their part file.

    Parameters
    ----------
    spec : dict
        Validated spec.
    evaluate : callable, optional
        :func:`softparticles.study.evaluate.evaluate_chunk` (looked up now) by default.
    threads : int, optional
        numba threads; numba's current setting by default.
    announce : bool
        Print on stderr what the first call compiles, if anything.
    """
    import numba

    evaluate = evaluation.evaluate_chunk if evaluate is None else evaluate
    n_threads = threads or numba.get_num_threads()
    sample = _spread_cases(spec, CALIBRATION_CASES_PER_THREAD * n_threads)
    if announce and evaluation.runs_kernels(evaluate):
        notice = compile_notice(spec, sample)
        if notice:
            print(f"{spec['study']['name']}: {notice}", file=sys.stderr, flush=True)
    evaluation.call_evaluate(evaluate, spec, sample.iloc[:1], threads)  # compiles: untimed
    start = clock()
    results = evaluation.call_evaluate(evaluate, spec, sample, threads)
    per_case = (clock() - start) / len(sample)
    one, many = (_part_size(spec, results.iloc[:k]) for k in (1, len(results)))
    per_row = (many - one) / (len(results) - 1) if len(results) > 1 else float(many)
    return Calibration(len(sample), n_threads, per_case, max(one - round(per_row), 0), per_row)


def _spread_cases(spec: dict, count: int):
    """About ``count`` cases spread over the study (a refine study: over its coarse grid)."""
    if not is_refine(spec):
        return sampling.spread_cases(spec, count)
    refinement = Refinement(spec)
    ids = refinement.case_ids()
    picked = np.unique(np.linspace(0, ids.size - 1, min(count, ids.size)).round().astype(int))
    return refinement.lattice.cases(ids[picked])


def _part_size(spec: dict, results) -> int:
    """Bytes of a part file holding ``results`` (written to memory as the sink writes it)."""
    frame = results.reset_index(drop=True)
    if is_refine(spec):
        frame = frame.assign(**Refinement(spec).lattice.lattice_columns(frame["case_id"]))
    table = sink.to_table(frame, sink.part_metadata(spec, 0), sink.columns_of(spec))
    buffer = io.BytesIO()
    pq.write_table(table, buffer, compression=sink.COMPRESSION, write_page_checksum=True)
    return buffer.tell()


@dataclass(frozen=True)
class RunPlan:
    """What :func:`dry_run` found: the run that ``softparticles run`` would make."""

    path: Path
    name: str
    dim: int
    method: str
    #: What the run would do with the directory (:func:`softparticles.study.sink.check_target`):
    #: "new", "resume", "rebuild" or "overwrite".
    mode: str
    #: Cases and chunks of the study; for a refine study, of its coarse grid (level 0).
    n_cases: int
    chunk_size: int
    n_chunks: int
    #: Of those, still without a part file on disk.
    cases_to_run: int
    chunks_to_run: int
    #: A refine study: the most cases all its levels can evaluate (every finest-lattice node).
    max_cases: int | None = None
    #: The timed calibration run (None when ``estimate=False``).
    calibration: Calibration | None = None

    @property
    def estimated_seconds(self) -> float | None:
        """Run time of the cases to run on the calibration's threads (a rough guide)."""
        if self.calibration is None:
            return None
        return self.calibration.seconds_per_case * self.cases_to_run

    @property
    def estimated_bytes(self) -> int | None:
        """Size of the whole dataset on disk (part files of all ``n_cases``)."""
        if self.calibration is None:
            return None
        return round(self.n_chunks * self.calibration.part_bytes
                     + self.n_cases * self.calibration.bytes_per_case)

    def summary(self) -> list[tuple[str, str]]:
        """``(field, text)`` lines for a terminal."""
        what = "coarse grid (level 0)" if self.max_cases is not None else "study"
        lines = [("study", f"{self.name} ({self.dim}-D, {self.method})"),
                 ("directory", f"{self.path} ({self.mode})"),
                 ("cases", f"{self.n_cases:,} in {self.n_chunks:,} chunks of "
                           f"{self.chunk_size} ({what}); {self.cases_to_run:,} cases in "
                           f"{self.chunks_to_run:,} chunks to run")]
        if self.max_cases is not None:
            lines.append(("refinement", f"at most {self.max_cases:,} cases over all levels"))
        if self.calibration is not None:
            c = self.calibration
            lines.append(("time", f"about {format_duration(self.estimated_seconds)} on "
                                  f"{c.threads} thread(s) ({c.seconds_per_case * 1e3:.3g} ms "
                                  f"per case over {c.cases} calibration cases; the cost per "
                                  "case depends on the regime)"))
            lines.append(("disk", f"about {_format_bytes(self.estimated_bytes)} "
                                  f"({c.bytes_per_case:.3g} bytes per case and "
                                  f"{_format_bytes(c.part_bytes)} per part file)"))
        lines.append(("written", "nothing (dry run)"))
        return lines


def _format_bytes(size: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if size < 1000 or unit == "TB":
            return f"{size:.3g} {unit}"
        size /= 1000
    return f"{size:.3g} TB"


def dry_run(spec, out=None, *, overwrite: bool = False, threads: int | None = None,
            evaluate=None, estimate: bool = True) -> RunPlan:
    """Plan a run of a study into ``out`` without writing anything.

    Parameters
    ----------
    spec : str, os.PathLike or dict
        A study file, its content as a dict, or a validated spec.
    out : str or os.PathLike, optional
        Output directory; ``study.output`` of the spec by default.
    overwrite : bool
        Plan the run with ``--overwrite`` (everything recomputed).
    threads : int, optional
        numba threads of the calibration run (numba's current setting by default).
    evaluate : callable, optional
        The chunk evaluation to calibrate (:func:`softparticles.study.evaluate.evaluate_chunk`
        by default; it compiles the kernels on first use, which is not timed).
    estimate : bool
        Time a few cases (:func:`calibrate`) to estimate the run time and the disk size;
        False: counts only (instant, nothing compiled).

    Returns
    -------
    RunPlan

    Raises
    ------
    ValueError
        As ``run`` would, before any work: an invalid spec (the message names the field),
        bad ``threads``, or an output directory holding another study.
    """
    spec = read_spec(spec)[0]
    path = resolve_output(spec, out)
    threads = evaluation.validate_threads(threads)
    mode = sink.check_target(path, spec, overwrite)  # reads only
    if is_refine(spec):
        refinement = Refinement(spec)
        ids = refinement.case_ids()
        lay = sampling.layout_of(spec, ids.size)
        done = [chunk for (level, chunk), part in sink.level_part_files(path).items()
                if mode != "overwrite" and level == 0 and chunk < lay.n_chunks
                and sink.level_part_is_valid(part, spec, 0, chunk,
                                             ids[slice(*lay.bounds(chunk))])]
        max_cases = refinement.lattice.size * refinement.lattice.n_slices
    else:
        lay = sampling.layout(spec)
        done = [] if mode in ("new", "overwrite") else [
            chunk for chunk, part in sink.part_files(path).items()
            if sink.part_is_valid(part, spec, chunk, lay)]
        max_cases = None
    todo = sink.ChunkSet.missing(lay.n_chunks, done)
    return RunPlan(path=path, name=spec["study"]["name"], dim=spec["study"]["dim"],
                   method=spec["sampling"]["method"], mode=mode, n_cases=lay.n_cases,
                   chunk_size=lay.chunk_size, n_chunks=lay.n_chunks,
                   cases_to_run=todo.n_cases(lay), chunks_to_run=len(todo),
                   max_cases=max_cases,
                   calibration=calibrate(spec, evaluate, threads) if estimate else None)
