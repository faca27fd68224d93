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

TESTS = os.path.dirname(os.path.abspath(__file__))

pytestmark = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="inspects compiled code")

# The kernels that allocate: the workspace constructors.
ALLOCATING = {
    "analysis.online": {"new_state"},
    "analysis.oscillatory": {"new_state"},
    "analysis.recovery": {"new_state"},
    "analysis.sampler": {"new_state"},
    "analysis.tracking": {"new_tracking_workspace"},
    "model.layout": {"new_workspace"},
    "ode.dop853": {"new_workspace"},
    "ode.dopri5": {"new_workspace"},
    "ode.rodas4": {"new_workspace"},
}


def _kernel_dispatchers():
    """``(module name in kernels/, function name, dispatcher)`` of every kernel in the package."""
    found = []
    prefix = "softparticles.kernels."
    for info in pkgutil.walk_packages(softparticles.kernels.__path__, prefix):
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__:
                found.append((info.name[len(prefix):], name, value))
    return found


def test_only_the_allocating_kernels_keep_reference_counting():
    kernels = _kernel_dispatchers()
    assert len(kernels) > 80
    for module, name, dispatcher in kernels:
        counted = dispatcher.targetoptions.get("_nrt") is not False
        assert counted == (name in ALLOCATING.get(module, ())), f"{module}.{name}"
    # The entry points are made on first use: the prange loop and the per-case and trajectory
    # kernels, which allocate each case's scratch, keep it; the step loop does not.
    from softparticles.codes import STEPPER_DOP853, model_code
    from softparticles.kernels.analysis.observer import OBSERVERS
    from softparticles.kernels.drivers.batch import case_kernel, parallel_runner
    from softparticles.kernels.drivers.loop import loop_for
    from softparticles.kernels.drivers.trajectory import trajectory_kernel

    oscillatory, cessation = model_code(3, protocol=1), model_code(2, protocol=2)
    for entry in (parallel_runner(), case_kernel(2, STEPPER_DOP853),
                  case_kernel(oscillatory, STEPPER_DOP853), case_kernel(cessation, STEPPER_DOP853),
                  trajectory_kernel(3, STEPPER_DOP853)):
        assert entry.targetoptions.get("_nrt") is not False
    for observer in range(len(OBSERVERS)):
        assert loop_for(observer).targetoptions.get("_nrt") is False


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
def test_a_model_variant_compiles_only_its_own_right_hand_side(tmp_path):
    # In a fresh process with an empty cache: a kernel calling rhs(2, ...) must not type and
    # compile rhs_3d (and its shape-tensor and eigen-solver callees); one with rhs(3, ...)
    # not rhs_2d.
    child = textwrap.dedent("""
        import numpy as np
        from softparticles.kernels.model.layout import new_workspace
        from softparticles.kernels.model.params import pack_params
        from softparticles.kernels.model.rhs import compiled_rhs, rhs_2d, rhs_3d

        l0 = np.zeros((3, 3))
        l0[0, 1] = 1.0
        params = pack_params(0.4, l0)
        compiled_rhs(2)(0.0, np.zeros(6), np.zeros(6), params, new_workspace())
        print(len(rhs_2d.signatures), len(rhs_3d.signatures))
        compiled_rhs(3)(0.0, np.zeros(12), np.zeros(12), params, new_workspace())
        print(len(rhs_2d.signatures), len(rhs_3d.signatures))
    """)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", child], env=env, capture_output=True,
                          text=True, timeout=600, check=True)
    assert proc.stdout.split() == ["1", "0", "1", "1"]


@pytest.mark.slow
def test_a_literal_stepper_compiles_only_that_steppers_code(tmp_path):
    # In a fresh process with an empty cache: a trajectory kernel of DOP853 must not type and
    # compile RODAS4's LU solver or DOPRI5's dense output, and must compile DOP853's
    # extension; one of RODAS4 compiles the LU solver and no extension.
    child = textwrap.dedent("""
        import sys
        sys.path.insert(0, sys.argv[1])
        from helpers import frame_from_angles, initial_state, run_trajectory
        from softparticles.codes import STEPPER_DOP853, STEPPER_RODAS4
        from softparticles.kernels.math.linalg import lu_factor_small
        from softparticles.kernels.ode.dop853 import dop853_dense, hermite_dense
        from softparticles.kernels.ode.dopri5 import dopri5_dense

        def compiled():
            return [len(f.signatures) for f in
                    (hermite_dense, dop853_dense, lu_factor_small, dopri5_dense)]

        frame = frame_from_angles((0.3, 0.0, 0.0))
        y0, mu0 = initial_state(2, [1.5, 1 / 1.5], frame)
        for stepper in (STEPPER_DOP853, STEPPER_RODAS4):
            status, _, _ = run_trajectory(2, stepper, 0.4, y0, frame, mu0, [0.5, 1.0])
            print(status, *compiled())
    """)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", child, str(TESTS)], env=env,
                          capture_output=True, text=True, timeout=600, check=True)
    assert proc.stdout.split() == ["0", "1", "1", "0", "0",
                                   "0", "1", "1", "1", "0"]


def test_the_batch_engine_compiles_each_kernel_once():
    # One prange loop, compiled for one signature, calls the per-case kernel of each
    # (model variant, stepper), itself compiled once and reused.
    from softparticles.codes import STEPPER_DOP853
    from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS
    from softparticles.kernels.drivers.batch import (
        case_kernel,
        parallel_runner,
        run_batch,
        settings_vector,
    )
    from softparticles.kernels.model.params import pack_params

    settings = settings_vector({**INTEGRATION_DEFAULTS, **CLASSIFICATION_DEFAULTS,
                                "t_end": 0.5})
    for n in (1, 3):
        l0 = np.zeros((n, 3, 3))
        l0[:, 0, 1] = 1.0
        shapes = np.tile([0.5, 1.0, 0.0, 0.0, 0.0], (n, 1))
        floats, ints = run_batch(2, shapes, pack_params(np.full(n, 0.4), l0), settings,
                                 np.full(n, STEPPER_DOP853))
        assert (ints[:, 0] == 0).all() and np.isfinite(floats[:, 0]).all()
    assert len(parallel_runner().signatures) == 1
    assert len(case_kernel(2, STEPPER_DOP853).signatures) == 1
    assert case_kernel(2, STEPPER_DOP853) is case_kernel(2, STEPPER_DOP853)


def _calls_helper(x):
    return _helper(x) + 1


_helper = None


def test_a_rebound_copy_calls_its_own_globals_under_its_own_name():
    doubled = _jit.rebound(_calls_helper, "calls_helper[doubled]", _helper=lambda x: 2 * x)
    assert doubled(3) == 7 and doubled.__qualname__ == "calls_helper[doubled]"
    assert _helper is None  # the module's own globals are untouched
    negated = _jit.jit(_jit.rebound(_calls_helper, "calls_helper[negated]",
                                    _helper=_jit.jit(lambda x: -x)), cache=False)
    assert negated(3) == -2


def test_each_study_observer_has_a_case_kernel_of_its_own_name():
    # The per-case kernels of the three protocols share one code and differ in the observer
    # kernels bound into their globals, which numba's cache does not see: their names must.
    from softparticles.codes import PROTOCOL_LABELS, STEPPER_DOP853, model_code
    from softparticles.kernels.analysis.observer import OBSERVERS, STUDY_OBSERVER
    from softparticles.kernels.drivers.batch import case_kernel

    names = {}
    for protocol, label in enumerate(PROTOCOL_LABELS):
        if label in STUDY_OBSERVER:
            kernel = case_kernel(model_code(2, protocol=protocol), STEPPER_DOP853)
            names[label] = kernel.py_func.__qualname__
            assert f"run_case_{OBSERVERS[STUDY_OBSERVER[label]]}[" in names[label]
    assert len(set(names.values())) == len(names) == len(STUDY_OBSERVER)
