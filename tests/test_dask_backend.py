"""Dask backend on LocalClusters: the same dataset as a local run, resume, Ctrl-C, faults, CLI.

The fakes below run in worker processes, which import them from this module: the workers are
spawned with the test process's ``sys.path`` (conftest.py puts ``tests/`` on it), which the
``cluster`` fixture checks.
"""

import functools
import os
import signal
import socket
import threading
import time
import uuid
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

distributed = pytest.importorskip("distributed")

import softparticles  # noqa: E402
from softparticles.backends import dask as dask_backend  # noqa: E402
from softparticles.backends.dask import parse_scheduler, run_dask, worker_threads  # noqa: E402
from softparticles.backends.local import run_local  # noqa: E402
from softparticles.cli import main  # noqa: E402
from softparticles.study import evaluate as evaluation  # noqa: E402
from softparticles.study import read_spec, sink  # noqa: E402
from study_fakes import TINY_STUDY, InterruptOnCall, fake_evaluate  # noqa: E402

RAW = TINY_STUDY  # 48 cases in 5 chunks, the last one of 8

REAL = {  # 24 cases of the real kernel in 3 chunks: a few seconds once compiled
    "study": {"name": "real_2d", "dim": 2},
    "parameters": {"G": {"log": [0.05, 5.0], "n": 6}, "aspect_b": {"linear": [0.4, 1.0], "n": 4},
                   "theta0_deg": 30.0},
    "integration": {"t_end": 30.0},
    "classification": {"transient": 5.0},
    "output": {"chunk_size": 8},
}

STUDY_TOML = """
[study]
name = "cli_dask"
dim = 2
output = "results"

[parameters]
G = { log = [0.01, 10.0], n = 6 }
aspect_b = { linear = [0.2, 1.0], n = 4 }
theta0_deg = [0.0, 45.0]

[output]
chunk_size = 16
"""

TIMEOUT = 60  # generous bound on anything that waits for the cluster


# --- fakes run by the workers ---------------------------------------------------------------

def recording_evaluate(cases, dim, integration, classification, threads=None, *, markers,
                       delay=0.0, hang_on=None, fail_on=None, fail_once=False):
    """``fake_evaluate`` that leaves ``start-``/``end-`` marker files named by first case id.

    ``start-{first}-{pid}-{threads}-{token}`` (one per attempt) and ``end-{first}-{pid}``. The
    first attempt at the chunk starting at case ``hang_on`` hangs (until killed); the chunk
    starting at ``fail_on`` raises (only on its first attempt with ``fail_once``).
    """
    markers = Path(markers)
    first = int(cases["case_id"].iloc[0])
    earlier = list(markers.glob(f"start-{first:06d}-*"))
    (markers / f"start-{first:06d}-{os.getpid()}-{threads}-{uuid.uuid4().hex}").touch()
    if first == hang_on and not earlier:
        time.sleep(TIMEOUT)
    if first == fail_on and not (fail_once and earlier):
        raise ValueError(f"evaluate failed on the chunk starting at case {first}")
    time.sleep(delay)
    frame = fake_evaluate(cases, dim, integration, classification, threads)
    (markers / f"end-{first:06d}-{os.getpid()}").touch()
    return frame


def starts(markers):
    """``[(first case id, pid, threads)]`` of every chunk attempt, sorted."""
    found = []
    for path in Path(markers).glob("start-*"):
        _, first, pid, threads, _ = path.name.split("-")
        found.append((int(first), int(pid), threads))
    return sorted(found)


def recorder(tmp_path, name="markers", **kwargs):
    markers = tmp_path / name
    markers.mkdir()
    return functools.partial(recording_evaluate, markers=str(markers), **kwargs), markers


# --- helpers and fixtures -------------------------------------------------------------------

def local_run(out, raw=RAW, evaluate=fake_evaluate):
    spec, text = read_spec(raw)
    return run_local(spec, out, spec_text=text, evaluate=evaluate, progress=False)


def dask_run(out, scheduler, raw=RAW, **kwargs):
    spec, text = read_spec(raw)
    kwargs.setdefault("progress", False)
    return run_dask(spec, out, scheduler=scheduler, spec_text=text, **kwargs)


def parts(out):
    return sorted(p.name for p in Path(out).glob("part-*.parquet"))


def assert_identical(out, ref):
    """Same part files, byte for byte and as tables (exact data, schema, metadata); no others."""
    assert parts(out) == parts(ref) and parts(ref)
    for name in parts(ref):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
        table, expected = pq.read_table(out / name), pq.read_table(ref / name)
        assert table.schema.equals(expected.schema, check_metadata=True)
        # Table.equals treats NaN (undefined floats) as unequal: compare through pandas.
        pd.testing.assert_frame_equal(table.to_pandas(), expected.to_pandas(), check_exact=True)
    assert (out / "_spec.toml").read_bytes() == (ref / "_spec.toml").read_bytes()
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in ref.iterdir())


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted local run of RAW with the fake evaluate."""
    return local_run(tmp_path_factory.mktemp("reference") / "out")


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes; they must import this module's fakes."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster_:
        with distributed.Client(cluster_, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=TIMEOUT)
            found = client.run(lambda: __import__("test_dask_backend").__name__)
            assert set(found.values()) == {"test_dask_backend"}
        yield cluster_


@pytest.fixture
def client(cluster):
    with distributed.Client(cluster, set_as_default=False) as client_:
        yield client_


def no_kernel(*args, **kwargs):
    raise AssertionError("bad input must be refused before any case is evaluated")


def free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


# --- the scheduler argument -----------------------------------------------------------------

@pytest.mark.parametrize(("text", "expected"), [
    ("tcp://10.0.0.5:8786", ("address", "tcp://10.0.0.5:8786")),
    ("node17.cluster:8786", ("address", "tcp://node17.cluster:8786")),
    (" tls://scheduler.example.org:8786 ", ("address", "tls://scheduler.example.org:8786")),
    ("tcp://[::1]:8786", ("address", "tcp://[::1]:8786")),
    ("local:1", ("local", (1, 8))),
    ("local:3", ("local", (3, 2))),
    ("local:8", ("local", (8, 1))),
])
def test_parse_scheduler(text, expected):
    assert parse_scheduler(text, cores=8) == expected


@pytest.mark.parametrize("text", ["local:0", "local:abc", "local:", "local:-1", "local:9",
                                  "local", "tcp://host", "http://host:80", "tcp://host:0",
                                  "tcp://host:99999", "tcp://:8786", "", "host"])
def test_parse_scheduler_refuses(text):
    with pytest.raises(ValueError, match=r"^scheduler: "):
        parse_scheduler(text, cores=8)


@pytest.mark.parametrize(("argv", "message"), [
    (["--scheduler", "local:0"], "--scheduler: local:N needs 1 <= N"),
    (["--scheduler", "local:abc"], "--scheduler: expected local:N"),
    (["--scheduler", "tcp//host:8786"], "--scheduler: expected a scheduler address"),
    (["--scheduler", "tcp://host"], "--scheduler: expected a scheduler address"),
    (["--scheduler", "local:1", "--threads", "0"], "--threads: must be an integer >= 1"),
])
def test_cli_bad_scheduler_exits_2_before_any_work(tmp_path, monkeypatch, capsys, argv,
                                                   message):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(evaluation, "evaluate_chunk", no_kernel)
    (tmp_path / "study.toml").write_text(STUDY_TOML)
    with pytest.raises(SystemExit) as info:
        main(["run", "study.toml", *argv])
    assert info.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "results").exists()


def test_unreachable_scheduler_fails_fast(tmp_path, monkeypatch, capsys):
    address = f"tcp://127.0.0.1:{free_port()}"
    start = time.monotonic()
    with pytest.raises(ConnectionError, match=r"^scheduler: cannot connect to tcp://127"):
        dask_run(tmp_path / "out", address, connect_timeout=1.0, evaluate=no_kernel)
    assert time.monotonic() - start < 20 and not (tmp_path / "out").exists()

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(dask_backend, "CONNECT_TIMEOUT", 1.0)
    (tmp_path / "study.toml").write_text(STUDY_TOML)
    assert main(["run", "study.toml", "--scheduler", address, "--no-progress"]) == 1
    assert f"--scheduler: cannot connect to {address} within 1 s" in capsys.readouterr().err
    assert not (tmp_path / "results").exists()


def test_bad_arguments_of_run_dask(tmp_path):
    for kwargs, message in [({"scheduler": "local:0"}, "scheduler: local:N"),
                            ({"scheduler": 3}, "scheduler: expected"),
                            ({"scheduler": "local:1", "threads": 0}, "threads: must be"),
                            ({"scheduler": "local:1", "retries": -1}, "retries: must be")]:
        with pytest.raises(ValueError, match=message):
            dask_run(tmp_path / "out", evaluate=no_kernel, **kwargs)
    assert not (tmp_path / "out").exists()


# --- runs on the shared two-worker cluster --------------------------------------------------

def test_same_dataset_as_a_local_run(cluster, reference, tmp_path):
    evaluate, markers = recorder(tmp_path)
    out = dask_run(tmp_path / "out", cluster.scheduler_address, evaluate=evaluate)
    assert out == (tmp_path / "out").absolute()
    assert_identical(out, reference)
    attempts = starts(markers)
    assert [first for first, _, _ in attempts] == [0, 10, 20, 30, 40]  # each chunk once
    assert {threads for _, _, threads in attempts} == {"1"}  # the workers' thread count
    assert os.getpid() not in {pid for _, pid, _ in attempts}  # run by the workers


def test_threads_are_capped_at_the_worker_threads(client, reference, tmp_path):
    assert client.submit(worker_threads, None, pure=False).result(TIMEOUT) == 1
    assert client.submit(worker_threads, 8, pure=False).result(TIMEOUT) == 1
    import numba

    assert worker_threads() == numba.config.NUMBA_NUM_THREADS  # outside a worker
    assert worker_threads(1) == 1
    evaluate, markers = recorder(tmp_path)
    dask_run(tmp_path / "out", client, evaluate=evaluate, threads=8)
    assert {threads for _, _, threads in starts(markers)} == {"1"}
    assert_identical(tmp_path / "out", reference)
    assert client.status == "running"  # a client passed in is left open


def test_resume_submits_only_the_remaining_chunks(cluster, reference, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        local_run(out, evaluate=InterruptOnCall(2))
    assert parts(out) == ["part-000000.parquet", "part-000004.parquet"]  # run order 0, 4, ...
    evaluate, markers = recorder(tmp_path)
    dask_run(out, cluster, evaluate=evaluate)  # a cluster object: not closed
    assert [first for first, _, _ in starts(markers)] == [10, 20, 30]
    assert_identical(out, reference)
    dask_run(out, cluster, evaluate=evaluate)  # complete: nothing is submitted
    assert len(starts(markers)) == 3


def test_ctrl_c_cancels_the_chunks_in_flight(client, reference, tmp_path, monkeypatch,
                                             capsys):
    write_chunk = sink.write_chunk
    written = []

    def interrupted_write(out, spec, chunk, frame):
        if len(written) == 1:
            raise KeyboardInterrupt  # Ctrl-C while the client waits for or writes results
        written.append(chunk)
        return write_chunk(out, spec, chunk, frame)

    monkeypatch.setattr(sink, "write_chunk", interrupted_write)
    out = tmp_path / "out"
    evaluate, _ = recorder(tmp_path, delay=0.2)
    with pytest.raises(KeyboardInterrupt):
        dask_run(out, client.scheduler.address, evaluate=evaluate)
    assert parts(out) == [sink.part_name(written[0])]
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    assert "Run the same command again to resume" in capsys.readouterr().err
    deadline = time.monotonic() + TIMEOUT  # the run's tasks leave the scheduler
    while client.run_on_scheduler(_chunk_tasks) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert client.run_on_scheduler(_chunk_tasks) == []

    monkeypatch.setattr(sink, "write_chunk", write_chunk)
    dask_run(out, client.scheduler.address, evaluate=fake_evaluate)
    assert_identical(out, reference)


def _chunk_tasks(dask_scheduler):
    return [str(key) for key in dask_scheduler.tasks if "softparticles-chunk" in str(key)]


def test_an_evaluate_error_stops_the_run_and_retries_help(cluster, reference, tmp_path,
                                                          capsys):
    out = tmp_path / "out"
    evaluate, markers = recorder(tmp_path, fail_on=20)
    with pytest.raises(ValueError, match="evaluate failed on the chunk starting at case 20"):
        dask_run(out, cluster.scheduler_address, evaluate=evaluate, retries=0)
    assert "failed: ValueError" in capsys.readouterr().err
    assert "part-000002.parquet" not in parts(out)
    spec = read_spec(RAW)[0]
    assert all(sink.part_is_valid(out / name, spec, int(name[5:11])) for name in parts(out))

    evaluate, markers = recorder(tmp_path, "retried", fail_on=20, fail_once=True)
    dask_run(out, cluster.scheduler_address, evaluate=evaluate, retries=1)
    assert [first for first, _, _ in starts(markers)].count(20) == 2  # failed, then retried
    assert_identical(out, reference)


def test_real_kernel_gives_the_same_dataset(cluster, tmp_path):
    ref = local_run(tmp_path / "local", raw=REAL, evaluate=None)  # also warms numba's cache
    out = dask_run(tmp_path / "dask", cluster.scheduler_address, raw=REAL)
    assert_identical(out, ref)
    assert len(sink.load(out)) == 24 and set(sink.load(out).status) == {"ok"}


def test_cli_run_on_a_scheduler(cluster, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(evaluation, "evaluate_chunk", fake_evaluate)  # looked up on the client
    (tmp_path / "study.toml").write_text(STUDY_TOML)
    assert main(["run", "study.toml", "--out", "local", "--no-progress"]) == 0
    assert main(["run", "study.toml", "--scheduler", cluster.scheduler_address,
                 "--threads", "1", "--no-progress"]) == 0
    assert "48 cases in" in capsys.readouterr().out
    assert_identical(tmp_path / "results", tmp_path / "local")


def test_run_study_with_a_scheduler(cluster, reference, tmp_path, monkeypatch):
    monkeypatch.setattr(evaluation, "evaluate_chunk", fake_evaluate)
    out = softparticles.run_study(RAW, tmp_path / "out", scheduler=cluster.scheduler_address,
                                  progress=False)
    assert_identical(out, reference)


# --- clusters of their own ------------------------------------------------------------------

def test_cli_local_cluster(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    evaluate, markers = recorder(tmp_path)
    monkeypatch.setattr(evaluation, "evaluate_chunk", evaluate)
    (tmp_path / "study.toml").write_text(STUDY_TOML)
    assert main(["run", "study.toml", "--scheduler", "local:1", "--no-progress"]) == 0
    assert "48 cases in" in capsys.readouterr().out
    attempts = starts(markers)
    assert [first for first, _, _ in attempts] == [0, 16, 32]
    # One worker process with all cores as threads; each chunk uses all of them.
    cores = dask_backend.usable_cores()
    assert {threads for _, _, threads in attempts} == {str(min(cores, worker_threads()))}
    assert len({pid for _, pid, _ in attempts}) == 1


@pytest.mark.slow
def test_a_killed_worker_loses_no_chunk(tmp_path, monkeypatch):
    raw = {**RAW, "output": {"chunk_size": 4}}  # 12 chunks
    ref = local_run(tmp_path / "local", raw=raw)
    evaluate, markers = recorder(tmp_path, delay=0.3, hang_on=8)  # chunk 2 hangs at first
    writes = []
    write_chunk = sink.write_chunk

    def counting_write(out, spec, chunk, frame):
        writes.append(chunk)
        return write_chunk(out, spec, chunk, frame)

    monkeypatch.setattr(sink, "write_chunk", counting_write)
    killed, errors = [], []

    def kill_the_hanging_worker():
        try:
            deadline = time.monotonic() + TIMEOUT
            while time.monotonic() < deadline:
                hanging = [pid for first, pid, _ in starts(markers) if first == 8]
                if writes and hanging:  # results arrive and chunk 2 runs
                    os.kill(hanging[0], signal.SIGKILL)
                    killed.append(hanging[0])
                    return
                time.sleep(0.02)
            raise TimeoutError("chunk 2 never started")
        except Exception as exc:  # reported by the test thread
            errors.append(exc)

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        killer = threading.Thread(target=kill_the_hanging_worker, daemon=True)
        killer.start()
        out = dask_run(tmp_path / "dask", cluster.scheduler_address, raw=raw,
                       evaluate=evaluate)
        killer.join(TIMEOUT)
    assert not errors and len(killed) == 1
    chunk2 = [pid for first, pid, _ in starts(markers) if first == 8]
    assert len(chunk2) == 2 and chunk2[0] != chunk2[1] and killed[0] in chunk2
    assert not (markers / f"end-000008-{killed[0]}").exists()  # killed mid-chunk ...
    assert sorted(writes) == list(range(12))  # ... re-run elsewhere; every chunk written once
    assert_identical(out, ref)


def test_refine_studies_are_refused_before_any_work(tmp_path):
    from softparticles.backends.dask import run_dask
    from softparticles.study.spec import validate

    spec = validate({"study": {"name": "r", "dim": 2},
                     "parameters": {"G": {"log": [0.01, 1.0], "n": 3},
                                    "aspect_b": {"linear": [0.5, 1.0], "n": 3}},
                     "sampling": {"method": "refine", "axes": ["G", "aspect_b"],
                                  "max_depth": 1}})
    with pytest.raises(ValueError, match=r"^sampling\.method: 'refine' studies run on the local"):
        run_dask(spec, tmp_path / "out", scheduler="local:1")
    assert not (tmp_path / "out").exists()
