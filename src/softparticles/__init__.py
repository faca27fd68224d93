"""softparticles: dynamics and rheology of soft (neo-Hookean) particles in viscous flow.

The theory is Gao, Hu & Ponte Castañeda, J. Fluid Mech. 2011. Importing the package compiles
nothing: numba kernels are compiled (or loaded from the cache) on first use.
"""

from __future__ import annotations

from ._version import __version__

__all__ = [
    "__version__", "load", "neutral_G", "roscoe_steady_state", "run_study", "shape_tensors",
    "simulate", "steady_state", "steady_state_curve",
]


def __getattr__(name):
    # Lazy imports keep ``import softparticles`` fast and compilation-free.
    if name == "simulate":
        from .api import simulate

        return simulate
    if name in ("run_study", "load"):
        from . import study, workflow

        return getattr(workflow if name == "run_study" else study, name)
    if name in ("steady_state", "steady_state_curve", "neutral_G"):
        from . import steady

        return getattr(steady, name)
    if name == "roscoe_steady_state":
        from .roscoe import roscoe_steady_state

        return roscoe_steady_state
    if name == "shape_tensors":
        from .tensors import shape_tensors

        return shape_tensors
    raise AttributeError(f"module 'softparticles' has no attribute {name!r}")
