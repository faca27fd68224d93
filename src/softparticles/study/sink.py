"""The Parquet dataset of a study: atomic part files, checksums, manifest, resuming, reading.

Directory layout::

    OUT/
      _manifest.json        spec hash, chunk layout, versions, the canonical spec and the
                            record (rows, bytes, SHA-256) of every part file
      _parts.jsonl          records of the parts written since the manifest was rewritten
      _spec.toml            the study file as given (a TOML rendering for a dict spec)
      part-000000.parquet   results of chunk 0: cases 0 .. chunk_size - 1
      part-000001.parquet   ...
      .part-000002.parquet.tmp-<pid>-<token>    a part being written

Every part file has the schema :data:`~softparticles.study.schema.SCHEMA` (:mod:`.schema`):
the case columns then the summary columns, each field with ``units`` and ``description``
metadata. The key-value metadata of every part holds ``softparticles.spec`` (canonical JSON
of the validated spec), ``softparticles.spec_hash``, ``softparticles.version``,
``softparticles.numba_version``, ``softparticles.schema_version``,
``softparticles.engine_revision`` and ``softparticles.chunk`` (the chunk index). Every data
page carries a CRC, checked whenever a part is read.

A part is serialised in memory, its record appended to the journal ``_parts.jsonl`` (fsynced),
then written to a temporary name starting with ``.`` in the same directory, flushed, fsynced
and renamed with :func:`os.replace`: a part file is either complete or absent, and every part
file has a record. A run moves the journal's records into the manifest when it ends (or is
interrupted); readers merge the two. When a run resumes, each part is checked against its
record (and one without a record is read whole) before the study counts as done: a damaged
part is deleted and recomputed. A manifest that is lost or unreadable is rebuilt from
``_spec.toml`` and the parts that read back intact.

pyarrow's dataset discovery (and so ``pandas.read_parquet(OUT)``) skips names starting with
``_`` or ``.``: it reads exactly the part files, as long as nothing else is put in the
directory (keep plots elsewhere, or name them ``_*.png``). :func:`load` and :func:`info` only
look at ``part-*.parquet`` and are not affected by other files; they name a part file they
cannot read.

A ``refine`` study (:mod:`.refine`) writes one part per chunk of each level,
``part-L{level:02d}-{chunk:06d}.parquet``, with the schema :func:`schema_of`: the plain schema
followed by the columns of :data:`~softparticles.study.schema.REFINE_COLUMNS`
(``refine_level``, ``refine_i``, ``refine_j`` and, for 3 refined axes, ``refine_k``). Its parts
also hold ``softparticles.refine_level``, ``softparticles.first_case`` and
``softparticles.last_case``, and its manifest a ``refine`` record of the levels planned so far
(``levels``: level, n_cases, chunk_size, n_chunks) and whether the refinement is
``complete``; ``n_cases`` and ``n_chunks`` count the levels planned so far. Every other kind of
study keeps the plain schema.
"""

from __future__ import annotations

import bisect
import hashlib
import json
import os
import re
import secrets
import socket
import warnings
from collections import Counter
from contextlib import contextmanager
from importlib.metadata import version as package_version
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .._version import __version__
from .evaluate import ENGINE_REVISION
from .refine import Lattice
from .sampling import Layout, layout
from .schema import (
    COLUMNS,
    DESCRIPTIONS,
    LEGACY_VALUES,
    NUMPY_TYPES,
    REGIME_LABELS,
    SCHEMA,
    SCHEMA_VERSION,
    STATUS_LABELS,
    UNITS,
    arrow_schema,
    columns_of,
    missing_columns,
    schema_of,
)
from .schema import is_refine as _is_refine
from .spec import canonical_json, describe, read_spec, spec_from_json, spec_hash

MANIFEST_NAME = "_manifest.json"
SPEC_COPY_NAME = "_spec.toml"
#: Present while a run writes the directory: ``host pid`` of the writer.
LOCK_NAME = "_writer.lock"
#: Records (rows, bytes, SHA-256) of the parts written since the manifest was last rewritten.
JOURNAL_NAME = "_parts.jsonl"
PART_GLOB = "part-*.parquet"
#: Temporary files of an atomic write (:func:`_atomic_write`), left behind only by a crash.
TEMP_GLOBS = (".part-*.tmp-*", f".{MANIFEST_NAME}.tmp-*", f".{SPEC_COPY_NAME}.tmp-*")
COMPRESSION = "zstd"
PART_NAME_PATTERN = re.compile(r"part-(\d{6,})\.parquet")
LEVEL_PART_NAME_PATTERN = re.compile(r"part-L(\d{2,})-(\d{6,})\.parquet")
META_PREFIX = "softparticles."


def part_name(chunk: int) -> str:
    """File name of a chunk's part: ``part-{chunk:06d}.parquet``."""
    return f"part-{chunk:06d}.parquet"


def level_part_name(level: int, chunk: int) -> str:
    """File name of a refine level's chunk: ``part-L{level:02d}-{chunk:06d}.parquet``."""
    return f"part-L{level:02d}-{chunk:06d}.parquet"


def _versions() -> dict:
    return {"softparticles": __version__, "numba": package_version("numba"),
            "schema": SCHEMA_VERSION}


def manifest(spec: dict, levels=(), complete: bool = False, parts=None) -> dict:
    """Content of ``_manifest.json`` for a validated spec.

    ``levels`` (dicts with level, n_cases, chunk_size, n_chunks) and ``complete`` describe the
    progress of a refine study; other studies ignore them. ``parts`` maps part file names to
    their :func:`part_record` (none by default).
    """
    if _is_refine(spec):
        levels = [dict(level) for level in levels]
        sizes = {"n_cases": sum(level["n_cases"] for level in levels),
                 "chunk_size": spec["output"]["chunk_size"],
                 "n_chunks": sum(level["n_chunks"] for level in levels)}
    else:
        sizes = layout(spec)._asdict()
    out = {
        "format": "softparticles-study",
        "schema_version": SCHEMA_VERSION,
        "engine_revision": ENGINE_REVISION,
        "spec_hash": spec_hash(spec),
        "name": spec["study"]["name"],
        "dim": spec["study"]["dim"],
        "method": spec["sampling"]["method"],
        **sizes,
        "versions": _versions(),
        "spec": json.loads(canonical_json(spec)),
    }
    if _is_refine(spec):
        out["refine"] = {"levels": levels, "complete": bool(complete)}
    out["parts"] = dict(sorted((parts or {}).items()))
    return out


def record_levels(out, spec: dict, levels, complete: bool = False) -> None:
    """Rewrite the manifest of a refine study with its planned levels (atomically).

    The checksums of the parts written so far move from the journal into the manifest.
    """
    out = Path(out)
    _write_manifest(out, manifest(spec, levels, complete, _present_records(out)))


def finish(out, spec: dict) -> None:
    """Move the checksums of the parts written by a run into the manifest (end of a run).

    Until then they are in the journal (:data:`JOURNAL_NAME`), which readers merge in.
    """
    out = Path(out)
    if not (out / JOURNAL_NAME).exists():
        return
    try:
        content = _read_manifest_file(out)
    except ManifestError:  # damaged meanwhile: the journal stays, and the next run rebuilds
        return
    content["parts"] = _present_records(out)
    _write_manifest(out, content)


def _write_manifest(out: Path, content: dict) -> None:
    """Write the manifest atomically; its ``parts`` then hold every record, so drop the journal."""
    _atomic_write(out / MANIFEST_NAME, json.dumps(content, indent=2, allow_nan=False).encode()
                  + b"\n")
    (out / JOURNAL_NAME).unlink(missing_ok=True)


class ManifestError(ValueError):
    """A study directory's manifest is missing or unreadable (``reason`` says which)."""

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.reason = reason


def _read_manifest_file(path) -> dict:
    """The manifest as stored: ``ManifestError`` if it is missing or unreadable."""
    file = Path(path) / MANIFEST_NAME
    if not file.is_file():
        raise ManifestError(f"{path}: not a softparticles study directory (no {MANIFEST_NAME})",
                            f"no {MANIFEST_NAME}")
    try:
        content = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{file}: unreadable manifest ({exc})",
                            f"{MANIFEST_NAME} is unreadable ({exc})") from None
    if not isinstance(content, dict) or content.get("format") != "softparticles-study":
        raise ManifestError(f"{file}: unreadable manifest (not a softparticles study manifest)",
                            f"{MANIFEST_NAME} is not a softparticles study manifest")
    return content


def read_manifest(path) -> dict:
    """The manifest of a study directory (``ValueError`` if it is missing or unreadable).

    ``parts`` also holds the records of the parts written since the manifest was last
    rewritten (the journal).
    """
    content = _read_manifest_file(path)
    content["parts"] = {**content.get("parts", {}), **journal_records(path)}
    return content


def spec_copy(path) -> dict | None:
    """The validated spec of ``_spec.toml`` in a study directory, or None if absent or bad."""
    file = Path(path) / SPEC_COPY_NAME
    if not file.is_file():
        return None
    try:
        return read_spec(file)[0]
    except (OSError, ValueError):
        return None


def _layout_of(manifest_: dict) -> Layout:
    return Layout(manifest_["n_cases"], manifest_["chunk_size"], manifest_["n_chunks"])


# --- checksums --------------------------------------------------------------------------------

def part_record(data: bytes, rows: int) -> dict:
    """What the manifest records of a part file: rows, size and SHA-256 of its bytes."""
    return {"rows": int(rows), "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def file_record(path) -> dict:
    """:func:`part_record` of a file on disk (its row count from the footer)."""
    data = Path(path).read_bytes()
    return part_record(data, pq.read_metadata(pa.BufferReader(data)).num_rows)


def matches_record(path, record) -> bool:
    """Whether a file has exactly the size and SHA-256 of its record."""
    path = Path(path)
    try:
        if path.stat().st_size != record.get("bytes"):
            return False
        digest = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return False
    return digest.hexdigest() == record.get("sha256")


def journal_records(out) -> dict[str, dict]:
    """Records appended since the manifest was written; a torn last line (crash) is skipped."""
    try:
        text = (Path(out) / JOURNAL_NAME).read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return {}
    records = {}
    for line in text.splitlines():
        try:
            entry = json.loads(line)
            records[entry["part"]] = {key: entry[key] for key in ("rows", "bytes", "sha256")}
        except (ValueError, KeyError, TypeError):
            continue
    return records


def _append_journal(out: Path, name: str, record: dict) -> None:
    """Append a part's record to the journal, durably, before the part itself is renamed."""
    line = json.dumps({"part": name, **record}, separators=(",", ":"))
    fd = os.open(out / JOURNAL_NAME, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, ("\n" + line + "\n").encode())  # a torn line before it stays on its own
        os.fsync(fd)
    finally:
        os.close(fd)


def _present_records(out: Path) -> dict[str, dict]:
    """Records (manifest and journal) of the part files present in ``out``."""
    try:
        records = read_manifest(out)["parts"]
    except ValueError:
        records = journal_records(out)
    present = {path.name for path in out.glob(PART_GLOB)}
    return {name: record for name, record in records.items() if name in present}


# --- preparing the directory ----------------------------------------------------------------

def check_target(out, spec: dict, overwrite: bool = False) -> str:
    """Decide what a run does with the output directory, without changing anything.

    Returns
    -------
    str
        ``"new"`` (missing or empty directory), ``"resume"`` (the same study: same spec hash
        and layout), ``"rebuild"`` (the same study by its ``_spec.toml``, whose manifest is
        lost or unreadable: it is rebuilt from the spec and the verified parts) or
        ``"overwrite"`` (a study directory and ``overwrite=True``).

    Raises
    ------
    ValueError
        The directory holds a different study and ``overwrite`` is false, or it is not empty
        and holds no study at all (never overwritten: its files are not ours).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a directory")
    if not out.exists() or all(entry.name.startswith(".") or entry.name == LOCK_NAME
                               for entry in out.iterdir()):
        return "new"
    try:
        old = _read_manifest_file(out)
    except ManifestError as exc:
        return _check_without_manifest(out, spec, overwrite, exc)
    if overwrite:
        return "overwrite"
    new = manifest(spec)
    keys = ("spec_hash", "schema_version", "method")
    if not _is_refine(spec):  # a refine study's sizes grow with its levels
        keys += ("n_cases", "chunk_size", "n_chunks")
    if (old.get("spec_hash") == new["spec_hash"]
            and old.get("schema_version", 1) != new["schema_version"]):
        raise ValueError(
            f"{out}: holds this study written with schema version "
            f"{old.get('schema_version', 1)} (this version writes {SCHEMA_VERSION}: "
            f"{_SCHEMA_CHANGES}); it still loads, but resuming would mix the two layouts. Use "
            "--overwrite (overwrite=True) to recompute it, or choose another output directory")
    if all(old.get(key) == new[key] for key in keys):
        if old.get("engine_revision") != ENGINE_REVISION:
            raise _other_revision(out, old.get("engine_revision", "before 2"))
        return "resume"
    raise ValueError(
        f"{out}: holds a different study ({old.get('name')!r}, spec hash "
        f"{old.get('spec_hash')}; this spec has {new['spec_hash']}); use --overwrite "
        "(overwrite=True) to replace it, or choose another output directory")


#: What the current schema version changed, for the message refusing to resume an older one.
_SCHEMA_CHANGES = "the columns viscosity_ratio, material and Jm added"


def _other_revision(out: Path, revision) -> ValueError:
    return ValueError(
        f"{out}: was written by another revision of the engine ({revision}; this one is "
        f"{ENGINE_REVISION}), whose results differ within the tolerance; resuming would mix "
        "the two. Use --overwrite (overwrite=True) to recompute it, or choose another output "
        "directory")


def _check_without_manifest(out: Path, spec: dict, overwrite: bool, exc: ManifestError) -> str:
    """:func:`check_target` for a directory whose manifest is missing or unreadable."""
    ours = (out / MANIFEST_NAME).exists() or (out / SPEC_COPY_NAME).exists()
    if not ours:
        raise ValueError(f"{out}: the directory is not empty and holds no softparticles study "
                         f"(no {MANIFEST_NAME}); choose a new or empty output directory")
    if overwrite:
        return "overwrite"
    copy = spec_copy(out)
    if copy is None:
        raise ValueError(f"{out}: {exc.reason}, and no valid {SPEC_COPY_NAME} to rebuild it "
                         "from; use --overwrite (overwrite=True) to start the study afresh, "
                         "or choose another output directory")
    if spec_hash(copy) != spec_hash(spec):
        raise ValueError(
            f"{out}: holds a different study by its {SPEC_COPY_NAME} ({copy['study']['name']!r}, "
            f"spec hash {spec_hash(copy)}; this spec has {spec_hash(spec)}); use --overwrite "
            "(overwrite=True) to replace it, or choose another output directory")
    for path in (*part_files(out).values(), *level_part_files(out).values()):
        footer = part_footer(path, spec)
        revision = footer and footer[1].get(f"{META_PREFIX}engine_revision")
        if footer is not None and revision != str(ENGINE_REVISION):
            raise _other_revision(out, revision or "not recorded in its parts")
    return "rebuild"


@contextmanager
def writer_lock(out):
    """Hold ``out/_writer.lock`` while a run writes ``out``; refuse a second, concurrent run.

    Two runs on one directory would delete each other's temporary files and rewrite the
    manifest under each other. A lock left by a run that died on this host (its pid is gone)
    is taken over; one from another host is not (its pid cannot be checked from here), and the
    message says which file to delete once that run is known to be over. Raises ``ValueError``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    me = f"{socket.gethostname()} {os.getpid()}"
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                host, _, pid = path.read_text().partition(" ")
            except FileNotFoundError:  # released meanwhile: try again
                continue
            if host == socket.gethostname() and pid.isdigit() and not _process_alive(int(pid)):
                path.unlink(missing_ok=True)  # stale: that run died
                continue
            raise ValueError(f"{out}: another run (pid {pid or '?'} on {host or '?'}) is "
                             f"writing this study; wait for it to finish, or delete {path} "
                             "if that run is gone") from None
        with os.fdopen(fd, "w") as handle:
            handle.write(me)
        break
    else:
        raise ValueError(f"{out}: could not take the lock {path}")
    try:
        yield
    finally:
        try:
            if path.read_text() == me:
                path.unlink()
        except FileNotFoundError:
            pass


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


class Preparation(NamedTuple):
    """What :func:`prepare` did: the mode of :func:`check_target` and the parts it dropped."""

    mode: str
    #: ``(file name, reason)`` of each part deleted for being damaged or not of this study.
    removed: tuple[tuple[str, str], ...] = ()
    #: Parts kept on the strength of a full read, as they had no recorded checksum.
    verified: int = 0

    def messages(self, out) -> list[str]:
        """What a run should tell the user about it (nothing for a plain resume)."""
        lines = []
        if self.mode == "rebuild":
            lines.append(f"{out}: rebuilt {MANIFEST_NAME} from {SPEC_COPY_NAME} and the "
                         f"{self.verified} part file(s) that read back intact")
        if self.removed:
            shown = "; ".join(f"{name}: {reason}" for name, reason in self.removed[:5])
            more = f"; and {len(self.removed) - 5} more" if len(self.removed) > 5 else ""
            lines.append(f"{out}: recomputing {len(self.removed)} part file(s) that failed "
                         f"verification ({shown}{more})")
        return lines


def prepare(out, spec: dict, spec_text: str, overwrite: bool = False) -> Preparation:
    """Make ``out`` ready for the chunks of ``spec``; return what was found (:class:`Preparation`).

    Removes temporary files of killed runs. On ``"overwrite"`` deletes the old part files. On
    ``"resume"`` and ``"rebuild"`` keeps a part only if it belongs to this study and chunk
    (footer: spec hash, schema, chunk, rows) and its bytes are intact: the SHA-256 recorded
    when it was written matches, or, for a part without a record (a manifest rebuilt, or
    written before records were kept), reading it whole succeeds and gives the expected case
    ids; its record is then taken. Every other part is deleted and so recomputed by the run.
    Then writes the manifest (with the records of the kept parts) and the spec copy,
    atomically like the parts.
    """
    out = Path(out)
    mode = check_target(out, spec, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    for pattern in TEMP_GLOBS:
        for temp in out.glob(pattern):
            temp.unlink(missing_ok=True)
    grid_parts, level_parts = part_files(out), level_part_files(out)
    records = (read_manifest(out)["parts"] if mode == "resume" else
               journal_records(out) if mode == "rebuild" else {})
    progress = read_manifest(out).get("refine", {}) if mode == "resume" else {}
    removed, kept, verified = [], {}, 0
    if mode != "overwrite":
        lay = None if _is_refine(spec) else layout(spec)
        candidates = ({(None, chunk): path for chunk, path in grid_parts.items()} if lay
                      else level_parts)
        for key, path in candidates.items():
            problem = (_part_problem(path, spec, key[1], lay) if lay else
                       _level_part_problem(path, spec, *key))
            if problem is None and path.name in records:
                if not matches_record(path, records[path.name]):
                    problem = "its bytes differ from the checksum recorded when it was written"
            elif problem is None:
                problem = _content_problem(path, spec, key[1], lay)
                verified += problem is None
            if problem is None:
                kept[path.name] = records.get(path.name) or file_record(path)
            else:
                removed.append((path.name, problem))
    for path in (*grid_parts.values(), *level_parts.values()):
        if path.name not in kept:
            path.unlink()
    content = manifest(spec, progress.get("levels", ()), progress.get("complete", False), kept)
    # Parts go before the manifest: a crash in between leaves the old, still matching one.
    _write_manifest(out, content)
    _atomic_write(out / SPEC_COPY_NAME, spec_text.encode())
    return Preparation(mode, tuple(removed) if mode != "new" else (), verified)


def part_files(out) -> dict[int, Path]:
    """Part files present in ``out``, by chunk index."""
    found = {}
    for path in Path(out).glob(PART_GLOB):
        match = PART_NAME_PATTERN.fullmatch(path.name)
        if match:
            found[int(match.group(1))] = path
    return dict(sorted(found.items()))


def level_part_files(out) -> dict[tuple[int, int], Path]:
    """Part files of a refine study present in ``out``, by (level, chunk)."""
    found = {}
    for path in Path(out).glob(PART_GLOB):
        match = LEVEL_PART_NAME_PATTERN.fullmatch(path.name)
        if match:
            found[int(match.group(1)), int(match.group(2))] = path
    return dict(sorted(found.items()))


def parquet_metadata(path):
    """Footer metadata of a Parquet file, or None if it cannot be read."""
    try:
        return pq.read_metadata(path)
    except (OSError, pa.ArrowException):
        return None


def part_footer(path, spec: dict, version: int = SCHEMA_VERSION):
    """``(num_rows, key-value metadata as str)`` of a complete part of this spec, else None.

    ``version``: the schema version the part should have (an older dataset's).
    """
    meta = parquet_metadata(path)
    if meta is None:
        return None
    kv = {key.decode(): value.decode() for key, value in (meta.metadata or {}).items()}
    if (kv.get(f"{META_PREFIX}spec_hash") != spec_hash(spec)
            or not meta.schema.to_arrow_schema().equals(schema_of(spec, version),
                                                        check_metadata=False)):
        return None
    return meta.num_rows, kv


def _part_problem(path, spec: dict, chunk: int, lay: Layout) -> str | None:
    """Why a part file is not chunk ``chunk`` of this spec by its footer, or None."""
    if not 0 <= chunk < lay.n_chunks:
        return f"chunk {chunk} is beyond the study's {lay.n_chunks} chunks"
    meta = parquet_metadata(path)
    if meta is None:
        return "not a readable Parquet file (no valid footer)"
    footer = part_footer(path, spec)
    if footer is None:
        return "belongs to another study or schema"
    start, stop = lay.bounds(chunk)
    if footer[0] != stop - start or footer[1].get(f"{META_PREFIX}chunk") != str(chunk):
        return f"holds {footer[0]} rows of chunk {footer[1].get(f'{META_PREFIX}chunk')}, not the " \
               f"{stop - start} of chunk {chunk}"
    return None


def _level_part_problem(path, spec: dict, level: int, chunk: int) -> str | None:
    """Why a refine part is not of this spec and level (footer only; ids: the level runner)."""
    footer = part_footer(path, spec)
    if footer is None:
        return ("not a readable Parquet file (no valid footer)" if parquet_metadata(path) is None
                else "belongs to another study or schema")
    if footer[1].get(f"{META_PREFIX}refine_level") != str(level):
        return f"its footer says level {footer[1].get(f'{META_PREFIX}refine_level')}, not {level}"
    return None


def read_part(path, spec: dict, columns=None, version: int = SCHEMA_VERSION) -> pa.Table:
    """Read a part file whole, checking every page's checksum where the file has them."""
    return pq.read_table(path, columns=columns, schema=schema_of(spec, version),
                         page_checksum_verification=True)


def _content_problem(path, spec: dict, chunk: int, lay: Layout | None) -> str | None:
    """Why a part's data cannot be read back, or hold other case ids than its chunk's, or None."""
    try:
        ids = read_part(path, spec).column("case_id").to_numpy()
    except (OSError, pa.ArrowException) as exc:
        return f"its data cannot be read ({exc})"
    if lay is not None:
        start, stop = lay.bounds(chunk)
        if not np.array_equal(ids, np.arange(start, stop)):
            return f"does not hold the case ids {start}..{stop - 1} of chunk {chunk}"
    elif len(ids) and not np.all(np.diff(ids) > 0):
        return "its case ids are not strictly increasing"
    return None


def part_is_valid(path, spec: dict, chunk: int, lay: Layout | None = None) -> bool:
    """Whether a part file is complete and belongs to this chunk of this spec (footer only)."""
    return _part_problem(path, spec, chunk, layout(spec) if lay is None else lay) is None


def level_part_is_valid(path, spec: dict, level: int, chunk: int, case_ids) -> bool:
    """Whether a refine part is complete and holds exactly ``case_ids`` of this level's chunk.

    From the footer only: spec hash, schema, level, chunk, row count, first and last case id.
    """
    footer = part_footer(path, spec)
    if footer is None or footer[0] != len(case_ids) or not len(case_ids):
        return False
    return all(footer[1].get(f"{META_PREFIX}{key}") == value
               for key, value in _level_metadata(level, chunk, case_ids).items())


def _level_metadata(level: int, chunk: int, case_ids) -> dict[str, str]:
    return {"chunk": str(chunk), "refine_level": str(level),
            "first_case": str(int(case_ids[0])), "last_case": str(int(case_ids[-1]))}


def remaining_level_chunks(out, spec: dict, level: int, case_ids, lay: Layout) -> ChunkSet:
    """Chunks of a refine level still to run; deletes this level's parts that do not match.

    Parameters
    ----------
    case_ids : numpy.ndarray
        The level's sorted case ids (:meth:`softparticles.study.refine.Refinement.case_ids`),
        chunked by ``lay`` (:func:`softparticles.study.sampling.layout_of`).
    """
    done = []
    for (part_level, chunk), path in level_part_files(out).items():
        if part_level != level:
            continue
        if chunk < lay.n_chunks and level_part_is_valid(path, spec, level, chunk,
                                                        case_ids[slice(*lay.bounds(chunk))]):
            done.append(chunk)
        else:
            path.unlink()
    return ChunkSet.missing(lay.n_chunks, done)


def remaining_chunks(out, spec: dict) -> ChunkSet:
    """Chunk indices without a part file, as ranges (after :func:`prepare`, parts are valid)."""
    return ChunkSet.missing(layout(spec).n_chunks, part_files(out))


class ChunkSet:
    """A set of chunk indices held as sorted, disjoint ranges ``[start, stop)``.

    Its size does not depend on how many chunks it holds, so the chunks left of a study of any
    size fit in memory. Iterating gives the chunks in increasing order;
    :meth:`in_run_order` in the order a run takes them.
    """

    def __init__(self, ranges=()):
        self.ranges = tuple((int(a), int(b)) for a, b in ranges if b > a)
        self._starts = [a for a, _ in self.ranges]

    @classmethod
    def missing(cls, n_chunks: int, present) -> ChunkSet:
        """The chunks ``0 .. n_chunks-1`` that are not in ``present``."""
        ranges, start = [], 0
        for chunk in sorted(c for c in present if 0 <= c < n_chunks):
            ranges.append((start, chunk))
            start = chunk + 1
        ranges.append((start, n_chunks))
        return cls(ranges)

    def __len__(self) -> int:
        return sum(b - a for a, b in self.ranges)

    def __bool__(self) -> bool:
        return bool(self.ranges)

    def __iter__(self):
        for a, b in self.ranges:
            yield from range(a, b)

    def __contains__(self, chunk) -> bool:
        i = bisect.bisect_right(self._starts, chunk) - 1
        return i >= 0 and chunk < self.ranges[i][1]

    def __eq__(self, other) -> bool:
        if isinstance(other, ChunkSet):
            return self.ranges == other.ranges
        return NotImplemented

    __hash__ = None

    def __repr__(self) -> str:
        return f"ChunkSet({list(self.ranges)})"

    def n_cases(self, lay: Layout) -> int:
        """Number of cases in these chunks under the layout ``lay``."""
        total = len(self) * lay.chunk_size
        if self.ranges and self.ranges[-1][1] == lay.n_chunks:  # the last chunk may be short
            total -= lay.n_chunks * lay.chunk_size - lay.n_cases
        return total

    def in_run_order(self, n_chunks: int):
        """These chunks in bit-reversal order of ``0 .. n_chunks-1`` (see :func:`run_order`)."""
        return run_order(self, n_chunks)


def run_order(chunks, n_chunks: int):
    """The chunks of ``chunks`` (a :class:`ChunkSet` or a collection) in the order a run takes.

    The order of ``0 .. n_chunks-1`` by bit-reversed index (0, n/2, n/4, 3n/4, ...): every
    prefix is spread evenly over the study, so an interrupted or still running study already
    shows a coarse preview of the whole parameter range, and the first chunks' cost is
    representative of the rest (a time estimate from them is not skewed by one end of an
    axis). Results do not depend on it: a chunk's part is named by its index.
    """
    bits = max(n_chunks - 1, 0).bit_length()
    if len(chunks) * 16 < 2**bits:  # few left: order them directly
        yield from sorted(chunks, key=lambda chunk: _reversed_bits(chunk, bits))
        return
    for k in range(2**bits):
        chunk = _reversed_bits(k, bits)
        if chunk < n_chunks and chunk in chunks:
            yield chunk


def _reversed_bits(k: int, bits: int) -> int:
    return int(format(k, f"0{bits}b")[::-1], 2) if bits else 0


# --- writing --------------------------------------------------------------------------------

def part_metadata(spec: dict, chunk: int) -> dict[str, str]:
    """Key-value metadata of a chunk's part file."""
    versions = _versions()
    return {f"{META_PREFIX}spec": canonical_json(spec), f"{META_PREFIX}spec_hash": spec_hash(spec),
            f"{META_PREFIX}version": versions["softparticles"],
            f"{META_PREFIX}numba_version": versions["numba"],
            f"{META_PREFIX}schema_version": str(SCHEMA_VERSION),
            f"{META_PREFIX}engine_revision": str(ENGINE_REVISION),
            f"{META_PREFIX}chunk": str(chunk)}


def to_table(frame: pd.DataFrame, metadata: dict | None = None, columns=COLUMNS) -> pa.Table:
    """Convert a result frame (cases + summary columns) to a table with :data:`SCHEMA`.

    ``columns`` (e.g. :func:`columns_of` a refine spec) gives another schema.
    """
    schema = SCHEMA if columns is COLUMNS else arrow_schema(columns)
    missing = [name for name in schema.names if name not in frame.columns]
    unexpected = [str(name) for name in frame.columns if name not in schema.names]
    if missing or unexpected:
        raise ValueError(f"results: the columns do not match the schema (missing {missing}, "
                         f"unexpected {unexpected})")
    arrays = []
    for name, dtype, _, _ in columns:
        if dtype == "string":
            array = pa.array(frame[name].to_numpy(dtype=object), pa.string(), from_pandas=True)
            if array.null_count:
                raise ValueError(f"results.{name}: {array.null_count} missing value(s)")
        else:
            # From numpy, so undefined floats stay NaN instead of becoming nulls.
            array = pa.array(frame[name].to_numpy(dtype=NUMPY_TYPES[dtype]))
        arrays.append(array)
    return pa.Table.from_arrays(arrays, schema=schema.with_metadata(metadata or {}))


def write_chunk(out, spec: dict, chunk: int, frame: pd.DataFrame) -> Path:
    """Check a chunk's results and write them atomically to ``out/part-{chunk:06d}.parquet``."""
    start, stop = layout(spec).bounds(chunk)
    table = to_table(frame, part_metadata(spec, chunk), columns_of(spec))
    ids = table.column("case_id").to_numpy()
    if not np.array_equal(ids, np.arange(start, stop)):
        got = f", case ids {ids[0]}..{ids[-1]}" if len(ids) else ""
        raise ValueError(f"results: chunk {chunk} must hold the cases {start}..{stop - 1} in "
                         f"order, got {len(ids)} rows{got}")
    return _write_part(Path(out) / part_name(chunk), table)


def write_level_chunk(out, spec: dict, level: int, chunk: int, frame: pd.DataFrame,
                      case_ids) -> Path:
    """Write a refine level's chunk atomically to ``out/part-L{level:02d}-{chunk:06d}.parquet``.

    Parameters
    ----------
    frame : pandas.DataFrame
        The results of the chunk's cases (``evaluate``'s output), in ``case_ids`` order; the
        refine columns are added here, from the case ids.
    case_ids : numpy.ndarray
        The chunk's planned case ids.
    """
    ids = frame["case_id"].to_numpy()
    if not np.array_equal(ids, case_ids):
        raise ValueError(f"results: level {level} chunk {chunk} must hold its {len(case_ids)} "
                         f"planned cases in order, got {len(ids)} rows")
    frame = frame.assign(**Lattice(spec).lattice_columns(case_ids))
    metadata = {**part_metadata(spec, chunk),
                **{f"{META_PREFIX}{key}": value
                   for key, value in _level_metadata(level, chunk, case_ids).items()}}
    table = to_table(frame, metadata, columns_of(spec))
    return _write_part(Path(out) / level_part_name(level, chunk), table)


def _write_part(path: Path, table: pa.Table) -> Path:
    """Serialise a part, record its checksum in the journal, then write it atomically.

    The record goes first: every part file on disk has one (a crash in between leaves a
    record of a part that is absent, which is ignored). Each data page carries a CRC too, so
    that reading a damaged part fails instead of returning wrong numbers.
    """
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression=COMPRESSION, write_page_checksum=True)
    data = sink.getvalue().to_pybytes()
    _append_journal(path.parent, path.name, part_record(data, table.num_rows))
    _atomic_write(path, data)
    return path


def _atomic_write(path: Path, content) -> None:
    """Write bytes, or call ``content(file)``, into a temporary file and rename it to ``path``."""
    temp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
    try:
        with open(temp, "wb") as fh:
            if isinstance(content, bytes):
                fh.write(content)
            else:
                content(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(temp, path)
    except BaseException:  # also KeyboardInterrupt: never leave a partial file behind
        temp.unlink(missing_ok=True)
        raise
    if os.name == "posix":  # make the rename itself durable
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


# --- reading --------------------------------------------------------------------------------

def study_manifest(path) -> dict:
    """The manifest of a study directory for reading it, rebuilt in memory if need be.

    A directory whose manifest is missing or unreadable but whose ``_spec.toml`` is valid is
    read with that spec (a :class:`UserWarning` says so; the next run of the study rebuilds
    the manifest on disk). Otherwise ``ValueError``, saying whether the manifest is missing
    or unreadable.
    """
    try:
        return read_manifest(path)
    except ManifestError as exc:
        spec = spec_copy(path)
        if spec is None:
            raise
        warnings.warn(f"{path}: {exc.reason}; reading it with the spec of its {SPEC_COPY_NAME} "
                      "(running the study again rebuilds the manifest)", stacklevel=3)
        content = manifest(spec, parts=journal_records(path))
        if _is_refine(spec):  # the planned levels are unknown: count what is on disk
            sizes = [parquet_metadata(p) for p in level_part_files(path).values()]
            content["n_cases"] = sum(meta.num_rows for meta in sizes if meta is not None)
        return content


def load(path, columns=None) -> pd.DataFrame:
    """Read a study's results (or several studies') into one DataFrame.

    Parameters
    ----------
    path : str or os.PathLike, or a sequence of them
        The study's output directory (finished or not: only the parts on disk are read).
        Several directories are read one by one and combined with
        :func:`softparticles.datasets.combine`, which merges their ``attrs``.
    columns : sequence of str, optional
        Columns to read (``case_id`` is always included); all by default.

    Returns
    -------
    pandas.DataFrame
        One row per finished case, sorted by ``case_id``. ``regime`` and ``status`` are
        ordered Categoricals with the categories ``schema.REGIME_LABELS`` /
        ``schema.STATUS_LABELS``, ``flow`` a Categorical of the spec's flows. ``attrs`` holds
        ``units`` and ``descriptions`` (per column), ``spec`` (validated, defaults filled),
        ``spec_hash``, ``n_cases`` (of the whole study; of the levels planned so far for a
        refine study, which also has the refine columns), ``path`` and ``schema_version``
        (of the parts). A dataset of an older schema version gets the columns added since
        with the value all its cases had (``schema.LEGACY_VALUES``: the elastic neo-Hookean
        particle).

    Raises
    ------
    ValueError
        Not a study directory, or a part file that cannot be read (the message names it;
        :func:`softparticles.study.verify.verify` lists every damaged file, and running the
        study again recomputes them).
    """
    if not isinstance(path, (str, os.PathLike)):
        from ..datasets import combine

        return combine([load(one, columns) for one in path])
    path = Path(path)
    info_ = study_manifest(path)
    spec = spec_from_json(json.dumps(info_["spec"]))
    version = int(info_.get("schema_version", 1))
    names = schema_of(spec).names
    if columns is None:
        columns = list(names)
    else:
        columns = list(columns)
        unknown = [name for name in columns if name not in names]
        if unknown:
            raise ValueError(f"columns: unknown column(s) {unknown}")
        columns = columns if "case_id" in columns else ["case_id", *columns]
    stored = set(schema_of(spec, version).names)
    table = _read(path, spec, [name for name in columns if name in stored], version)
    df = table.to_pandas(strings_to_categorical=True)
    df = df.sort_values("case_id", kind="stable", ignore_index=True)
    for name in missing_columns(version):  # an older dataset: the values all its cases had
        if name in columns:
            value = LEGACY_VALUES[name]
            df[name] = (pd.Series(value, index=df.index, dtype="category")
                        if isinstance(value, str) else np.full(len(df), value))
    df = df[columns]
    flows = [*spec["parameters"]["flow"]]
    if "velocity_gradient" in spec["parameters"]:
        flows.append("matrix")
    for name, categories, ordered in (("regime", REGIME_LABELS, True),
                                      ("status", STATUS_LABELS, True), ("flow", flows, False)):
        if name in df:
            df[name] = _categorical(df[name], categories, ordered, f"{path}: {name}")
    df.attrs = {"units": {name: UNITS[name] for name in df.columns},
                "descriptions": {name: DESCRIPTIONS[name] for name in df.columns},
                "spec": spec, "spec_hash": info_["spec_hash"], "n_cases": info_["n_cases"],
                "path": str(path), "schema_version": version}
    return df


def read_level(out, spec: dict, level: int, columns) -> pd.DataFrame:
    """Columns of the parts of one refine level on disk (rows in no particular order)."""
    files = [path for (part_level, _), path in level_part_files(out).items()
             if part_level == level]
    return _read_files(files, schema_of(spec), list(columns)).to_pandas()


def _parts_of(path: Path, spec: dict) -> list[Path]:
    parts = level_part_files(path) if _is_refine(spec) else part_files(path)
    return list(parts.values())


def _read(path: Path, spec: dict, columns: list[str], version: int = SCHEMA_VERSION) -> pa.Table:
    return _read_files(_parts_of(path, spec), schema_of(spec, version), columns)


#: Reading part files checks the CRC of every data page (the parts carry them).
_FORMAT = ds.ParquetFileFormat(
    default_fragment_scan_options=ds.ParquetFragmentScanOptions(page_checksum_verification=True))


def _read_files(files, schema: pa.Schema, columns: list[str]) -> pa.Table:
    if not files:
        return schema.empty_table().select(columns)
    try:
        return ds.dataset([str(file) for file in files], schema=schema,
                          format=_FORMAT).to_table(columns=columns)
    except (OSError, pa.ArrowException):
        for file in files:  # which one: the dataset's error does not say
            _read_one(file, schema, columns)
        raise


def _read_one(file, schema: pa.Schema, columns) -> pa.Table:
    """One part file's columns; ``ValueError`` naming the file if it cannot be read."""
    try:
        return pq.read_table(file, columns=list(columns), schema=schema,
                             page_checksum_verification=True)
    except (OSError, pa.ArrowException) as exc:
        raise ValueError(f"{file}: damaged part file, cannot be read ({exc}); run the study "
                         "again to recompute it (softparticles verify DIR lists every damaged "
                         "file)") from None


def _categorical(series: pd.Series, categories, ordered: bool, what: str) -> pd.Series:
    unknown = sorted(set(series.cat.categories) - set(categories))
    if unknown:
        raise ValueError(f"{what}: unexpected label(s) {unknown}")
    return series.cat.set_categories(list(categories), ordered=ordered)


def info(path) -> dict:
    """Summary of a study directory: progress, size, regime and status counts, spec.

    The counts are taken one part file at a time, so the memory used does not grow with the
    number of cases.

    Returns
    -------
    dict
        ``path, name, dim, method, spec_hash, n_cases, cases_done, n_chunks, chunks_done,
        chunk_size, size_bytes, regimes, status`` (label -> count, in label order, zero counts
        left out), ``versions`` (of the run that created the manifest), ``spec`` and
        ``summary`` (:func:`softparticles.study.spec.describe`).

    For a refine study, ``n_cases`` and ``n_chunks`` count the levels planned so far,
    ``chunk_size`` is the largest of theirs, and ``summary`` ends with a ``levels`` line.

    Raises
    ------
    ValueError
        Not a study directory, or a part file that cannot be read (the message names it).
    """
    path = Path(path)
    info_ = study_manifest(path)
    spec = spec_from_json(json.dumps(info_["spec"]))
    summary = describe(spec)
    if _is_refine(spec):
        progress = info_.get("refine", {})
        levels = progress.get("levels", [])
        parts = level_part_files(path)
        lay = Layout(info_["n_cases"], max([level["chunk_size"] for level in levels],
                                            default=info_["chunk_size"]), info_["n_chunks"])
        state = "complete" if progress.get("complete") else "in progress"
        summary.append(("levels", ", ".join(f"L{level['level']} {level['n_cases']:,}"
                                            for level in levels) + f" cases ({state})"))
    else:
        lay = _layout_of(info_)
        parts = {chunk: p for chunk, p in part_files(path).items() if chunk < lay.n_chunks}
    regimes, status, rows = _label_counts(
        list(parts.values()), schema_of(spec, int(info_.get("schema_version", 1))))
    cases_done = rows if _is_refine(spec) else sum(
        stop - start for start, stop in map(lay.bounds, parts))
    return {
        "path": str(path), "name": info_["name"], "dim": info_["dim"],
        "method": info_["method"], "spec_hash": info_["spec_hash"],
        "n_cases": lay.n_cases, "cases_done": cases_done,
        "n_chunks": lay.n_chunks, "chunks_done": len(parts), "chunk_size": lay.chunk_size,
        "size_bytes": sum(p.stat().st_size for p in parts.values()),
        "regimes": _ordered(regimes, REGIME_LABELS), "status": _ordered(status, STATUS_LABELS),
        "versions": info_.get("versions", {}), "spec": spec, "summary": summary,
    }


def _label_counts(files, schema: pa.Schema) -> tuple[Counter, Counter, int]:
    """Regime and status counts and the number of rows of part files, one file at a time."""
    regimes, status, rows = Counter(), Counter(), 0
    for file in files:
        table = _read_one(file, schema, ["regime", "status"])
        rows += table.num_rows
        for counter, name in ((regimes, "regime"), (status, "status")):
            for entry in pc.value_counts(table.column(name)).to_pylist():
                counter[entry["values"]] += entry["counts"]
    return regimes, status, rows


def _ordered(counts: Counter, labels) -> dict[str, int]:
    order = [*labels, *sorted(set(counts) - set(labels))]
    return {label: int(counts[label]) for label in order if counts.get(label, 0)}
