"""Datasets that verify themselves (issue 19): checksums, damaged parts, lost manifests.

All with the fake evaluate: what is checked is the dataset on disk, not the physics.
"""

import hashlib
import json
import re

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from softparticles.backends.local import run_local
from softparticles.study import info, load, read_spec, sink, verify
from softparticles.study.sampling import chunk_cases
from study_fakes import TINY_STUDY, InterruptOnCall, fake_evaluate

RAW = TINY_STUDY  # 48 cases in 5 chunks of 10, the last one of 8


def run(out, raw=RAW, evaluate=fake_evaluate, **kwargs):
    spec, text = read_spec(raw)
    return run_local(spec, out, spec_text=text, evaluate=evaluate, progress=False, **kwargs)


def part_bytes(out):
    return {path.name: path.read_bytes() for path in sorted(out.glob("part-*.parquet"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = run(tmp_path_factory.mktemp("reference") / "out")
    return load(out), part_bytes(out)


def assert_same_as_reference(out, reference):
    df, files = reference
    pd.testing.assert_frame_equal(load(out), df)
    assert part_bytes(out) == files


def damage(path, column="t_stop", count=64):
    """Flip ``count`` bytes inside one column's data of a part, leaving its footer intact."""
    meta = pq.read_metadata(path)
    column = meta.row_group(0).column(meta.schema.names.index(column))
    start = column.data_page_offset
    data = bytearray(path.read_bytes())
    for i in range(start, start + min(count, column.total_compressed_size)):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))
    assert pq.read_metadata(path).num_rows == meta.num_rows  # the footer still reads


def test_the_manifest_records_rows_and_checksum_of_every_part(tmp_path):
    out = run(tmp_path / "out")
    records = json.loads((out / "_manifest.json").read_text())["parts"]
    assert sorted(records) == sorted(part_bytes(out))
    for name, data in part_bytes(out).items():
        assert records[name]["sha256"] == hashlib.sha256(data).hexdigest()
        assert records[name]["bytes"] == len(data)
        assert records[name]["rows"] == (8 if name == "part-000004.parquet" else 10)
    assert not (out / sink.JOURNAL_NAME).exists()  # moved into the manifest at the end


def test_an_interrupted_run_keeps_the_records_of_its_parts(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run(out, evaluate=InterruptOnCall(3))
    records = sink.read_manifest(out)["parts"]
    assert sorted(records) == sorted(part_bytes(out)) and len(records) == 3


def test_a_damaged_part_is_recomputed_by_the_next_run(tmp_path, reference, capsys):
    out = run(tmp_path / "out")
    damage(out / "part-000002.parquet")
    calls = InterruptOnCall(-1)
    run(out, evaluate=calls)
    assert calls.calls == 1  # only the damaged chunk
    err = capsys.readouterr().err
    assert "recomputing 1 part file(s) that failed verification (part-000002.parquet: its " \
           "bytes differ from the checksum" in err
    assert_same_as_reference(out, reference)


def test_a_part_written_without_a_record_is_kept_when_it_reads_back_whole(tmp_path, reference):
    """Datasets written before checksums were recorded resume without recomputation."""
    out = run(tmp_path / "out")
    manifest = json.loads((out / "_manifest.json").read_text())
    del manifest["parts"]
    (out / "_manifest.json").write_text(json.dumps(manifest))
    calls = InterruptOnCall(-1)
    run(out, evaluate=calls)
    assert calls.calls == 0
    assert sorted(sink.read_manifest(out)["parts"]) == sorted(reference[1])
    damage(out / "part-000001.parquet")  # and without a record, damage is still found
    manifest = json.loads((out / "_manifest.json").read_text())
    del manifest["parts"]
    (out / "_manifest.json").write_text(json.dumps(manifest))
    run(out, evaluate=calls)
    assert calls.calls == 1
    assert_same_as_reference(out, reference)


def test_load_and_info_name_the_file_they_cannot_read(tmp_path):
    out = run(tmp_path / "out")
    damage(out / "part-000003.parquet", "regime")
    name = re.escape(str(out / "part-000003.parquet"))
    with pytest.raises(ValueError, match=rf"^{name}: damaged part file, cannot be read"):
        load(out)
    with pytest.raises(ValueError, match=rf"^{name}: damaged part file"):
        load(out, columns=["regime"])
    with pytest.raises(ValueError, match=rf"^{name}: damaged part file"):
        info(out)
    assert len(load(out, columns=["G"])) == 48  # the other columns still read


def test_verify_passes_an_intact_study_and_names_every_bad_file(tmp_path):
    out = run(tmp_path / "out")
    clean = verify(out)
    assert clean.ok and clean.complete and clean.problems == ()
    assert (clean.cases_verified, clean.n_cases, clean.parts_verified) == (48, 48, 5)

    damage(out / "part-000001.parquet")
    (out / "part-000003.parquet").write_bytes((out / "part-000002.parquet").read_bytes())
    (out / "part-000009.parquet").write_bytes((out / "part-000000.parquet").read_bytes())
    (out / "notes.txt").write_text("not data")
    (out / "part-000004.parquet").unlink()
    found = verify(out)
    assert not found.ok and not found.complete
    assert {problem.file for problem in found.problems} == {
        "part-000001.parquet", "part-000003.parquet", "part-000009.parquet", "notes.txt"}
    messages = {problem.file: problem.message for problem in found.problems}
    assert "checksum" in messages["part-000001.parquet"]
    assert "beyond the study's 5 chunks" in messages["part-000009.parquet"]
    assert "pandas.read_parquet" in messages["notes.txt"]
    assert found.missing_chunks == 1 and found.cases_verified == 20  # chunks 0 and 2
    assert "part-000001.parquet" in found.summary()


def test_verify_checks_the_case_ids_of_a_part_without_a_record(tmp_path):
    """A part copied over another chunk (same study, wrong ids) is named, record or not."""
    out = run(tmp_path / "out")
    manifest = json.loads((out / "_manifest.json").read_text())
    del manifest["parts"]
    (out / "_manifest.json").write_text(json.dumps(manifest))
    spec, _ = read_spec(RAW)
    frame = fake_evaluate(chunk_cases(spec, 1), 2, spec["integration"], spec["classification"])
    table = sink.to_table(frame, sink.part_metadata(spec, 3))
    pq.write_table(table, out / "part-000003.parquet")  # chunk 3's name, chunk 1's cases
    found = verify(out)
    assert [problem.file for problem in found.problems] == ["part-000003.parquet"]
    assert "other case ids than chunk 3's 30..39" in found.problems[0].message


def test_a_lost_manifest_is_rebuilt_from_the_spec_copy_and_the_study_resumes(
        tmp_path, reference, capsys):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run(out, evaluate=InterruptOnCall(3))
    (out / "_manifest.json").unlink()
    with pytest.warns(UserWarning, match="no _manifest.json; reading it with the spec of its "
                      "_spec.toml"):
        assert len(load(out)) == 28  # read-only access works meanwhile (chunks 0, 4, 2)
    assert not verify(out).ok  # and verify says the manifest is missing
    calls = InterruptOnCall(-1)
    run(out, evaluate=calls)
    assert calls.calls == 2  # the three intact parts are kept
    assert "rebuilt _manifest.json from _spec.toml and the 3 part file(s)" in \
        capsys.readouterr().err
    assert_same_as_reference(out, reference)
    assert verify(out).complete


def test_a_lost_manifest_does_not_block_overwrite(tmp_path, reference):
    out = run(tmp_path / "out")
    (out / "_manifest.json").unlink()
    calls = InterruptOnCall(-1)
    run(out, evaluate=calls, overwrite=True)
    assert calls.calls == 5
    assert_same_as_reference(out, reference)


def test_a_truncated_manifest_is_reported_as_unreadable(tmp_path, reference):
    out = run(tmp_path / "out")
    text = (out / "_manifest.json").read_text()
    (out / "_manifest.json").write_text(text[:len(text) // 2])
    with pytest.raises(ValueError, match=r"_manifest.json: unreadable manifest"):
        sink.read_manifest(out)
    (out / "_spec.toml").unlink()
    with pytest.raises(ValueError, match=r"_manifest.json is unreadable .*no valid _spec.toml "
                       "to rebuild it from"):
        run(out)
    run(out, overwrite=True)  # ours (it has a manifest), so it may be overwritten
    assert_same_as_reference(out, reference)


def test_a_manifest_rebuilt_from_parts_of_another_engine_revision_is_refused(tmp_path):
    out = run(tmp_path / "out")
    (out / "_manifest.json").unlink()
    spec, _ = read_spec(RAW)
    frame = fake_evaluate(chunk_cases(spec, 0), 2, spec["integration"], spec["classification"])
    old = sink.to_table(frame, {**sink.part_metadata(spec, 0),
                                "softparticles.engine_revision": "3"})
    pq.write_table(old, out / "part-000000.parquet")
    with pytest.raises(ValueError, match=r"another revision of the engine \(3;"):
        run(out)


def test_temporary_files_of_a_crashed_write_are_removed(tmp_path, reference):
    out = run(tmp_path / "out")
    leftovers = ["._manifest.json.tmp-999-deadbeef", "._spec.toml.tmp-999-cafe0123",
                 ".part-000001.parquet.tmp-999-0badf00d"]
    for name in leftovers:
        (out / name).write_bytes(b"left by a killed run")
    assert "3 temporary file(s)" in verify(out).notes[0]
    run(out)
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]
    assert_same_as_reference(out, reference)


def test_a_torn_journal_line_is_ignored(tmp_path, reference):
    """A crash while appending a record leaves half a line; the next records still count."""
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run(out, evaluate=InterruptOnCall(2))
    manifest = json.loads((out / "_manifest.json").read_text())
    records = manifest.pop("parts")
    (out / "_manifest.json").write_text(json.dumps(manifest))
    lines = [json.dumps({"part": name, **record}) for name, record in records.items()]
    (out / sink.JOURNAL_NAME).write_text(lines[0] + "\n" + lines[1][:20])  # torn
    assert sorted(sink.read_manifest(out)["parts"]) == ["part-000000.parquet"]
    calls = InterruptOnCall(-1)
    run(out, evaluate=calls)  # part 1 has no record: read whole, kept
    assert calls.calls == 3
    assert_same_as_reference(out, reference)


def test_info_reads_one_part_at_a_time(tmp_path, monkeypatch):
    """The counts of info stream through the parts: memory does not grow with the study."""
    raw = {**RAW, "parameters": {**RAW["parameters"], "G": {"log": [0.01, 10.0], "n": 60}},
           "output": {"chunk_size": 16}}
    out = run(tmp_path / "out", raw=raw)
    largest = []
    real = sink.pq.read_table

    def counting(*args, **kwargs):
        table = real(*args, **kwargs)
        largest.append(table.num_rows)
        return table

    monkeypatch.setattr(sink.pq, "read_table", counting)
    monkeypatch.setattr(sink.ds, "dataset", lambda *a, **k: pytest.fail("read all at once"))
    summary = info(out)
    assert summary["cases_done"] == 480 and sum(summary["regimes"].values()) == 480
    assert max(largest) == 16 and len(largest) == 30


KILLED_RUN = """
import sys, time
from pathlib import Path
sys.path.insert(0, {tests!r})
from softparticles.backends.local import run_local
from softparticles.study import read_spec
from study_fakes import TINY_STUDY, fake_evaluate

marker = Path({marker!r})

def slow(cases, *args):
    marker.touch()
    time.sleep(0.02)
    return fake_evaluate(cases, *args)

spec, text = read_spec(TINY_STUDY)
run_local(spec, {out!r}, spec_text=text, evaluate=slow, progress=False)
"""


def test_sigkill_at_random_moments_loses_and_changes_nothing(tmp_path, reference):
    """Killed while evaluating, writing a part, its record or the manifest: resumes exactly."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    out, marker = tmp_path / "out", tmp_path / "evaluating"
    script = KILLED_RUN.format(tests=str(Path(__file__).parent), marker=str(marker),
                               out=str(out))
    delays = np.random.default_rng(19).uniform(0.0, 0.25, size=6)
    progress = []
    for delay in delays:
        marker.unlink(missing_ok=True)
        child = subprocess.Popen([sys.executable, "-c", script], env={**os.environ})
        while not marker.exists() and child.poll() is None:
            time.sleep(0.005)
        time.sleep(delay)
        child.send_signal(signal.SIGKILL)
        child.wait()
        progress.append(len(sink.part_files(out)))
        if progress[-1] == 5:
            break
    assert progress[0] < 5  # killed mid-run, not after the study had finished
    run(out)
    assert_same_as_reference(out, reference)
    assert verify(out).complete
