"""Whether a kernel's first call will compile it, and telling the user so, once.

numba compiles a kernel on its first call in a process, or loads it from its on-disk cache
(:mod:`softparticles._jit`). Compiling takes tens of seconds, during which nothing else shows
progress, so :func:`softparticles.simulate` and the study runners say what is happening
before such a call. This module only reads numba's dispatcher state (compiled overloads in
memory, the cache index on disk); it never compiles anything. When the state cannot be read
(another numba, kernels laid out differently) it is ``"unknown"`` and nothing is claimed.
"""

from __future__ import annotations

import logging
import sys

#: What a first call will do.
STATES = ("memory", "cache", "compile", "unknown")
#: The rough cold-compile time of one kernel (a stepper's trajectory or batch kernel).
COMPILE_SECONDS = 20

logger = logging.getLogger("softparticles")
_announced: set = set()


def _dispatcher_state(dispatcher, matches) -> str:
    """What a first call of ``dispatcher`` with a signature that ``matches`` will do.

    ``"memory"``: such an overload is compiled in this process; ``"cache"``: numba's cache
    index on disk holds one (for the current source); else ``"compile"``.
    """
    try:
        if any(matches(signature) for signature in dispatcher.overloads):
            return "memory"
        index = dispatcher._cache._cache_file._load_index()
        return "cache" if any(matches(key[0]) for key in index) else "compile"
    except Exception:  # numba internals differ: say nothing rather than something wrong
        return "unknown"


def trajectory_kernel_state(model: int, stepper: int) -> str:
    """What the first :func:`softparticles.simulate` of a model variant and stepper will do.

    ``model`` is a ``codes.model_code``, ``stepper`` a ``codes.STEPPER_*``.
    """
    try:
        from .kernels.drivers.trajectory import trajectory_kernel

        kernel = trajectory_kernel(int(model), int(stepper))  # a dispatcher: nothing compiled
    except Exception:
        return "unknown"
    return _dispatcher_state(kernel, lambda signature: True)


def batch_kernel_state(model: int, stepper: int) -> str:
    """What the first study chunk of a model variant run by stepper ``stepper`` will do."""
    try:
        from .kernels.drivers.batch import case_kernel

        kernel = case_kernel(int(model), int(stepper))  # a dispatcher: nothing compiled yet
    except Exception:
        return "unknown"
    return _dispatcher_state(kernel, lambda signature: True)


def interactive() -> bool:
    """Whether a person is watching: stderr is a terminal, or this is a Jupyter kernel."""
    if "ipykernel" in sys.modules:
        return True
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stream
        return False


def compiling_message(what: str, names) -> str:
    """``"compiling the <what> (dop853; first run only, about 20 s)"``."""
    names = list(names)
    each = " each" if len(names) > 1 else ""
    return (f"compiling the {what} ({', '.join(names)}; first run only, about "
            f"{COMPILE_SECONDS} s{each})")


def announce(key, message: str) -> bool:
    """Say ``message`` once per process for ``key``; return whether it was said now.

    To the ``softparticles`` logger (INFO), and on stderr when someone is watching
    (:func:`interactive`): never in a test run or a batch job's log.
    """
    if key in _announced:
        return False
    _announced.add(key)
    logger.info(message)
    if interactive():
        print(f"softparticles: {message}", file=sys.stderr, flush=True)
    return True
