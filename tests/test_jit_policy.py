"""The compilation policy of ``softparticles._jit``: kernels compiled without reference counting.

A kernel compiled with ``_nrt=False`` must not allocate, and must never return an array (its
caller would release a reference the kernel never took, and free memory still in use).
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import subprocess
import sys
import textwrap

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
    "batch": {"_new_case_arrays"},
    "dopri5": {"new_controller"},
    "model": {"new_workspace"},
    "rosenbrock": {"new_rosenbrock_workspace", "new_rodas_controller"},
    "tracking": {"new_tracking_workspace"},
    "trajectory": {"_integrate_trajectory"},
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
    # The batch engine's entry points are made on first use: the prange loop and the per-case
    # kernels, which allocate each case's scratch, keep it; integrate_case does not.
    from softparticles.kernels.batch import case_kernel, integrate_case, parallel_runner
    from softparticles.kernels.dopri5 import STEPPER_DOP853

    for entry in (parallel_runner(), case_kernel(2, STEPPER_DOP853)):
        assert entry.targetoptions.get("_nrt") is not False
    assert integrate_case.targetoptions.get("_nrt") is False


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


@pytest.mark.slow
def test_a_literal_dimension_compiles_only_that_dimensions_right_hand_side(tmp_path):
    # In a fresh process with an empty cache: a kernel calling rhs(2, ...) must not type and
    # compile rhs_3d (and its shape-tensor and eigen-solver callees); one with rhs(3, ...)
    # not rhs_2d.
    child = textwrap.dedent("""
        import numba
        import numpy as np
        from softparticles.kernels.model import new_workspace, rhs, rhs_2d, rhs_3d

        @numba.njit
        def plane(y, dydt, l0, ws):
            rhs(2, y, dydt, l0, 5.0, 0, ws)

        @numba.njit
        def space(y, dydt, l0, ws):
            rhs(3, y, dydt, l0, 5.0, 0, ws)

        l0 = np.zeros((3, 3))
        l0[0, 1] = 1.0
        plane(np.zeros(6), np.zeros(6), l0, new_workspace())
        print(len(rhs_2d.signatures), len(rhs_3d.signatures))
        space(np.zeros(12), np.zeros(12), l0, new_workspace())
        print(len(rhs_2d.signatures), len(rhs_3d.signatures))
    """)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", child], env=env, capture_output=True,
                          text=True, timeout=600, check=True)
    assert proc.stdout.split() == ["1", "0", "1", "1"]


@pytest.mark.slow
def test_a_literal_stepper_compiles_only_that_steppers_code(tmp_path):
    # In a fresh process with an empty cache: a kernel stepping with a literal STEPPER_DOP853
    # must not type and compile RODAS4's LU solver or DOPRI5's dense output, and its
    # extend_dense must compile DOP853's extension; with STEPPER_RODAS4, extend_dense is a
    # no-op that compiles nothing, and the LU solver is compiled.
    child = textwrap.dedent("""
        import numba
        import numpy as np
        from softparticles.kernels.dense import N_DENSE
        from softparticles.kernels.dop853 import N_STAGES_EXTENDED, dop853_dense, hermite_dense
        from softparticles.kernels.dopri5 import (
            STEPPER_DOP853, STEPPER_RODAS4, dopri5_dense, new_controller)
        from softparticles.kernels.model import new_workspace
        from softparticles.kernels.rosenbrock import (
            lu_factor_small, new_rodas_controller, new_rosenbrock_workspace)
        from softparticles.kernels.steppers import attempt_stepper, extend_dense

        def make(stepper):
            @numba.njit
            def step(y, l0, k, dense, counts):
                n = y.shape[0]
                control, _ = new_controller()
                f_cur = np.zeros(n)
                f_new = np.zeros(n)
                y_new = np.zeros(n)
                y_tmp = np.zeros(n)
                ws = new_workspace()
                code, h, h_next, last = attempt_stepper(
                    stepper, 2, l0, 5.0, 0, ws, y, f_cur, k, new_rosenbrock_workspace(n), y_new,
                    y_tmp, f_new, dense, 0.0, 1.0, 0.1, np.inf, 0.0, 1e-6, 1e-9, control,
                    new_rodas_controller(), counts)
                return extend_dense(stepper, 2, l0, 5.0, 0, ws, y, y_new, h, k, y_tmp, f_new,
                                    dense, counts)
            return step

        def compiled():
            return [len(f.signatures) for f in
                    (hermite_dense, dop853_dense, lu_factor_small, dopri5_dense)]

        l0 = np.zeros((3, 3))
        l0[0, 1] = 1.0
        y = np.array([0.1, -0.1, 0.05, 0.0, 0.0, 0.0])
        args = (y, l0, np.zeros((N_STAGES_EXTENDED, 6)), np.zeros((N_DENSE, 6)),
                np.zeros(3, dtype=np.int64))
        print(make(STEPPER_DOP853)(*args), *compiled())
        print(make(STEPPER_RODAS4)(*args), *compiled())
    """)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", child], env=env, capture_output=True,
                          text=True, timeout=600, check=True)
    assert proc.stdout.split() == ["True", "1", "1", "0", "0",
                                   "False", "1", "1", "1", "0"]


def test_call_with_literals_calls_the_literal_specialisation_directly():
    @_jit.jit
    def scaled(k, x):
        numba.literally(k)
        return k * x

    assert _jit.call_with_literals(scaled, (3, 2.0), (0,)) == 6.0
    assert [str(sig[0]) for sig in scaled.signatures] == ["Literal[int](3)"]
    key = (scaled, (types.literal(3), types.float64))
    entry = _jit._SPECIALISATIONS[key]
    assert entry(3, 2.5) == 7.5
    # Later calls bypass the dispatcher: a replaced entry point is what runs.
    _jit._SPECIALISATIONS[key] = lambda k, x: "direct"
    try:
        assert _jit.call_with_literals(scaled, (3, 1.0), (0,)) == "direct"
    finally:
        del _jit._SPECIALISATIONS[key]
    assert _jit.call_with_literals(scaled, (4, 1.0), (0,)) == 4.0


def test_simulate_and_the_batch_engine_reach_their_kernels_directly():
    # After its first call, simulate calls the literal specialisation's entry point, not the
    # dispatcher (whose failed non-literal typing costs about 12 ms per call). The batch engine
    # has no literal arguments: one prange loop, compiled for one signature, calls the per-case
    # kernel of each (dim, stepper), itself compiled once.
    import softparticles as sp
    from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS, settings_vector
    from softparticles.kernels.batch import case_kernel, parallel_runner, run_batch
    from softparticles.kernels.dopri5 import STEPPER_DOP853
    from softparticles.kernels.trajectory import _integrate_trajectory

    sp.simulate(0.4, dim=2, t_end=0.5)
    settings = settings_vector({**INTEGRATION_DEFAULTS, "t_end": 0.5}, CLASSIFICATION_DEFAULTS, 2)
    for n in (1, 3):
        l0 = np.zeros((n, 3, 3))
        l0[:, 0, 1] = 1.0
        floats, ints = run_batch(2, np.full(n, 0.4), np.full(n, 0.5), np.ones(n),
                                 np.zeros((n, 3)), l0, settings)
        assert (ints[:, 0] == 0).all() and np.isfinite(floats[:, 0]).all()
    specialised = {key[0] for key in _jit._SPECIALISATIONS}
    assert _integrate_trajectory in specialised
    assert len(parallel_runner().signatures) == 1
    assert len(case_kernel(2, STEPPER_DOP853).signatures) == 1
    assert case_kernel(2, STEPPER_DOP853) is case_kernel(2, STEPPER_DOP853)
