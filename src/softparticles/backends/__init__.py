"""Backends: who runs the chunks of a study.

* :mod:`.local` -- this process, one chunk after another, numba threads inside each chunk;
* :mod:`.dask` -- the workers of a ``dask.distributed`` cluster (an existing scheduler, a
  ``dask-jobqueue`` cluster or a ``LocalCluster``), one task per chunk; the client writes the
  part files (see ``docs/distributed.md``). Needs the ``dask`` extra; imported on first use.

A backend only combines pieces that any other backend reuses as they are:
:func:`softparticles.study.sampling.layout` and :func:`~softparticles.study.sampling.chunk_cases`
(the cases of chunk k, from the spec alone), :func:`softparticles.study.sink.prepare`,
:func:`~softparticles.study.sink.remaining_chunks` and :func:`~softparticles.study.sink.write_chunk`
(atomic, so concurrent writers of different chunks are safe), and an ``evaluate`` function with
the signature of :func:`softparticles.study.evaluate.evaluate_chunk`, called through
:func:`~softparticles.study.evaluate.call_evaluate`.
"""

from __future__ import annotations

from .local import run_local

__all__ = ["run_dask", "run_local"]


def __getattr__(name):
    # Lazy: ``import softparticles.backends`` must not need (or import) dask.distributed.
    if name == "run_dask":
        from .dask import run_dask

        return run_dask
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
