"""The Parquet dataset of a study: schema, atomic part files, manifest, resuming, reading back.

Directory layout::

    OUT/
      _manifest.json        spec hash, chunk layout, versions and the canonical spec
      _spec.toml            the study file as given (a TOML rendering for a dict spec)
      part-000000.parquet   results of chunk 0: cases 0 .. chunk_size - 1
      part-000001.parquet   ...
      .part-000002.parquet.tmp-<pid>-<token>    a part being written

Every part file has the schema :data:`SCHEMA`: the columns of
:data:`softparticles.engine.CASE_COLUMNS` then :data:`~softparticles.engine.SUMMARY_COLUMNS`,
as int64, float64, bool or string (NaN, not null, for undefined floats), each field with
``units`` and ``description`` metadata. The key-value metadata of every part holds
``softparticles.spec`` (canonical JSON of the validated spec), ``softparticles.spec_hash``,
``softparticles.version``, ``softparticles.numba_version``, ``softparticles.schema_version``
and ``softparticles.chunk`` (the chunk index).

A part is written to a temporary name starting with ``.`` in the same directory, flushed,
fsynced and renamed with :func:`os.replace`, so a part file is either complete or absent.
pyarrow's dataset discovery (and so ``pandas.read_parquet(OUT)``) skips names starting with
``_`` or ``.``: it reads exactly the part files, as long as nothing else is put in the
directory (keep plots elsewhere, or name them ``_*.png``). :func:`load` and :func:`info` only
look at ``part-*.parquet`` and are not affected by other files.
"""

from __future__ import annotations

import json
import os
import re
import secrets
from importlib.metadata import version as package_version
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .. import __version__
from ..engine import CASE_COLUMNS, REGIME_LABELS, STATUS_LABELS, SUMMARY_COLUMNS
from .sampling import Layout, layout
from .spec import canonical_json, describe, spec_from_json, spec_hash

SCHEMA_VERSION = 1
MANIFEST_NAME = "_manifest.json"
SPEC_COPY_NAME = "_spec.toml"
PART_GLOB = "part-*.parquet"
TEMP_GLOB = ".part-*.tmp-*"
COMPRESSION = "zstd"
_PART_NAME = re.compile(r"part-(\d{6,})\.parquet")
_META = "softparticles."

COLUMNS = (*CASE_COLUMNS, *SUMMARY_COLUMNS)
_ARROW_TYPES = {"int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_(),
                "string": pa.string()}
_NUMPY_TYPES = {"int64": np.int64, "float64": np.float64, "bool": np.bool_}
#: The Arrow schema of every part file (without the per-part key-value metadata).
SCHEMA = pa.schema([
    pa.field(name, _ARROW_TYPES[dtype], metadata={"units": units, "description": description})
    for name, dtype, units, description in COLUMNS
])
UNITS = {name: units for name, _, units, _ in COLUMNS}
DESCRIPTIONS = {name: description for name, _, _, description in COLUMNS}


def part_name(chunk: int) -> str:
    """File name of a chunk's part: ``part-{chunk:06d}.parquet``."""
    return f"part-{chunk:06d}.parquet"


def _versions() -> dict:
    return {"softparticles": __version__, "numba": package_version("numba"),
            "schema": SCHEMA_VERSION}


def manifest(spec: dict) -> dict:
    """Content of ``_manifest.json`` for a validated spec."""
    lay = layout(spec)
    return {
        "format": "softparticles-study",
        "schema_version": SCHEMA_VERSION,
        "spec_hash": spec_hash(spec),
        "name": spec["study"]["name"],
        "dim": spec["study"]["dim"],
        "method": spec["sampling"]["method"],
        "n_cases": lay.n_cases,
        "chunk_size": lay.chunk_size,
        "n_chunks": lay.n_chunks,
        "versions": _versions(),
        "spec": json.loads(canonical_json(spec)),
    }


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
    if not out.exists() or all(entry.name.startswith(".") for entry in out.iterdir()):
        return "new"
    try:
        old = read_manifest(out)
    except ValueError:
        raise ValueError(f"{out}: the directory is not empty and holds no softparticles study "
                         f"(no {MANIFEST_NAME}); choose a new or empty output directory") from None
    if overwrite:
        return "overwrite"
    new = manifest(spec)
    keys = ("spec_hash", "schema_version", "n_cases", "chunk_size", "n_chunks")
    if all(old.get(key) == new[key] for key in keys):
        return "resume"
    raise ValueError(
        f"{out}: holds a different study ({old.get('name')!r}, spec hash "
        f"{old.get('spec_hash')}; this spec has {new['spec_hash']}); use --overwrite "
        "(overwrite=True) to replace it, or choose another output directory")


def prepare(out, spec: dict, spec_text: str, overwrite: bool = False) -> str:
    """Make ``out`` ready for the chunks of ``spec`` and return the mode of :func:`check_target`.

    Removes temporary files of killed runs; on ``"overwrite"`` deletes the old part files, on
    ``"resume"`` the part files that fail :func:`part_is_valid`; then writes the manifest and
    the spec copy (atomically, like the parts).
    """
    out = Path(out)
    mode = check_target(out, spec, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    for temp in out.glob(TEMP_GLOB):
        temp.unlink(missing_ok=True)
    lay = layout(spec)
    for chunk, path in part_files(out).items():
        if mode == "overwrite" or not part_is_valid(path, spec, chunk, lay):
            path.unlink()
    # Parts go before the manifest: a crash in between leaves the old, still matching one.
    _atomic_write(out / MANIFEST_NAME,
                  json.dumps(manifest(spec), indent=2, allow_nan=False).encode() + b"\n")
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


def part_is_valid(path, spec: dict, chunk: int, lay: Layout | None = None) -> bool:
    """Whether a part file is complete and belongs to this chunk of this spec (footer only)."""
    lay = layout(spec) if lay is None else lay
    if not 0 <= chunk < lay.n_chunks:
        return False
    try:
        meta = pq.read_metadata(path)
    except (OSError, pa.ArrowException):
        return False
    kv = meta.metadata or {}
    start, stop = lay.bounds(chunk)
    return (kv.get(f"{_META}spec_hash".encode()) == spec_hash(spec).encode()
            and kv.get(f"{_META}chunk".encode()) == str(chunk).encode()
            and meta.num_rows == stop - start
            and meta.schema.to_arrow_schema().equals(SCHEMA, check_metadata=False))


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


def to_table(frame: pd.DataFrame, metadata: dict | None = None) -> pa.Table:
    """Convert a result frame (cases + summary columns) to a table with :data:`SCHEMA`."""
    missing = [name for name in SCHEMA.names if name not in frame.columns]
    unexpected = [str(name) for name in frame.columns if name not in SCHEMA.names]
    if missing or unexpected:
        raise ValueError(f"results: the columns do not match the schema (missing {missing}, "
                         f"unexpected {unexpected})")
    arrays = []
    for name, dtype, _, _ in COLUMNS:
        if dtype == "string":
            array = pa.array(frame[name].to_numpy(dtype=object), pa.string(), from_pandas=True)
            if array.null_count:
                raise ValueError(f"results.{name}: {array.null_count} missing value(s)")
        else:
            # From numpy, so undefined floats stay NaN instead of becoming nulls.
            array = pa.array(frame[name].to_numpy(dtype=_NUMPY_TYPES[dtype]))
        arrays.append(array)
    return pa.Table.from_arrays(arrays, schema=SCHEMA.with_metadata(metadata or {}))


def write_chunk(out, spec: dict, chunk: int, frame: pd.DataFrame) -> Path:
    """Check a chunk's results and write them atomically to ``out/part-{chunk:06d}.parquet``."""
    start, stop = layout(spec).bounds(chunk)
    table = to_table(frame, part_metadata(spec, chunk))
    ids = table.column("case_id").to_numpy()
    if not np.array_equal(ids, np.arange(start, stop)):
        got = f", case ids {ids[0]}..{ids[-1]}" if len(ids) else ""
        raise ValueError(f"results: chunk {chunk} must hold the cases {start}..{stop - 1} in "
                         f"order, got {len(ids)} rows{got}")
    path = Path(out) / part_name(chunk)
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
        ordered Categoricals with the categories ``engine.REGIME_LABELS`` /
        ``engine.STATUS_LABELS``, ``flow`` a Categorical of the spec's flows. ``attrs`` holds
        ``units`` and ``descriptions`` (per column), ``spec`` (validated, defaults filled),
        ``spec_hash``, ``n_cases`` (of the whole study) and ``path``.
    """
    path = Path(path)
    info_ = read_manifest(path)
    spec = spec_from_json(json.dumps(info_["spec"]))
    if columns is None:
        columns = list(SCHEMA.names)
    else:
        columns = list(columns)
        unknown = [name for name in columns if name not in SCHEMA.names]
        if unknown:
            raise ValueError(f"columns: unknown column(s) {unknown}")
        columns = columns if "case_id" in columns else ["case_id", *columns]
    table = _read(path, columns)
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


def _read(path: Path, columns: list[str]) -> pa.Table:
    files = [str(p) for p in part_files(path).values()]
    if not files:
        return SCHEMA.empty_table().select(columns)
    return ds.dataset(files, schema=SCHEMA, format="parquet").to_table(columns=columns)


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
    """
    path = Path(path)
    info_ = read_manifest(path)
    spec = spec_from_json(json.dumps(info_["spec"]))
    lay = _layout_of(info_)
    parts = {chunk: p for chunk, p in part_files(path).items() if chunk < lay.n_chunks}
    cases_done = sum(stop - start for start, stop in map(lay.bounds, parts))
    counts = _read(path, ["regime", "status"]).to_pandas()
    return {
        "path": str(path), "name": info_["name"], "dim": info_["dim"],
        "method": info_["method"], "spec_hash": info_["spec_hash"],
        "n_cases": lay.n_cases, "cases_done": cases_done,
        "n_chunks": lay.n_chunks, "chunks_done": len(parts), "chunk_size": lay.chunk_size,
        "size_bytes": sum(p.stat().st_size for p in parts.values()),
        "regimes": _counts(counts["regime"], REGIME_LABELS),
        "status": _counts(counts["status"], STATUS_LABELS),
        "versions": info_.get("versions", {}), "spec": spec, "summary": describe(spec),
    }


def _counts(series: pd.Series, labels) -> dict[str, int]:
    found = series.value_counts()
    order = [*labels, *sorted(set(found.index) - set(labels))]
    return {label: int(found[label]) for label in order if found.get(label, 0)}
