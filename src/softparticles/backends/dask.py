"""Dask backend: the remaining chunks of a study as tasks on a ``dask.distributed`` cluster.

The client (this process) does everything the local runner does except evaluating chunks:
it validates, calls :func:`softparticles.study.sink.prepare` once, submits one task per chunk
of :func:`~softparticles.study.sink.remaining_chunks`, and writes each result with
:func:`~softparticles.study.sink.write_chunk` (atomic) as it arrives. So the client is the
only writer and the workers need no access to the output directory; the dataset is the same,
byte for byte, as a local run of the same spec.

A task gets the spec and a chunk index, builds the chunk's cases itself
(:func:`softparticles.study.sampling.chunk_cases`), evaluates them and returns the result
frame. On a worker, one chunk runs at a time per process (a process-wide lock) with as many
numba threads as the worker has threads, so worker processes x numba threads never exceed
the cores the workers were given; the worker's other task slots wait for the lock.

Faults: a chunk on a worker that dies is run again elsewhere by the scheduler (up to
``distributed.scheduler.allowed-failures`` times, then it fails with ``KilledWorker``); an
exception raised by ``evaluate`` is retried ``retries`` times. Every chunk has exactly one
future, so its part file is written once. Chunks are submitted in a window of about
:data:`IN_FLIGHT_PER_THREAD` per worker thread, so a study of any size keeps the scheduler's
and the client's memory small, and Ctrl-C cancels little work.

Nothing here imports ``distributed`` at module level: :func:`parse_scheduler` also works
without it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import re
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np

from ..study import evaluate as evaluation
from ..study import sampling, sink
from ..study.progress import Progress
from ..study.spec import to_toml

#: Seconds to wait for a scheduler before giving up (``connect_timeout``).
CONNECT_TIMEOUT = 5.0
#: Retries of a chunk whose ``evaluate`` raised (worker deaths are handled by the scheduler).
RETRIES = 2
#: Chunks submitted ahead per worker thread, and at least this many in all.
IN_FLIGHT_PER_THREAD = 2
MIN_IN_FLIGHT = 4
#: Address schemes of ``dask.distributed`` accepted by :func:`parse_scheduler`.
SCHEMES = ("tcp", "tls", "ucx", "ws", "wss")

_ADDRESS = re.compile(r"(?:(?P<scheme>[a-z][a-z0-9+.-]*)://)?"
                      r"(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>\d+)")
_LOCAL = re.compile(r"local:(?P<n>.*)")
#: One chunk at a time per worker process: bounds the numba threads and keeps any numba
#: threading layer (the ``workqueue`` one is not thread-safe) away from concurrent launches.
_CHUNK_LOCK = threading.Lock()


def usable_cores() -> int:
    """Number of cores this process may run on (its CPU affinity where known)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def parse_scheduler(scheduler: str, cores: int | None = None) -> tuple[str, object]:
    """Check a scheduler string and say what it asks for.

    Parameters
    ----------
    scheduler : str
        ``tcp://HOST:PORT`` (also ``tls``, ``ucx``, ``ws``, ``wss``; ``HOST:PORT`` means
        ``tcp``), or ``local:N`` for a ``LocalCluster`` of N worker processes on this machine.
    cores : int, optional
        Cores of this machine (:func:`usable_cores` by default): ``local:N`` must have
        ``1 <= N <= cores``.

    Returns
    -------
    tuple
        ``("address", "tcp://HOST:PORT")`` or ``("local", (N, threads_per_worker))`` with
        ``threads_per_worker = cores // N``, so that N x threads never exceeds the cores.

    Raises
    ------
    ValueError
        The message starts with ``scheduler:``.
    """
    if not isinstance(scheduler, str):
        raise ValueError(f"scheduler: expected a string, a distributed.Client or a cluster "
                         f"object, got {type(scheduler).__name__}")
    text = scheduler.strip()
    local = _LOCAL.fullmatch(text)
    if local:
        cores = usable_cores() if cores is None else cores
        if not local.group("n").isdigit():
            raise ValueError(f"scheduler: expected local:N with N the number of worker "
                             f"processes (an integer from 1 to {cores}), got {scheduler!r}")
        n = int(local.group("n"))
        if not 1 <= n <= cores:
            raise ValueError(f"scheduler: local:N needs 1 <= N <= {cores} (the cores of this "
                             f"machine, so that workers x threads fit them), got {scheduler!r}")
        return "local", (n, cores // n)
    address = _ADDRESS.fullmatch(text)
    scheme = address and (address.group("scheme") or "tcp")
    if not address or scheme not in SCHEMES or not 1 <= int(address.group("port")) <= 65535:
        raise ValueError(f"scheduler: expected a scheduler address such as tcp://HOST:8786 "
                         f"(scheme {', '.join(SCHEMES)}; port 1..65535) or local:N, "
                         f"got {scheduler!r}")
    return "address", f"{scheme}://{address.group('host')}:{int(address.group('port'))}"


def validate_threads(threads) -> int | None:
    """``None``, or an integer >= 1 (checked against each worker's own limits when it runs)."""
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"threads: must be an integer >= 1, got {threads!r}")
    return int(threads)


def run_dask(spec: dict, out, *, scheduler, spec_text: str | None = None,
             threads: int | None = None, overwrite: bool = False, progress: bool = True,
             evaluate=None, retries: int = RETRIES,
             connect_timeout: float | None = None) -> Path:
    """Run the chunks of a validated spec that are not on disk yet on a Dask cluster.

    Parameters
    ----------
    spec : dict
        Validated spec (:func:`softparticles.study.spec.read_spec`).
    out : str or os.PathLike
        Output directory, on the client's file system (the workers never touch it).
    scheduler : str, distributed.Client or cluster
        ``"tcp://HOST:8786"`` (an existing scheduler; see :func:`parse_scheduler`),
        ``"local:N"`` (a ``LocalCluster`` of N worker processes with ``cores // N`` threads
        each, started and closed here), a cluster object with a ``scheduler_address`` (e.g.
        ``dask_jobqueue.SLURMCluster``; not closed here) or a connected
        ``distributed.Client`` (used as it is, not closed).
    spec_text : str, optional
        Text stored as ``_spec.toml`` (the study file); a TOML rendering of ``spec`` if None.
    threads : int, optional
        numba threads per chunk, at most the worker's thread count and its
        ``NUMBA_NUM_THREADS``; by default the worker's thread count. Results do not depend on
        it.
    overwrite : bool
        Replace a study already in ``out``.
    progress : bool
        Report progress on stderr after each chunk is written
        (:class:`softparticles.study.progress.Progress`).
    evaluate : callable, optional
        ``evaluate(cases, dim, integration, classification, threads) -> DataFrame``, run on
        the workers, so it must be importable there (or picklable by value);
        :func:`softparticles.study.evaluate.evaluate_chunk` (looked up at call time) by default.
    retries : int
        Times a chunk is run again after ``evaluate`` raised.
    connect_timeout : float, optional
        Seconds to wait for the scheduler; :data:`CONNECT_TIMEOUT` by default.

    Returns
    -------
    pathlib.Path
        The absolute output directory.

    Raises
    ------
    ValueError
        Before any work: a bad ``scheduler`` or ``threads`` (the message starts with the
        argument's name), or an output directory holding another study.
    ConnectionError
        The scheduler did not answer within ``connect_timeout`` (nothing written).
    KeyboardInterrupt
        On Ctrl-C, after cancelling the chunks in flight; the written ones are safe.
    """
    out = Path(out).absolute()
    if spec["sampling"]["method"] == "refine":
        # Levels depend on each other's results; the level loop lives in the local backend.
        raise ValueError("sampling.method: 'refine' studies run on the local backend only "
                         "(leave out --scheduler)")
    threads = validate_threads(threads)
    target = _target(scheduler)
    if isinstance(retries, bool) or not isinstance(retries, (int, np.integer)) or retries < 0:
        raise ValueError(f"retries: must be an integer >= 0, got {retries!r}")
    if evaluate is None:
        evaluate = evaluation.evaluate_chunk  # pickled by reference: workers import it
    sink.check_target(out, spec, overwrite)  # refuse another study before starting anything
    timeout = CONNECT_TIMEOUT if connect_timeout is None else float(connect_timeout)
    with _connect(target, timeout) as client, sink.writer_lock(out):
        prepared = sink.prepare(out, spec, to_toml(spec) if spec_text is None else spec_text,
                                overwrite)
        for line in prepared.messages(out):
            print(line, file=sys.stderr)
        lay = sampling.layout(spec)
        todo = sink.remaining_chunks(out, spec)
        todo_cases = todo.n_cases(lay)
        if todo and not client.nthreads():
            print(f"no Dask workers are connected to {client.scheduler.address} yet: the "
                  "chunks wait until workers join (dask worker ADDRESS)", file=sys.stderr)

        try:
            with Progress(lay.n_cases, lay.n_cases - todo_cases, spec["study"]["name"],
                          progress) as report:
                _run_chunks(client, spec, out, lay, todo, threads, evaluate, retries, report)
        except KeyboardInterrupt:
            sink.finish(out, spec)
            print(f"\ninterrupted: {len(sink.part_files(out))} of {lay.n_chunks} chunks are "
                  f"safely in {out}; the chunks in progress on the cluster were cancelled. Run "
                  "the same command again to resume.", file=sys.stderr)
            raise
        except Exception as exc:
            sink.finish(out, spec)
            print(f"\nfailed: {type(exc).__name__}: {exc}\n{len(sink.part_files(out))} of "
                  f"{lay.n_chunks} chunks are safely in {out}; fix the cause and run the same "
                  "command again to resume.", file=sys.stderr)
            raise
        sink.finish(out, spec)
    return out


def _target(scheduler) -> tuple[str, object]:
    """``parse_scheduler`` for strings; ``("client", c)`` or ``("cluster", c)`` for objects."""
    if isinstance(scheduler, str):
        return parse_scheduler(scheduler)
    kind = type(scheduler).__name__
    if kind == "Client" or hasattr(scheduler, "submit"):
        return "client", scheduler
    if hasattr(scheduler, "scheduler_address"):
        return "cluster", scheduler
    raise ValueError(f"scheduler: expected an address string such as tcp://HOST:8786, "
                     f"local:N, a distributed.Client or a cluster object, got {kind}")


@contextlib.contextmanager
def _connect(target: tuple[str, object], timeout: float):
    """A connected client for ``target``; closes what it started (client, then cluster)."""
    kind, value = target
    if kind == "client":
        yield value
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ImportError("the Dask backend needs dask.distributed: pip install "
                          "'softparticles[dask]'") from None
    cluster = None
    try:
        if kind == "local":
            n_workers, threads_per_worker = value
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker,
                                   processes=True, dashboard_address=":0")
            value = cluster
        address = getattr(value, "scheduler_address", value)
        try:
            client = Client(value, timeout=timeout, set_as_default=False)
        except (OSError, asyncio.TimeoutError) as exc:
            raise ConnectionError(f"scheduler: cannot connect to {address} within "
                                  f"{timeout:g} s ({exc})") from None
        try:
            yield client
        finally:
            _quiet_close(client)
    finally:
        if cluster is not None:
            _quiet_close(cluster)


def _quiet_close(closable) -> None:
    """Close a client or cluster without the shutdown chatter of workers still busy."""
    logger = logging.getLogger("distributed")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        closable.close()
    finally:
        logger.setLevel(level)


class _Window:
    """How many chunks to keep in flight: per worker thread, re-read at most once a second."""

    def __init__(self, client):
        self.client = client
        self.checked = -np.inf
        self.limit = MIN_IN_FLIGHT

    def size(self) -> int:
        now = time.monotonic()
        if now - self.checked > 1.0:
            self.checked = now
            threads = sum(self.client.nthreads().values())
            self.limit = max(MIN_IN_FLIGHT, IN_FLIGHT_PER_THREAD * threads)
        return self.limit


def _run_chunks(client, spec, out, lay, todo, threads, evaluate, retries, report) -> None:
    """Submit the chunks of ``todo`` in a window and write each result as it arrives."""
    from distributed import as_completed

    prefix = f"softparticles-chunk-{uuid.uuid4().hex[:8]}"  # fresh keys: never mix runs
    queue = iter(sink.run_order(todo, lay.n_chunks))  # a coarse preview first
    futures = {}  # future -> chunk, for the chunks in flight
    done = as_completed(loop=client.loop)
    window = _Window(client)

    def refill():
        while len(futures) < window.size():
            chunk = next(queue, None)
            if chunk is None:
                return
            future = client.submit(_run_chunk, spec, chunk, threads, evaluate,
                                   key=(prefix, chunk), retries=retries)
            futures[future] = chunk
            done.add(future)

    try:
        refill()
        for future in done:
            chunk = futures.pop(future)
            if future.cancelled():
                raise RuntimeError(f"chunk {chunk} was cancelled on the cluster (scheduler "
                                   "lost or restarted?)")
            frame = future.result()  # raises the task's exception (or KilledWorker)
            future.release()
            sink.write_chunk(out, spec, chunk, frame)
            report.update(len(frame))
            del frame
            refill()
    finally:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel(list(futures), force=True)


def worker_threads(threads: int | None = None) -> int:
    """The numba threads for a chunk on this worker: ``threads`` capped at its thread count.

    Outside a Dask worker the cap is ``numba.config.NUMBA_NUM_THREADS``.
    """
    import numba

    limit = numba.config.NUMBA_NUM_THREADS
    try:
        from distributed import get_worker

        nthreads = get_worker().state.nthreads
    except (ImportError, ValueError):
        nthreads = limit
    n = nthreads if threads is None else min(threads, nthreads)
    return max(1, min(n, limit))


def _run_chunk(spec: dict, chunk: int, threads: int | None, evaluate):
    """The task: build chunk ``chunk``'s cases and evaluate them (on a worker)."""
    cases = sampling.chunk_cases(spec, chunk)
    n_threads = worker_threads(threads)
    with _CHUNK_LOCK:
        return evaluation.call_evaluate(evaluate, spec, cases, n_threads)
