"""The Parquet dataset of a study: schema, atomic part files, manifest, resuming, reading back.

Directory layout::

    OUT/
      _manifest.json        spec hash, chunk layout, versions and the canonical spec
      _spec.toml            the study file as given (a TOML rendering for a dict spec)
      part-000000.parquet   results of chunk 0: cases 0 .. chunk_size - 1
      part-000001.parquet   ...
      .part-000002.parquet.tmp-<pid>-<token>    a part being written

Every part file has the schema :data:`SCHEMA`: the columns of
:data:`softparticles.study.schema.CASE_COLUMNS` then
:data:`~softparticles.study.schema.SUMMARY_COLUMNS`, as int64, float64, bool or string (NaN, not
null, for undefined floats), each field with ``units`` and ``description`` metadata. The
key-value metadata of every part holds
``softparticles.spec`` (canonical JSON of the validated spec), ``softparticles.spec_hash``,
``softparticles.version``, ``softparticles.numba_version``, ``softparticles.schema_version``
and ``softparticles.chunk`` (the chunk index).

A part is written to a temporary name starting with ``.`` in the same directory, flushed,
fsynced and renamed with :func:`os.replace`, so a part file is either complete or absent.
pyarrow's dataset discovery (and so ``pandas.read_parquet(OUT)``) skips names starting with
``_`` or ``.``: it reads exactly the part files, as long as nothing else is put in the
directory (keep plots elsewhere, or name them ``_*.png``). :func:`load` and :func:`info` only
look at ``part-*.parquet`` and are not affected by other files.

A ``refine`` study (:mod:`.refine`) writes one part per chunk of each level,
``part-L{level:02d}-{chunk:06d}.parquet``, with the schema :func:`schema_of`: :data:`SCHEMA`
followed by the columns of :data:`~softparticles.study.schema.REFINE_COLUMNS`
(``refine_level``, ``refine_i``, ``refine_j`` and, for 3 refined axes, ``refine_k``). Its parts
also hold ``softparticles.refine_level``, ``softparticles.first_case`` and
``softparticles.last_case``, and its manifest a ``refine`` record of the levels planned so far
(``levels``: level, n_cases, chunk_size, n_chunks) and whether the refinement is
``complete``; ``n_cases`` and ``n_chunks`` count the levels planned so far. Every other kind of
study keeps the plain :data:`SCHEMA`.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import socket
from contextlib import contextmanager
from importlib.metadata import version as package_version
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .._version import __version__
from .evaluate import ENGINE_REVISION
from .refine import Lattice
from .sampling import Layout, layout
from .schema import (
    COLUMNS,
    DESCRIPTIONS,
    NUMPY_TYPES,
    REGIME_LABELS,
    SCHEMA,
    SCHEMA_VERSION,
    STATUS_LABELS,
    UNITS,
    arrow_schema,
    columns_of,
    schema_of,
)
from .schema import is_refine as _is_refine
from .spec import canonical_json, describe, spec_from_json, spec_hash

MANIFEST_NAME = "_manifest.json"
SPEC_COPY_NAME = "_spec.toml"
#: Present while a run writes the directory: ``host pid`` of the writer.
LOCK_NAME = "_writer.lock"
PART_GLOB = "part-*.parquet"
TEMP_GLOB = ".part-*.tmp-*"
COMPRESSION = "zstd"
_PART_NAME = re.compile(r"part-(\d{6,})\.parquet")
_LEVEL_PART_NAME = re.compile(r"part-L(\d{2,})-(\d{6,})\.parquet")
_META = "softparticles."

def part_name(chunk: int) -> str:
    """File name of a chunk's part: ``part-{chunk:06d}.parquet``."""
    return f"part-{chunk:06d}.parquet"


def level_part_name(level: int, chunk: int) -> str:
    """File name of a refine level's chunk: ``part-L{level:02d}-{chunk:06d}.parquet``."""
    return f"part-L{level:02d}-{chunk:06d}.parquet"


def _versions() -> dict:
    return {"softparticles": __version__, "numba": package_version("numba"),
            "schema": SCHEMA_VERSION}


def manifest(spec: dict, levels=(), complete: bool = False) -> dict:
    """Content of ``_manifest.json`` for a validated spec.

    ``levels`` (dicts with level, n_cases, chunk_size, n_chunks) and ``complete`` describe the
    progress of a refine study; other studies ignore them.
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
    return out


def record_levels(out, spec: dict, levels, complete: bool = False) -> None:
    """Rewrite the manifest of a refine study with its planned levels (atomically)."""
    _write_manifest(Path(out), manifest(spec, levels, complete))


def _write_manifest(out: Path, content: dict) -> None:
    _atomic_write(out / MANIFEST_NAME, json.dumps(content, indent=2, allow_nan=False).encode()
                  + b"\n")


def read_manifest(path) -> dict:
    """The manifest of a study directory (ValueError if it is not one)."""
    file = Path(path) / MANIFEST_NAME
    if not file.is_file():
        raise ValueError(f"{path}: not a softparticles study directory (no {MANIFEST_NAME})")
    try:
        return json.loads(file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{file}: unreadable manifest ({exc})") from None


def _layout_of(manifest_: dict) -> Layout:
    return Layout(manifest_["n_cases"], manifest_["chunk_size"], manifest_["n_chunks"])


# --- preparing the directory ----------------------------------------------------------------

def check_target(out, spec: dict, overwrite: bool = False) -> str:
    """Decide what a run does with the output directory, without changing anything.

    Returns
    -------
    str
        ``"new"`` (missing or empty directory), ``"resume"`` (the same study: same spec hash
        and layout) or ``"overwrite"`` (a study directory and ``overwrite=True``).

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
        old = read_manifest(out)
    except ValueError:
        raise ValueError(f"{out}: the directory is not empty and holds no softparticles study "
                         f"(no {MANIFEST_NAME}); choose a new or empty output directory") from None
    if overwrite:
        return "overwrite"
    new = manifest(spec)
    keys = ("spec_hash", "schema_version", "method")
    if not _is_refine(spec):  # a refine study's sizes grow with its levels
        keys += ("n_cases", "chunk_size", "n_chunks")
    if all(old.get(key) == new[key] for key in keys):
        if old.get("engine_revision") != ENGINE_REVISION:
            raise ValueError(
                f"{out}: was written by another revision of the engine "
                f"({old.get('engine_revision', 'before 2')}; this one is {ENGINE_REVISION}), "
                "whose results differ within the tolerance; resuming would mix the two. Use "
                "--overwrite (overwrite=True) to recompute it, or choose another output directory")
        return "resume"
    raise ValueError(
        f"{out}: holds a different study ({old.get('name')!r}, spec hash "
        f"{old.get('spec_hash')}; this spec has {new['spec_hash']}); use --overwrite "
        "(overwrite=True) to replace it, or choose another output directory")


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


def prepare(out, spec: dict, spec_text: str, overwrite: bool = False) -> str:
    """Make ``out`` ready for the chunks of ``spec`` and return the mode of :func:`check_target`.

    Removes temporary files of killed runs; on ``"overwrite"`` deletes the old part files, on
    ``"resume"`` the part files that fail :func:`part_is_valid` (for a refine study: whose
    footer does not belong to the spec; each level's runner checks the rest, see
    :func:`remaining_level_chunks`); then writes the manifest and the spec copy (atomically,
    like the parts).
    """
    out = Path(out)
    mode = check_target(out, spec, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    for temp in out.glob(TEMP_GLOB):
        temp.unlink(missing_ok=True)
    grid_parts, level_parts = part_files(out), level_part_files(out)
    if _is_refine(spec):
        keep = {path for path in level_parts.values() if _footer(path, spec) is not None}
        progress = read_manifest(out).get("refine", {}) if mode == "resume" else {}
        content = manifest(spec, progress.get("levels", ()), progress.get("complete", False))
    else:
        lay = layout(spec)
        keep = {path for chunk, path in grid_parts.items()
                if part_is_valid(path, spec, chunk, lay)}
        content = manifest(spec)
    for path in (*grid_parts.values(), *level_parts.values()):
        if mode == "overwrite" or path not in keep:
            path.unlink()
    # Parts go before the manifest: a crash in between leaves the old, still matching one.
    _write_manifest(out, content)
    _atomic_write(out / SPEC_COPY_NAME, spec_text.encode())
    return mode


def part_files(out) -> dict[int, Path]:
    """Part files present in ``out``, by chunk index."""
    found = {}
    for path in Path(out).glob(PART_GLOB):
        match = _PART_NAME.fullmatch(path.name)
        if match:
            found[int(match.group(1))] = path
    return dict(sorted(found.items()))


def level_part_files(out) -> dict[tuple[int, int], Path]:
    """Part files of a refine study present in ``out``, by (level, chunk)."""
    found = {}
    for path in Path(out).glob(PART_GLOB):
        match = _LEVEL_PART_NAME.fullmatch(path.name)
        if match:
            found[int(match.group(1)), int(match.group(2))] = path
    return dict(sorted(found.items()))


def _footer(path, spec: dict):
    """``(num_rows, key-value metadata as str)`` of a complete part of this spec, else None."""
    try:
        meta = pq.read_metadata(path)
    except (OSError, pa.ArrowException):
        return None
    kv = {key.decode(): value.decode() for key, value in (meta.metadata or {}).items()}
    if (kv.get(f"{_META}spec_hash") != spec_hash(spec)
            or not meta.schema.to_arrow_schema().equals(schema_of(spec), check_metadata=False)):
        return None
    return meta.num_rows, kv


def part_is_valid(path, spec: dict, chunk: int, lay: Layout | None = None) -> bool:
    """Whether a part file is complete and belongs to this chunk of this spec (footer only)."""
    lay = layout(spec) if lay is None else lay
    if not 0 <= chunk < lay.n_chunks:
        return False
    footer = _footer(path, spec)
    start, stop = lay.bounds(chunk)
    return (footer is not None and footer[0] == stop - start
            and footer[1].get(f"{_META}chunk") == str(chunk))


def level_part_is_valid(path, spec: dict, level: int, chunk: int, case_ids) -> bool:
    """Whether a refine part is complete and holds exactly ``case_ids`` of this level's chunk.

    From the footer only: spec hash, schema, level, chunk, row count, first and last case id.
    """
    footer = _footer(path, spec)
    if footer is None or footer[0] != len(case_ids) or not len(case_ids):
        return False
    return all(footer[1].get(f"{_META}{key}") == value
               for key, value in _level_metadata(level, chunk, case_ids).items())


def _level_metadata(level: int, chunk: int, case_ids) -> dict[str, str]:
    return {"chunk": str(chunk), "refine_level": str(level),
            "first_case": str(int(case_ids[0])), "last_case": str(int(case_ids[-1]))}


def remaining_level_chunks(out, spec: dict, level: int, case_ids, lay: Layout) -> list[int]:
    """Chunks of a refine level still to run; deletes this level's parts that do not match.

    Parameters
    ----------
    case_ids : numpy.ndarray
        The level's sorted case ids (:meth:`softparticles.study.refine.Refinement.case_ids`),
        chunked by ``lay`` (:func:`softparticles.study.sampling.layout_of`).
    """
    todo = set(range(lay.n_chunks))
    for (part_level, chunk), path in level_part_files(out).items():
        if part_level != level:
            continue
        if chunk < lay.n_chunks and level_part_is_valid(path, spec, level, chunk,
                                                        case_ids[slice(*lay.bounds(chunk))]):
            todo.discard(chunk)
        else:
            path.unlink()
    return sorted(todo)


def remaining_chunks(out, spec: dict) -> list[int]:
    """Chunk indices without a part file, in order (after :func:`prepare`, parts are valid)."""
    done = part_files(out)
    return [chunk for chunk in range(layout(spec).n_chunks) if chunk not in done]


# --- writing --------------------------------------------------------------------------------

def part_metadata(spec: dict, chunk: int) -> dict[str, str]:
    """Key-value metadata of a chunk's part file."""
    versions = _versions()
    return {f"{_META}spec": canonical_json(spec), f"{_META}spec_hash": spec_hash(spec),
            f"{_META}version": versions["softparticles"],
            f"{_META}numba_version": versions["numba"],
            f"{_META}schema_version": str(SCHEMA_VERSION), f"{_META}chunk": str(chunk)}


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
    table = to_table(frame, part_metadata(spec, chunk))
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
                **{f"{_META}{key}": value
                   for key, value in _level_metadata(level, chunk, case_ids).items()}}
    table = to_table(frame, metadata, columns_of(spec))
    return _write_part(Path(out) / level_part_name(level, chunk), table)


def _write_part(path: Path, table: pa.Table) -> Path:
    _atomic_write(path, lambda fh: pq.write_table(table, fh, compression=COMPRESSION))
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

def load(path, columns=None) -> pd.DataFrame:
    """Read a study's results into one DataFrame.

    Parameters
    ----------
    path : str or os.PathLike
        The study's output directory (finished or not: only the parts on disk are read).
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
        refine study, which also has the refine columns) and ``path``.
    """
    path = Path(path)
    info_ = read_manifest(path)
    spec = spec_from_json(json.dumps(info_["spec"]))
    names = schema_of(spec).names
    if columns is None:
        columns = list(names)
    else:
        columns = list(columns)
        unknown = [name for name in columns if name not in names]
        if unknown:
            raise ValueError(f"columns: unknown column(s) {unknown}")
        columns = columns if "case_id" in columns else ["case_id", *columns]
    table = _read(path, spec, columns)
    df = table.to_pandas(strings_to_categorical=True)
    df = df.sort_values("case_id", kind="stable", ignore_index=True)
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
                "path": str(path)}
    return df


def read_level(out, spec: dict, level: int, columns) -> pd.DataFrame:
    """Columns of the parts of one refine level on disk (rows in no particular order)."""
    files = [path for (part_level, _), path in level_part_files(out).items()
             if part_level == level]
    return _read_files(files, schema_of(spec), list(columns)).to_pandas()


def _read(path: Path, spec: dict, columns: list[str]) -> pa.Table:
    parts = level_part_files(path) if _is_refine(spec) else part_files(path)
    return _read_files(list(parts.values()), schema_of(spec), columns)


def _read_files(files, schema: pa.Schema, columns: list[str]) -> pa.Table:
    if not files:
        return schema.empty_table().select(columns)
    return ds.dataset([str(file) for file in files], schema=schema,
                      format="parquet").to_table(columns=columns)


def _categorical(series: pd.Series, categories, ordered: bool, what: str) -> pd.Series:
    unknown = sorted(set(series.cat.categories) - set(categories))
    if unknown:
        raise ValueError(f"{what}: unexpected label(s) {unknown}")
    return series.cat.set_categories(list(categories), ordered=ordered)


def info(path) -> dict:
    """Summary of a study directory: progress, size, regime and status counts, spec.

    Returns
    -------
    dict
        ``path, name, dim, method, spec_hash, n_cases, cases_done, n_chunks, chunks_done,
        chunk_size, size_bytes, regimes, status`` (label -> count, in label order, zero counts
        left out), ``versions`` (of the run that created the manifest), ``spec`` and
        ``summary`` (:func:`softparticles.study.spec.describe`).

    For a refine study, ``n_cases`` and ``n_chunks`` count the levels planned so far,
    ``chunk_size`` is the largest of theirs, and ``summary`` ends with a ``levels`` line.
    """
    path = Path(path)
    info_ = read_manifest(path)
    spec = spec_from_json(json.dumps(info_["spec"]))
    counts = _read(path, spec, ["regime", "status"]).to_pandas()
    summary = describe(spec)
    if _is_refine(spec):
        progress = info_.get("refine", {})
        levels = progress.get("levels", [])
        parts = level_part_files(path)
        lay = Layout(info_["n_cases"], max([level["chunk_size"] for level in levels],
                                            default=info_["chunk_size"]), info_["n_chunks"])
        cases_done = len(counts)
        state = "complete" if progress.get("complete") else "in progress"
        summary.append(("levels", ", ".join(f"L{level['level']} {level['n_cases']:,}"
                                            for level in levels) + f" cases ({state})"))
    else:
        lay = _layout_of(info_)
        parts = {chunk: p for chunk, p in part_files(path).items() if chunk < lay.n_chunks}
        cases_done = sum(stop - start for start, stop in map(lay.bounds, parts))
    return {
        "path": str(path), "name": info_["name"], "dim": info_["dim"],
        "method": info_["method"], "spec_hash": info_["spec_hash"],
        "n_cases": lay.n_cases, "cases_done": cases_done,
        "n_chunks": lay.n_chunks, "chunks_done": len(parts), "chunk_size": lay.chunk_size,
        "size_bytes": sum(p.stat().st_size for p in parts.values()),
        "regimes": _counts(counts["regime"], REGIME_LABELS),
        "status": _counts(counts["status"], STATUS_LABELS),
        "versions": info_.get("versions", {}), "spec": spec, "summary": summary,
    }


def _counts(series: pd.Series, labels) -> dict[str, int]:
    found = series.value_counts()
    order = [*labels, *sorted(set(found.index) - set(labels))]
    return {label: int(found[label]) for label in order if found.get(label, 0)}
