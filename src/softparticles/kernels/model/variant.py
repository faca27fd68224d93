"""The parts of a model code (``codes.model_code``) that kernels need at run time."""

from __future__ import annotations

from ..._jit import jit


@jit(inline="always")
def model_dimension(model):
    """2 or 3: the dimension of the model variant ``model``."""
    return model % 10
