"""Count the floating-point operations of one right-hand-side evaluation.

This machine has no usable hardware counters (a KVM guest: ``perf stat -e instructions`` is
"not supported", and so are AMD's ``fp_ret_sse_avx_ops`` events), so the count is made from
the kernels' own Python source: the undecorated functions behind the numba dispatchers
(``dispatcher.py_func``) are run on numbers of a ``float`` subclass that counts every
arithmetic operation it takes part in. In a separate process only, the kernel modules'
globals are switched to those Python functions and to ``math``/``numpy`` stand-ins that count
calls and allocate object arrays, so the count follows exactly the branches and loop trip
counts that the given states take. The interpreted result is checked against the compiled
kernel on every state.

Conventions and limits:

* ``+ - * /`` and ``sqrt`` count one flop each; negation, ``abs``, comparisons, ``min``/``max``
  and integer arithmetic count nothing. Operations between constants are not counted (the
  compiler folds them).
* Calls of ``exp``, ``log``, ``tanh``, ``cos``, ``acos``, ... are listed separately and not
  converted to flops (each costs tens of cycles in libm).
* It is a source-level count: the compiler may remove common subexpressions or keep loads
  and stores that this does not see. With strict IEEE arithmetic (no ``fastmath``) LLVM can
  neither reassociate nor contract ``a * b + c`` into an FMA, so the source operations are
  close to what executes.

Run as ``python research/flop_count.py [--states N]``; prints one JSON object. The benchmark
suite (``benchmarks/run_all.py``, section 2) runs it in its own process for the report.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import types
from collections import Counter
from pathlib import Path

import numpy as np

COUNTS = Counter()
PART_COUNTS = {}
STACK = []
FLOP_KINDS = ("add", "sub", "mul", "div", "sqrt")


TOP = ("rhs_3d", "rhs_2d")


def _count(kind):
    COUNTS[kind] += 1
    # Attribute the operation to the function that rhs_3d/rhs_2d called (or to itself).
    part = None
    for depth, name in enumerate(STACK):
        if name in TOP:
            part = STACK[depth + 1] if depth + 1 < len(STACK) else name
            break
    if part is not None:
        PART_COUNTS.setdefault(part, Counter())[kind] += 1


class CountingFloat(float):
    """A float that counts the arithmetic it takes part in (results are counting too)."""

    __slots__ = ()

    def __add__(self, other):
        _count("add")
        return CountingFloat(float(self) + float(other))

    def __radd__(self, other):
        _count("add")
        return CountingFloat(float(other) + float(self))

    def __sub__(self, other):
        _count("sub")
        return CountingFloat(float(self) - float(other))

    def __rsub__(self, other):
        _count("sub")
        return CountingFloat(float(other) - float(self))

    def __mul__(self, other):
        _count("mul")
        return CountingFloat(float(self) * float(other))

    def __rmul__(self, other):
        _count("mul")
        return CountingFloat(float(other) * float(self))

    def __truediv__(self, other):
        _count("div")
        return CountingFloat(_div(float(self), float(other)))

    def __rtruediv__(self, other):
        _count("div")
        return CountingFloat(_div(float(other), float(self)))

    def __neg__(self):
        return CountingFloat(-float(self))

    def __pos__(self):
        return self

    def __abs__(self):
        return CountingFloat(abs(float(self)))

    def __pow__(self, other):
        _count("call:pow")
        return CountingFloat(float(self) ** float(other))

    def __rpow__(self, other):
        _count("call:pow")
        return CountingFloat(float(other) ** float(self))


def _div(a, b):
    """IEEE division as the kernels get it (``error_model="numpy"``: no exception)."""
    if b == 0.0:
        return math.copysign(math.inf, a) * math.copysign(1.0, b) if a != 0.0 else math.nan
    return a / b


_MATH_COUNTED = {"exp", "log", "log1p", "expm1", "tanh", "sinh", "cosh", "asinh", "acosh",
                 "atanh", "acos", "asin", "atan", "atan2", "cos", "sin", "tan", "pow", "cbrt",
                 "hypot"}


class _MathShim(types.ModuleType):
    """``math`` whose float functions count their calls and return counting floats."""

    def __getattr__(self, name):
        real = getattr(math, name)
        if name == "sqrt":
            def sqrt(x):
                _count("sqrt")
                return CountingFloat(math.sqrt(float(x)))
            return sqrt
        if name in _MATH_COUNTED:
            def wrapped(*args):
                _count("call:" + name)
                return CountingFloat(real(*(float(a) for a in args)))
            return wrapped
        if name in ("fabs", "copysign"):
            return lambda *args: CountingFloat(real(*(float(a) for a in args)))
        return real


def _object_array(shape, fill=0.0):
    arr = np.empty(shape, dtype=object)
    arr.fill(CountingFloat(fill))
    return arr


def _kind_of(a):
    """The dtype of a ``*_like`` allocation: None (counting floats) for float or object."""
    kind = np.asarray(a).dtype.kind
    return None if kind in "fO" else np.asarray(a).dtype


class _NumpyShim(types.ModuleType):
    """``numpy`` whose float allocations are object arrays of counting floats."""

    @staticmethod
    def _float_dtype(dtype):
        return dtype is None or np.dtype(dtype).kind == "f"

    def empty(self, shape, dtype=None):
        return _object_array(shape) if self._float_dtype(dtype) else np.empty(shape, dtype)

    def zeros(self, shape, dtype=None):
        return _object_array(shape) if self._float_dtype(dtype) else np.zeros(shape, dtype)

    def ones(self, shape, dtype=None):
        return _object_array(shape, 1.0) if self._float_dtype(dtype) else np.ones(shape, dtype)

    def full(self, shape, value, dtype=None):
        if self._float_dtype(dtype):
            return _object_array(shape, float(value))
        return np.full(shape, value, dtype)

    def empty_like(self, a, dtype=None):
        return self.empty(np.shape(a), dtype if dtype is not None else _kind_of(a))

    def zeros_like(self, a, dtype=None):
        return self.zeros(np.shape(a), dtype if dtype is not None else _kind_of(a))

    def array(self, obj, dtype=None):
        # numpy would turn counting floats into plain float64 and lose the count.
        if self._float_dtype(dtype):
            return np.array(obj, dtype=object)
        return np.array(obj, dtype)

    def __getattr__(self, name):
        return getattr(np, name)


def _tracked(name, func):
    """``func`` that records itself on the call stack (for the breakdown by part)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        STACK.append(name)
        try:
            return func(*args, **kwargs)
        finally:
            STACK.pop()

    return wrapper


def switch_kernels_to_python():
    """Point every kernel module's globals at Python functions and the counting shims.

    Irreversible for this process: run it only in a process made for counting.
    """
    import numba

    math_shim, np_shim = _MathShim("math"), _NumpyShim("numpy")
    modules = [m for name, m in sys.modules.items()
               if name.startswith("softparticles.kernels") and m is not None]
    for module in modules:
        for attr, value in list(vars(module).items()):
            if isinstance(value, numba.core.dispatcher.Dispatcher):
                setattr(module, attr, _tracked(value.py_func.__name__, value.py_func))
            elif isinstance(value, dict):  # tables of kernels, e.g. flow.RATE_OF
                for key, entry in list(value.items()):
                    if isinstance(entry, numba.core.dispatcher.Dispatcher):
                        value[key] = _tracked(entry.py_func.__name__, entry.py_func)
            elif value is math:
                setattr(module, attr, math_shim)
            elif value is np:
                setattr(module, attr, np_shim)


def count(dim, states, params):
    """Flop counts of the right-hand side on each state (after :func:`switch_kernels_to_python`).

    The parameters are plain floats, as constants are to the compiled kernel: the far field's
    factor ``g = 1`` of the steady flow then costs nothing here either.

    Returns
    -------
    per_state : list of Counter
    parts : dict of Counter
        Summed over all states, by the kernel function called from ``rhs_3d``/``rhs_2d``.
    outputs : ndarray
        The interpreted derivatives, for the check against the compiled kernel.
    """
    from softparticles.codes import (
        MATERIAL_NEO_HOOKEAN,
        PROTOCOL_STEADY,
        SHAPE_TENSORS_CLOSED_FORM,
    )
    from softparticles.kernels.model import layout, rhs

    per_state = []
    PART_COUNTS.clear()
    outputs = np.empty_like(states)
    for k, y in enumerate(states):
        ws = layout.new_workspace()
        y_c = np.array([CountingFloat(v) for v in y], dtype=object)
        dydt = _object_array(y.shape)
        COUNTS.clear()
        if dim == 2:
            rhs.rhs_2d(MATERIAL_NEO_HOOKEAN, PROTOCOL_STEADY, 0.0, y_c, dydt, params, ws)
        else:
            rhs.rhs_3d(SHAPE_TENSORS_CLOSED_FORM, MATERIAL_NEO_HOOKEAN, PROTOCOL_STEADY, 0.0, y_c,
                       dydt, params, ws)
        per_state.append(Counter(COUNTS))
        outputs[k] = dydt.astype(float)
    return per_state, {k: Counter(v) for k, v in PART_COUNTS.items()}, outputs


def summarise(per_state, parts, n_states):
    """Means, extremes and the breakdown, as plain JSON-able numbers."""
    flops = np.array([sum(c[k] for k in FLOP_KINDS) for c in per_state], dtype=float)
    kinds = sorted({k for c in per_state for k in c})
    return {
        "n_states": n_states,
        "flops_mean": float(flops.mean()),
        "flops_min": float(flops.min()),
        "flops_max": float(flops.max()),
        "ops_mean": {k: float(np.mean([c[k] for c in per_state])) for k in kinds},
        "parts_flops_mean": {
            part: sum(c[k] for k in FLOP_KINDS) / n_states for part, c in parts.items()},
        "parts_calls_mean": {
            part: sum(v for k, v in c.items() if k.startswith("call:")) / n_states
            for part, c in parts.items()},
    }


def main(argv=None):
    """Count flops of rhs_2d and rhs_3d on random states; print JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=200)
    args = parser.parse_args(argv)

    # Same kind of states as bench_core's right-hand-side timing (seeded); bench_core is a
    # script of the benchmark suite, not an installed module.
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_core import SHEAR, random_states_2d, random_states_3d

    from softparticles.kernels.model.layout import new_workspace
    from softparticles.kernels.model.params import pack_params
    from softparticles.kernels.model.rhs import compiled_rhs

    rng = np.random.default_rng(20240602)
    params = pack_params(0.4, SHEAR)
    sets = {3: random_states_3d(rng, args.states).y, 2: random_states_2d(rng, args.states)}
    compiled = {}
    for dim, states in sets.items():
        ws = new_workspace()
        out = np.empty_like(states)
        for k, y in enumerate(states):
            compiled_rhs(dim)(0.0, y, out[k], params, ws)
        compiled[dim] = out

    switch_kernels_to_python()
    result = {}
    for dim, states in sets.items():
        per_state, parts, outputs = count(dim, states, [float(v) for v in params])
        summary = summarise(per_state, parts, len(states))
        scale = np.maximum(np.abs(compiled[dim]), 1.0)
        summary["max_diff_vs_compiled"] = float(np.max(np.abs(outputs - compiled[dim]) / scale))
        result[str(dim)] = summary
    print(json.dumps(result))


if __name__ == "__main__":
    main()
