"""Backends: who runs the chunks of a study.

* :mod:`.local` -- this process, one chunk after another, numba threads inside each chunk.

A backend only combines pieces that any other backend (e.g. a Dask one) reuses as they are:
:func:`softparticles.study.sampling.layout` and :func:`~softparticles.study.sampling.chunk_cases`
(the cases of chunk k, from the spec alone), :func:`softparticles.study.sink.prepare`,
:func:`~softparticles.study.sink.remaining_chunks` and :func:`~softparticles.study.sink.write_chunk`
(atomic, so concurrent writers of different chunks are safe), and an ``evaluate`` function with
the signature of :func:`softparticles.engine.evaluate_chunk`.
"""

from __future__ import annotations

from .local import run_local

__all__ = ["run_local"]
