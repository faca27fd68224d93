"""Checking a study directory: every part file whole, its schema, and the case ids.

:func:`verify` reads every part file of a study (the whole file: its SHA-256 against the
manifest's record, every data page against its CRC, the schema and the case ids) and names
each file that fails, without changing anything. ``softparticles run`` repairs what it finds
(it recomputes damaged parts); ``verify`` only reports, for a dataset that is copied, archived
or about to be analysed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from . import sink
from .refine import Refinement
from .sampling import Layout, layout_of
from .schema import SCHEMA_VERSION, is_refine
from .spec import spec_from_json


@dataclass(frozen=True)
class Problem:
    """One thing wrong in a study directory."""

    #: The file concerned, relative to the directory (``"."`` for the directory as a whole).
    file: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}: {self.message}"


@dataclass(frozen=True)
class Verification:
    """The result of :func:`verify`.

    A study is :attr:`ok` when nothing is damaged or out of place (it may still be
    unfinished), and :attr:`complete` when moreover every planned case is on disk.
    """

    path: Path
    #: Damaged, misplaced or foreign files, each named (empty when :attr:`ok`).
    problems: tuple[Problem, ...]
    #: Cases of the study (for a refine study: of the levels planned so far).
    n_cases: int
    #: Cases in part files that passed every check.
    cases_verified: int
    #: Part files present, and those that passed every check.
    parts: int
    parts_verified: int
    #: Chunks (for a refine study: of the planned levels) without a part file yet.
    missing_chunks: int
    #: For a refine study: whether the refinement finished (the manifest says so).
    refinement_finished: bool = True
    #: Remarks that are not problems (temporary files of a crash, a run in progress, parts
    #: written before checksums were recorded).
    notes: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        """Nothing damaged, misplaced or foreign (the study may be unfinished)."""
        return not self.problems

    @property
    def complete(self) -> bool:
        """:attr:`ok`, and every planned case (every level of a refinement) is on disk."""
        return (self.ok and self.missing_chunks == 0 and self.cases_verified == self.n_cases
                and self.refinement_finished)

    def summary(self) -> str:
        """A few lines for a terminal: the verdict, then every problem and note."""
        state = ("complete" if self.complete else
                 "intact but incomplete" if self.ok else f"{len(self.problems)} problem(s)")
        lines = [f"{self.path}: {state}: {self.cases_verified:,} of {self.n_cases:,} cases "
                 f"verified in {self.parts_verified} of {self.parts} part file(s), "
                 f"{self.missing_chunks} chunk(s) missing"]
        lines += [f"  {problem}" for problem in self.problems]
        lines += [f"  note: {note}" for note in self.notes]
        return "\n".join(lines)


def verify(path) -> Verification:
    """Check every file of a study directory and say what is damaged, missing or foreign.

    Parameters
    ----------
    path : str or os.PathLike
        A study's output directory.

    Returns
    -------
    Verification
        ``problems`` names every bad file: unreadable or damaged parts (checksum, page CRC,
        schema, footer), parts holding the wrong or repeated case ids, part files beyond the
        study's chunks, and files that would break ``pandas.read_parquet(DIR)``. A missing
        or unreadable manifest is a problem too (the parts are then checked against
        ``_spec.toml``; running the study rebuilds the manifest).

    Raises
    ------
    ValueError
        ``path`` is not a study directory (no manifest and no valid ``_spec.toml``).
    """
    path = Path(path)
    if not path.is_dir():
        raise ValueError(f"{path}: not a directory")
    problems, notes = [], []
    try:
        content = sink.read_manifest(path)
    except sink.ManifestError as exc:
        spec = sink.spec_copy(path)
        if spec is None:
            raise
        problems.append(Problem(sink.MANIFEST_NAME, f"{exc.reason}; running the study again "
                                f"rebuilds it from {sink.SPEC_COPY_NAME}"))
        content = sink.manifest(spec, parts=sink.journal_records(path))
    spec = spec_from_json(json.dumps(content["spec"]))
    _other_files(path, problems, notes)
    if is_refine(spec):
        result = _verify_levels(path, spec, content, problems, notes)
    else:
        result = _verify_chunks(path, spec, content, problems, notes)
    return Verification(path=path, problems=tuple(problems), notes=tuple(notes), **result)


def _other_files(path: Path, problems: list, notes: list) -> None:
    """Files that are not part files: foreign ones, crash leftovers, a run in progress."""
    temporary = [entry.name for pattern in sink.TEMP_GLOBS for entry in path.glob(pattern)]
    if temporary:
        notes.append(f"{len(temporary)} temporary file(s) of an interrupted write (removed by "
                     f"the next run): {', '.join(sorted(temporary)[:3])}")
    if (path / sink.LOCK_NAME).exists():
        notes.append(f"{sink.LOCK_NAME} is present: a run may be writing the study right now")
    for entry in sorted(path.iterdir()):
        if entry.name.startswith(("_", ".")):
            continue
        if not (sink.PART_NAME_PATTERN.fullmatch(entry.name)
                or sink.LEVEL_PART_NAME_PATTERN.fullmatch(entry.name)):
            problems.append(Problem(entry.name, "not a part file of the study: "
                                    "pandas.read_parquet(DIR) would try to read it; move it, "
                                    "or start its name with '_'"))


def _check_part(path: Path, spec: dict, records: dict, revision,
                version: int = SCHEMA_VERSION) -> tuple[str | None, object]:
    """``(problem, case ids)`` of a part read whole: checksum, page CRCs, schema, revision.

    ``version`` is the dataset's schema version (the manifest's).
    """
    record = records.get(path.name)
    if record is not None and not sink.matches_record(path, record):
        return "its bytes differ from the checksum recorded when it was written", None
    footer = sink.part_footer(path, spec, version)
    if footer is None:
        return ("not a readable Parquet file (no valid footer)" if sink.parquet_metadata(path)
                is None else "belongs to another study or schema"), None
    part_revision = footer[1].get(f"{sink.META_PREFIX}engine_revision")
    if part_revision is not None and part_revision != str(revision):
        return (f"written by engine revision {part_revision}, the manifest's is "
                f"{revision}"), None
    try:  # every column: each data page's CRC is checked as it is read
        ids = sink.read_part(path, spec, version=version).column("case_id").to_numpy()
    except (OSError, pa.ArrowException) as exc:
        return f"its data cannot be read ({exc})", None
    return None, ids


def _verify_chunks(path: Path, spec: dict, content: dict, problems: list, notes: list) -> dict:
    lay = Layout(content["n_cases"], content["chunk_size"], content["n_chunks"])
    records, revision = content.get("parts", {}), content.get("engine_revision")
    parts = sink.part_files(path)
    verified, cases, unrecorded = 0, 0, 0
    for chunk, part in parts.items():
        if chunk >= lay.n_chunks:
            problems.append(Problem(part.name, f"chunk {chunk} is beyond the study's "
                                    f"{lay.n_chunks} chunks"))
            continue
        problem, ids = _check_part(part, spec, records, revision,
                                   content.get("schema_version", SCHEMA_VERSION))
        start, stop = lay.bounds(chunk)
        if problem is None and not np.array_equal(ids, np.arange(start, stop)):
            problem = (f"holds {len(ids)} rows with other case ids than chunk {chunk}'s "
                       f"{start}..{stop - 1}")
        if problem is not None:
            problems.append(Problem(part.name, problem))
            continue
        verified += 1
        cases += stop - start
        unrecorded += part.name not in records
    if unrecorded:
        notes.append(f"{unrecorded} part file(s) have no recorded checksum (written before "
                     "checksums were kept, or the manifest was rebuilt); they were read whole")
    present = sum(1 for chunk in parts if chunk < lay.n_chunks)
    return {"n_cases": lay.n_cases, "cases_verified": cases, "parts": len(parts),
            "parts_verified": verified, "missing_chunks": lay.n_chunks - present}


def _verify_levels(path: Path, spec: dict, content: dict, problems: list, notes: list) -> dict:
    """A refine study: each part, then each planned level's case ids against the plan."""
    records, revision = content.get("parts", {}), content.get("engine_revision")
    progress = content.get("refine", {"levels": [], "complete": False})
    parts = sink.level_part_files(path)
    ids_by_level, verified, cases = {}, 0, 0
    for (level, _), part in parts.items():
        problem, ids = _check_part(part, spec, records, revision,
                                   content.get("schema_version", SCHEMA_VERSION))
        if problem is None and len(ids) and not np.all(np.diff(ids) > 0):
            problem = "its case ids are not strictly increasing"
        if problem is not None:
            problems.append(Problem(part.name, problem))
            continue
        ids_by_level.setdefault(level, []).append((part.name, ids))
        verified += 1
        cases += len(ids)
    missing = 0
    if not problems:
        missing = _replay(path, spec, progress["levels"], ids_by_level, problems)
    return {"n_cases": content["n_cases"], "cases_verified": cases, "parts": len(parts),
            "parts_verified": verified, "missing_chunks": missing,
            "refinement_finished": bool(progress.get("complete"))}


def _replay(path: Path, spec: dict, levels: list, ids_by_level: dict, problems: list) -> int:
    """Plan the levels again from the results on disk; count the chunks still missing."""
    plan, missing = Refinement(spec), 0
    for planned in levels:
        level = planned["level"]
        expected = plan.case_ids()
        lay = layout_of(spec, expected.size)
        found = ids_by_level.get(level, [])
        on_disk = np.concatenate([ids for _, ids in found]) if found else np.empty(0, np.int64)
        values, counts = np.unique(on_disk, return_counts=True)
        for name, ids in found:
            repeated = np.intersect1d(ids, values[counts > 1])
            unplanned = np.setdiff1d(ids, expected)
            if repeated.size:
                problems.append(Problem(name, f"{repeated.size} case id(s) also in another "
                                        f"part of level {level}, e.g. {repeated[0]}"))
            if unplanned.size:
                problems.append(Problem(name, f"{unplanned.size} case id(s) not planned at "
                                        f"level {level}, e.g. {unplanned[0]}"))
        if problems:
            return missing
        done = np.isin(expected, values)
        missing += sum(1 for chunk in range(lay.n_chunks)
                       if not done[slice(*lay.bounds(chunk))].all())
        if not done.all() or plan.finished:
            break
        plan.advance(sink.read_level(path, spec, level, ["case_id", plan.criterion]))
    return missing
