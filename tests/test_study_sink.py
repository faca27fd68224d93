"""Parquet sink and local backend with a fake evaluate: schema, resume, overwrite, load."""

import json
import re

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import softparticles
from softparticles.backends import local
from softparticles.backends.local import run_local, validate_threads
from softparticles.study import evaluate as evaluation
from softparticles.study import info, load, read_spec, sink
from softparticles.study.schema import REGIME_LABELS, SCHEMA_VERSION, STATUS_LABELS
from softparticles.study.spec import canonical_json, spec_hash
from study_fakes import TINY_STUDY, InterruptOnCall, fake_evaluate

RAW = TINY_STUDY  # 48 cases in 5 chunks, the last one of 8


def run(out, raw=RAW, evaluate=fake_evaluate, **kwargs):
    spec, text = read_spec(raw)
    return run_local(spec, out, spec_text=text, evaluate=evaluate, progress=False, **kwargs)


def parts(out):
    return sorted(p.name for p in out.glob("part-*.parquet"))


def hidden(out):
    return sorted(p.name for p in out.iterdir() if p.name.startswith("."))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run, to compare every other run with."""
    out = run(tmp_path_factory.mktemp("reference") / "out")
    return out, load(out), {name: (out / name).read_bytes() for name in parts(out)}


def assert_same_as_reference(out, reference):
    _, ref_df, ref_bytes = reference
    pd.testing.assert_frame_equal(load(out), ref_df)
    assert {name: (out / name).read_bytes() for name in parts(out)} == ref_bytes
    assert hidden(out) == []


def test_schema_and_metadata(reference):
    out = reference[0]
    spec, text = read_spec(RAW)
    assert parts(out) == [f"part-{k:06d}.parquet" for k in range(5)]
    for k, name in enumerate(parts(out)):
        meta = pq.read_metadata(out / name)
        schema = meta.schema.to_arrow_schema()
        assert schema.equals(sink.SCHEMA, check_metadata=False)
        assert schema.field("period").metadata[b"units"] == b"1/rate"
        kv = {key.decode(): value.decode() for key, value in meta.metadata.items()}
        assert kv["softparticles.spec"] == canonical_json(spec)
        assert kv["softparticles.spec_hash"] == spec_hash(spec)
        assert kv["softparticles.version"] == softparticles.__version__
        assert kv["softparticles.schema_version"] == str(SCHEMA_VERSION) == "2"
        assert kv["softparticles.numba_version"] and kv["softparticles.chunk"] == str(k)
        assert meta.num_rows == (8 if k == 4 else 10)
    manifest = json.loads((out / "_manifest.json").read_text())
    assert manifest["spec_hash"] == spec_hash(spec)
    assert (manifest["n_cases"], manifest["chunk_size"], manifest["n_chunks"]) == (48, 10, 5)
    assert (out / "_spec.toml").read_text() == text


def test_pandas_reads_the_directory(reference):
    out = reference[0]
    raw = pd.read_parquet(out)
    assert list(raw.columns) == list(sink.SCHEMA.names) and len(raw) == 48
    assert raw.sort_values("case_id").case_id.tolist() == list(range(48))
    assert raw.period.isna().any() and raw.early_stop.dtype == bool


def test_load_gives_categoricals_and_attrs(reference):
    out, df, _ = reference
    assert df.case_id.tolist() == list(range(48))
    assert list(df.regime.cat.categories) == list(REGIME_LABELS) and df.regime.cat.ordered
    assert list(df.status.cat.categories) == list(STATUS_LABELS) and df.status.cat.ordered
    assert list(df.flow.cat.categories) == ["shear"]
    assert df.attrs["units"]["period"] == "1/rate" and "G" in df.attrs["descriptions"]
    assert df.attrs["spec"] == read_spec(RAW)[0] and df.attrs["n_cases"] == 48
    assert (df.regime < "stretching").any()  # ordered comparisons work
    few = load(out, columns=["G", "regime"])
    assert list(few.columns) == ["case_id", "G", "regime"]
    with pytest.raises(ValueError, match="columns: unknown"):
        load(out, columns=["nope"])
    assert softparticles.load is load


def test_info_counts(reference):
    summary = info(reference[0])
    assert summary["cases_done"] == summary["n_cases"] == 48
    assert summary["chunks_done"] == 5 and summary["status"] == {"ok": 48}
    assert sum(summary["regimes"].values()) == 48
    assert list(summary["regimes"]) == [r for r in REGIME_LABELS if r in summary["regimes"]]


#: The chunks of RAW a run has written after 0, 2 and 4 chunks: it takes them in the order
#: 0, 4, 2, 1, 3 (bit-reversed 0..7, those below 5), so that any prefix spans the study.
WRITTEN_FIRST = {0: [], 2: [0, 4], 4: [0, 1, 2, 4]}


@pytest.mark.parametrize("interrupt_on", [0, 2, 4])
def test_resume_after_ctrl_c(tmp_path, reference, interrupt_on, capsys):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run(out, evaluate=InterruptOnCall(interrupt_on))
    assert parts(out) == [f"part-{k:06d}.parquet" for k in WRITTEN_FIRST[interrupt_on]]
    assert hidden(out) == []
    assert "Run the same command again to resume" in capsys.readouterr().err
    calls = InterruptOnCall(-1)
    run(out, evaluate=calls)
    assert calls.calls == 5 - interrupt_on  # finished chunks are not recomputed
    assert_same_as_reference(out, reference)


def test_interrupted_write_leaves_no_partial_file(tmp_path, reference, monkeypatch):
    out = tmp_path / "out"
    real_write = pq.write_table
    calls = []

    def write_half_then_die(table, where, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            where.write(b"PAR1 half a file")
            raise KeyboardInterrupt
        real_write(table, where, **kwargs)

    monkeypatch.setattr(sink.pq, "write_table", write_half_then_die)
    with pytest.raises(KeyboardInterrupt):
        run(out)
    monkeypatch.undo()
    assert len(parts(out)) == 2 and hidden(out) == []
    run(out)
    assert_same_as_reference(out, reference)


def test_stale_temp_files_and_broken_parts_are_cleaned(tmp_path, reference):
    out = tmp_path / "out"
    run(out)
    (out / ".part-000001.parquet.tmp-999-deadbeef").write_bytes(b"junk from a killed run")
    (out / "part-000003.parquet").write_bytes(b"PAR1 truncated")  # e.g. copied in by hand
    (out / "part-000007.parquet").write_bytes(b"beyond the last chunk")
    calls = InterruptOnCall(-1)
    run(out, evaluate=calls)
    assert calls.calls == 1
    assert_same_as_reference(out, reference)


def test_different_spec_is_refused_unless_overwrite(tmp_path):
    out = tmp_path / "out"
    run(out)
    other = {**RAW, "parameters": {**RAW["parameters"], "G": {"log": [0.01, 10.0], "n": 7}}}
    with pytest.raises(ValueError, match=r"holds a different study.*--overwrite"):
        run(out, raw=other)
    assert len(parts(out)) == 5  # untouched
    run(out, raw=other, overwrite=True)
    df = load(out)
    assert len(df) == 56 and df.G.nunique() == 7 and len(parts(out)) == 6
    assert df.attrs["spec_hash"] == spec_hash(read_spec(other)[0])


def test_a_dataset_of_another_engine_revision_is_not_resumed(tmp_path, reference, capsys):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run(out, evaluate=InterruptOnCall(3))  # 3 of 5 chunks on disk
    manifest_path = out / "_manifest.json"
    manifest = json.loads(manifest_path.read_text())
    assert manifest["engine_revision"] == evaluation.ENGINE_REVISION
    del manifest["engine_revision"]  # as written before revisions were recorded
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"another revision of the engine.*--overwrite"):
        run(out)
    assert len(parts(out)) == 3  # untouched
    run(out, overwrite=True)
    assert_same_as_reference(out, reference)


def test_overwrite_of_the_same_spec_recomputes(tmp_path, reference):
    out = tmp_path / "out"
    run(out)
    calls = InterruptOnCall(-1)
    run(out, evaluate=calls, overwrite=True)
    assert calls.calls == 5
    assert_same_as_reference(out, reference)


def test_foreign_directories_are_never_touched(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="holds no softparticles study"):
            run(tmp_path, overwrite=overwrite)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="not a directory"):
        run(tmp_path / "file")


def test_write_chunk_checks_the_results(tmp_path):
    spec, text = read_spec(RAW)
    sink.prepare(tmp_path, spec, text)
    from softparticles.study.sampling import chunk_cases

    good = fake_evaluate(chunk_cases(spec, 1), 2, spec["integration"], spec["classification"])
    expected = "must hold the cases 20..29 in order, got 10 rows, case ids 10..19"
    with pytest.raises(ValueError, match=re.escape(expected)):
        sink.write_chunk(tmp_path, spec, 2, good)
    with pytest.raises(ValueError, match=r"missing \['period'\]"):
        sink.write_chunk(tmp_path, spec, 1, good.drop(columns="period"))
    bad = good.copy()
    bad.loc[3, "regime"] = None
    with pytest.raises(ValueError, match=r"results\.regime: 1 missing"):
        sink.write_chunk(tmp_path, spec, 1, bad)
    assert parts(tmp_path) == [] and hidden(tmp_path) == []


def test_threads_are_checked_passed_on_and_restored(tmp_path):
    import numba

    for bad in (0, True, 2.0, numba.config.NUMBA_NUM_THREADS + 1):
        with pytest.raises(ValueError, match="threads: must be an integer from 1"):
            validate_threads(bad)
    seen = []

    def recording(cases, dim, integration, classification, threads):
        seen.append((threads, numba.get_num_threads()))
        return fake_evaluate(cases, dim, integration, classification, threads)

    before = numba.get_num_threads()
    run(tmp_path / "out", evaluate=recording, threads=1)
    assert set(seen) == {(1, 1)} and numba.get_num_threads() == before


def test_large_study_prints_size_and_estimate(capsys):
    spec, _ = read_spec({"study": {"name": "huge", "dim": 2},
                         "parameters": {"G": {"log": [0.01, 10.0]}},
                         "sampling": {"method": "random", "n": 2_000_000}})
    lay = local.sampling.layout(spec)
    local._announce(spec, lay, lay.n_cases, fake_evaluate, threads=1)
    err = capsys.readouterr().err
    assert "huge: 2,000,000 cases in 977 chunks of 2048" in err
    assert "estimated run time" in err and "calibration run of 4 cases" in err


def test_run_study_api(tmp_path, monkeypatch):
    monkeypatch.setattr(evaluation, "evaluate_chunk", fake_evaluate)
    out = softparticles.run_study(RAW, out=tmp_path / "api", progress=False)
    assert out == (tmp_path / "api").absolute() and len(load(out)) == 48
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"study\.output: no output directory"):
        softparticles.run_study(RAW)
    path = tmp_path / "study.toml"
    path.write_text(read_spec(RAW)[1].replace('dim = 2', 'dim = 2\noutput = "rel/dir"'))
    assert softparticles.run_study(path, progress=False) == tmp_path / "rel" / "dir"
    np.testing.assert_array_equal(load(tmp_path / "rel" / "dir").G, load(out).G)


def test_a_second_concurrent_run_is_refused_and_a_stale_lock_taken_over(tmp_path):
    import os
    import socket
    import subprocess
    import sys

    spec, text = read_spec(TINY_STUDY)
    out = tmp_path / "out"
    out.mkdir()
    lock = out / sink.LOCK_NAME
    # A live writer on this host (this very process stands in for it).
    lock.write_text(f"{socket.gethostname()} {os.getpid()}")
    with pytest.raises(ValueError, match=r"another run .* is writing this study"):
        run_local(spec, out, spec_text=text, evaluate=fake_evaluate, progress=False)
    assert not sink.part_files(out) and lock.exists()
    # A writer that died: its pid no longer exists, so the lock is stale and taken over.
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock.write_text(f"{socket.gethostname()} {dead.pid}")
    run_local(spec, out, spec_text=text, evaluate=fake_evaluate, progress=False)
    assert sink.part_files(out) and not lock.exists()  # released after the run
    # A lock from another host cannot be checked: refused, with the file to delete named.
    lock.write_text("some-other-host 12345")
    with pytest.raises(ValueError, match=re.escape(str(lock))):
        run_local(spec, out, spec_text=text, evaluate=fake_evaluate, progress=False)
