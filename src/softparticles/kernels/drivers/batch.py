"""The batch kernel: a ``prange`` over the cases of a chunk, each integrated and classified.

:func:`run_batch` runs the cases of each stepper through one ``prange`` loop
(:func:`parallel_runner`), which calls a per-case kernel compiled for one model variant and one
stepper (:func:`case_kernel`): it allocates the case's scratch, builds its initial state and
runs the step loop (:mod:`.loop`) with the studies' observer of the variant's flow protocol
(:func:`study_observer`: :mod:`..analysis.online` for steady flows,
:mod:`..analysis.oscillatory`, :mod:`..analysis.recovery` for cessation), which writes the
case's row of its ``FLOAT_FIELDS``/``INT_FIELDS``. A case's result depends only on its own
inputs, never on the thread count or the chunk it is in.
"""

from __future__ import annotations

import functools

import numba
import numpy as np
from numba.core import types

from ..._jit import jit, jit_parallel, rebound
from ...codes import PROTOCOL_LABELS, model_parts
from ..analysis.observer import OBSERVERS, STUDY_OBSERVER
from ..analysis.online import ANALYSIS_SETTINGS, FLOAT_FIELDS, INT_FIELDS
from ..model.initial import case_shape, frame_from_angles, initial_state
from ..model.layout import n_state, new_workspace
from ..model.params import N_PARAMS
from ..ode.dense import N_DENSE
from ..ode.registry import new_workspace as new_stepper_workspace
from .loop import loop_constants, loop_for, observer_module

#: The settings vector of a chunk, in this order: the step loop's, then the observer's
#: (:data:`SETTING_NAMES` for steady flows; :func:`setting_names` of a protocol).
LOOP_SETTINGS = ("t_end", "rtol", "atol", "max_steps", "h_max", "max_cpu_seconds")
SETTING_NAMES = (*LOOP_SETTINGS, *ANALYSIS_SETTINGS)
N_SETTINGS = len(SETTING_NAMES)
T_END, RTOL, ATOL, MAX_STEPS, H_MAX, MAX_CPU_SECONDS = range(len(LOOP_SETTINGS))
N_LOOP_SETTINGS = len(LOOP_SETTINGS)
#: A case's initial shape, in this order: ``b/a``, ``c/a`` (1 in 2-D) and the angles theta,
#: phi, psi of its axes (radians, ``model.initial.frame_from_angles``).
SHAPE_NAMES = ("aspect_b", "aspect_c", "theta0", "phi0", "psi0")
N_SHAPE = len(SHAPE_NAMES)

CASE_SIGNATURE = types.void(types.float64[::1], types.float64[::1], types.float64[::1],
                            types.float64[::1], types.int64[::1])


def study_observer(protocol: str):
    """The observer module analysing a study's cases under the flow protocol ``protocol``.

    Its ``FLOAT_FIELDS``/``INT_FIELDS`` are the summary row of a case; its settings
    (:func:`setting_names`) follow the step loop's.
    """
    if protocol not in STUDY_OBSERVER:
        raise ValueError(f"protocol: no study analysis of {protocol!r}; expected one of "
                         f"{', '.join(STUDY_OBSERVER)}")
    return observer_module(STUDY_OBSERVER[protocol])


def setting_names(protocol: str = "steady") -> tuple:
    """The names of the settings vector of a chunk under ``protocol``."""
    return (*LOOP_SETTINGS, *study_observer(protocol).SETTINGS)


def settings_vector(settings: dict, protocol: str = "steady") -> np.ndarray:
    """The settings vector (:func:`setting_names`) from a mapping holding them (and others)."""
    return np.array([float(settings[name]) for name in setting_names(protocol)])


@functools.cache
def case_kernel(model, stepper):
    """The compiled kernel that allocates the scratch of one case and integrates it.

    ``model`` (a ``codes.model_code``) and ``stepper`` (a ``codes.STEPPER_*``) are constants of
    the closure: the step loop is typed with literal values and compiles only that variant's and
    that stepper's code, with the studies' observer of the variant's protocol
    (:func:`study_observer`). The closure's name spells them out (``_jit.jit``), so that each
    pair is its own entry in numba's cache.

    Returns
    -------
    numba dispatcher
        Called as ``run_case(shape, params, settings, fout, iout)`` with the types of
        ``CASE_SIGNATURE``: the case's :data:`SHAPE_NAMES`, its parameter vector, the
        chunk's settings vector and its output rows.
    """
    dim, _, _, protocol = model_parts(model)
    observer = STUDY_OBSERVER[PROTOCOL_LABELS[protocol]]
    module = observer_module(observer)
    run_case = _case_code(model, n_state(dim), module.STATE_FRAME, module.STATE_LOG_AXES,
                          *loop_constants(model, stepper))
    return jit(rebound(run_case, f"case_kernel.<locals>.run_case_{OBSERVERS[observer]}",
                       new_observer_state=module.new_state, observed_loop=loop_for(observer)),
               allocates=True)


#: Bound by :func:`case_kernel` in each per-case kernel's globals: the observer's
#: ``new_state`` and its step loop (``loop.loop_for``).
new_observer_state = observed_loop = None


def _case_code(model, n, frame, log_axes, first, second, dim, material, protocol, stepper):
    """The per-case kernel's code, closing over its constants (see :func:`case_kernel`)."""

    def run_case(shape, params, settings, fout, iout):
        state = new_observer_state(n)
        e, mu_lab = state[frame], state[log_axes]  # the initial frame and axes go here
        frame_from_angles(shape[2], shape[3], shape[4], e)
        case_shape(dim, shape[0], shape[1], mu_lab)
        y = np.empty(n)
        initial_state(dim, e, mu_lab, np.zeros((3, 3)), np.empty((3, 3)), y)
        observed_loop(first, second, dim, material, protocol, stepper, model, params,
                      new_workspace(), new_stepper_workspace(stepper, n), (state, fout, iout),
                      settings[N_LOOP_SETTINGS:], y, np.empty(n), np.empty(n), np.empty(n),
                      np.empty((N_DENSE, n)), np.zeros(3, dtype=np.int64), np.empty(n),
                      np.empty(n), settings[T_END], settings[RTOL], settings[ATOL],
                      settings[H_MAX], int(settings[MAX_STEPS]), settings[MAX_CPU_SECONDS],
                      0.0)

    return run_case


def _run_cases(case, shapes, params, settings, fout, iout):
    """Call ``case`` on every row, in parallel; the body of :func:`parallel_runner`."""
    for i in numba.prange(shapes.shape[0]):
        case(shapes[i], params[i], settings, fout[i], iout[i])


@functools.cache
def parallel_runner():
    """The ``prange`` loop over a chunk's cases, compiled on first use (not at import).

    It reaches the per-case kernel through a function pointer (numba's first-class function
    type), so the per-case code is not linked, re-optimised and re-emitted at each of the
    prange's levels (the parfor gufunc and its wrappers), and the one loop serves every model
    variant and stepper.

    Returns
    -------
    numba dispatcher
        ``runner(case, shapes, params, settings, fout, iout)`` with ``case`` from
        :func:`case_kernel` and the C-contiguous arrays of :func:`run_batch`.
    """
    signature = types.void(types.FunctionType(CASE_SIGNATURE), types.float64[:, ::1],
                           types.float64[:, ::1], types.float64[::1], types.float64[:, ::1],
                           types.int64[:, ::1])
    return jit_parallel(_run_cases, signature=signature)


def run_batch(model, shapes, params, settings, steppers, threads=None):
    """Run a chunk of cases in parallel.

    The cases of each stepper go through the kernel compiled for it; a case's result does not
    depend on which others share its chunk.

    Parameters
    ----------
    model : int
        ``codes.model_code`` of the chunk.
    shapes : float64[n, N_SHAPE]
        Each case's :data:`SHAPE_NAMES`.
    params : float64[n, N_PARAMS]
        Each case's parameter vector (``model.params.pack_params``).
    settings : float64[:]
        :func:`settings_vector` of the variant's protocol.
    steppers : int64[n]
        Each case's ``codes.STEPPER_*`` (``softparticles.settings.stepper_codes``).
    threads : int, optional
        numba threads for this call; the previous setting is restored afterwards.

    Returns
    -------
    floats : float64[n, len(FLOAT_FIELDS)]
    ints : int64[n, len(INT_FIELDS)]
        The fields of the variant's protocol's observer (:func:`study_observer`;
        :data:`FLOAT_FIELDS`, :data:`INT_FIELDS` for steady flows).
    """
    module = study_observer(PROTOCOL_LABELS[model_parts(int(model))[3]])
    shapes = np.asarray(shapes, dtype=np.float64).reshape(-1, N_SHAPE)
    params = np.asarray(params, dtype=np.float64).reshape(-1, N_PARAMS)
    steppers = np.asarray(steppers, dtype=np.int64).reshape(-1)
    n = len(shapes)
    fout = np.full((n, len(module.FLOAT_FIELDS)), np.nan)
    iout = np.zeros((n, len(module.INT_FIELDS)), dtype=np.int64)
    settings = np.array(settings, dtype=np.float64, order="C")
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(int(threads))
    # Cases differ in cost by orders of magnitude: hand them out one at a time.
    previous_chunk = numba.set_parallel_chunksize(1)
    try:
        for stepper in np.unique(steppers):
            # Each stepper's cases as fresh (writable, contiguous) copies: the runner is compiled
            # for exactly these array types.
            picked = np.flatnonzero(steppers == stepper)
            f_part, i_part = fout[picked], iout[picked]
            parallel_runner()(case_kernel(int(model), int(stepper)), shapes[picked],
                              params[picked], settings, f_part, i_part)
            fout[picked] = f_part
            iout[picked] = i_part
    finally:
        numba.set_parallel_chunksize(previous_chunk)
        numba.set_num_threads(previous)
    return fout, iout


__all__ = ["CASE_SIGNATURE", "FLOAT_FIELDS", "INT_FIELDS", "N_SETTINGS", "N_SHAPE",
           "SETTING_NAMES", "SHAPE_NAMES", "case_kernel", "parallel_runner", "run_batch",
           "setting_names", "settings_vector", "study_observer"]
