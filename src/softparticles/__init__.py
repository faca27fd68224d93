"""softparticles: dynamics and rheology of soft (neo-Hookean) particles in viscous flow.

The theory is Gao, Hu & Ponte Castañeda, J. Fluid Mech. 2011. Importing the package compiles
nothing: numba kernels are compiled (or loaded from the cache) on first use, and the public
names below are imported lazily, on first access (``dir(softparticles)`` lists them all).
"""

from __future__ import annotations

from ._version import __version__

#: Public name -> the module that defines it (imported on first access).
_LAZY = {
    "simulate": "api", "AngleUnitWarning": "api", "IntegrationWarning": "api",
    "run_study": "workflow", "load": "study",
    "steady_state": "steady", "steady_state_curve": "steady", "neutral_G": "steady",
    "ContinuationError": "steady", "SteadyBranchWarning": "steady",
    "roscoe_steady_state": "roscoe",
    "shape_tensors": "tensors",
    "combine": "datasets",
}

__all__ = ["__version__", *sorted(_LAZY)]


def __getattr__(name):
    # Lazy imports keep ``import softparticles`` fast and compilation-free.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'softparticles' has no attribute {name!r}")


def __dir__():
    # Tab completion (IPython, notebooks) lists the lazy names, not only those imported yet.
    return sorted({*globals(), *__all__})
