"""The compilation policy of ``softparticles._jit``: kernels compiled without reference counting.

A kernel compiled with ``_nrt=False`` must not allocate, and must never return an array (its
caller would release a reference the kernel never took, and free memory still in use).
"""

from __future__ import annotations

import importlib
import pkgutil

import numba
import numpy as np
import pytest
from numba.core import types
from numba.core.registry import CPUDispatcher

import softparticles.kernels
from softparticles import _jit

pytestmark = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="inspects compiled code")

# The kernels that allocate (workspace constructors, per-case drivers, entry points).
ALLOCATING = {
    "batch": {"new_case_scratch", "_new_case_arrays", "_run_batch_2d",
              "_run_batch_3d", "_run_batch_2d_dopri5", "_run_batch_3d_dopri5"},
    "dopri5": {"new_controller"},
    "model": {"new_workspace"},
    "rosenbrock": {"new_rosenbrock_workspace", "new_rodas_controller"},
    "tracking": {"new_tracking_workspace"},
    "trajectory": {"_integrate_trajectory", "_trajectory_2d", "_trajectory_3d"},
}


def _kernel_dispatchers():
    """``(module short name, function name, dispatcher)`` of every kernel in the package."""
    found = []
    for info in pkgutil.iter_modules(softparticles.kernels.__path__):
        module = importlib.import_module(f"softparticles.kernels.{info.name}")
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__:
                found.append((info.name, name, value))
    return found


def test_only_the_allocating_kernels_keep_reference_counting():
    kernels = _kernel_dispatchers()
    assert len(kernels) > 80
    for module, name, dispatcher in kernels:
        counted = dispatcher.targetoptions.get("_nrt") is not False
        assert counted == (name in ALLOCATING.get(module, ())), f"{module}.{name}"


def test_returning_an_array_is_refused_at_compile_time():
    @_jit.jit
    def scaled_in_place(a):
        a[0] *= 2.0
        return a

    @_jit.jit
    def first_and_all(a):
        return a[0], a

    a = np.arange(4.0)
    for kernel in (scaled_in_place, first_and_all):
        with pytest.raises(TypeError, match="allocates=True"):
            kernel(a)
    assert a[0] == 0.0  # refused before it ran


def test_scalar_and_tuple_returns_compile():
    @_jit.jit
    def ends(a):
        return a[0], a[a.shape[0] - 1]

    assert ends(np.arange(4.0)) == (0.0, 3.0)
    assert _jit.holds_array(types.Tuple((types.float64, types.float64[:])))
    assert not _jit.holds_array(types.UniTuple(types.float64, 3))


def test_a_kernel_without_reference_counting_cannot_allocate():
    @_jit.jit
    def total_of_new(n):
        return np.empty(n).sum()

    with pytest.raises(numba.core.errors.TypingError):
        total_of_new(3)


def test_an_allocating_kernel_may_return_new_arrays():
    @_jit.jit(allocates=True)
    def ramp(n):
        return np.arange(n) * 1.0

    assert ramp(3).tolist() == [0.0, 1.0, 2.0]
