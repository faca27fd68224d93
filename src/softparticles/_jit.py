"""The one place where numba compilation options are set.

Every kernel in the package is decorated with :func:`jit` (or :func:`jit_parallel`), so cache,
fastmath and error-model policy is decided here and nowhere else.

* ``cache=True``: compiled machine code is stored in ``__pycache__`` next to each module, so a
  second process starts without recompiling. Clear it with ``softparticles cache-clear`` (or
  delete the ``__pycache__/*.nbi``/``*.nbc`` files); set ``NUMBA_CACHE_DIR`` to move it.
* ``fastmath``: a set of LLVM flags that allows contraction and reassociation but keeps
  ``nnan``/``ninf`` off, so NaN and inf checks in the kernels (status ``non_finite``) keep working.
* ``error_model="numpy"``: division by zero yields inf/NaN instead of raising inside a compiled
  loop; the kernels report such states through their status code.
"""

from __future__ import annotations

import numba

FASTMATH = frozenset({"nsz", "arcp", "contract", "afn", "reassoc"})

_OPTIONS = {"cache": True, "fastmath": set(FASTMATH), "error_model": "numpy", "nogil": True}


def jit(func=None, **overrides):
    """Compile ``func`` with the project-wide options (usable with or without arguments)."""
    options = {**_OPTIONS, **overrides}
    if func is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(func)


def jit_parallel(func=None, **overrides):
    """Like :func:`jit` with ``parallel=True``, for the ``prange`` batch kernels."""
    return jit(func, parallel=True, **overrides)
