"""Every code the kernels write and every label users read, from one table per kind.

A table is a tuple of ``(label, description)`` entries; entry ``i`` has code ``i``. For each
table this module defines the constants the kernels compare with, ``<KIND>_<LABEL> = i`` (for
example ``STATUS_OK``, ``REGIME_TUMBLING``, ``STEPPER_DOP853``), and the labels in code order,
``<KIND>_LABELS``, that the outputs show. An entry here makes a status or a regime exist in
every output (the criterion of a regime is in ``kernels/analysis/classify.py``); a stepper or a
material also needs its kernel module, named after its label (``kernels/ode/<label>.py``,
``kernels/model/materials/<label>.py``, ``kernels/model/protocols/<label>.py``), which the
registries there find by that name. What else each needs: ``docs/architecture.md``, "How to
add".

The model variant a kernel is compiled for (dimension, shape-tensor evaluation, material, flow
protocol) is one integer, :func:`model_code`, so that kernels take one literal argument for all
of it.

Plain Python with no imports: the kernels read these as compile-time constants.
"""

from __future__ import annotations

STATUS = (
    ("ok", "integrated to t_end, or stopped early once the regime was settled"),
    ("max_steps", "the step budget (max_steps) ran out"),
    ("step_underflow", "the step size fell below the rounding of t"),
    ("non_finite", "the state became NaN or infinite"),
    ("budget", "the case's CPU-time budget (max_cpu_seconds) ran out"),
    ("max_aspect", "simulate only: stopped once the aspect ratio exceeded max_aspect (the "
                   "particle stretches without bound; a study classifies it as stretching)"),
    ("extensibility_limit",
     "the particle reached the extensibility limit of its material, I1 - 3 = Jm (Gent), where "
     "its elastic stress diverges"),
    ("singular_polarization",
     "the polarization system (3.19) became singular: a degenerate, needle- or disc-like shape"),
)
REGIME = (
    ("steady", "a fixed shape and orientation (the material tank-treads)"),
    ("trembling", "the orientation oscillates without turning over"),
    ("tumbling", "the particle turns over and over"),
    ("stretching", "the aspect ratio grows without bound"),
    ("undetermined", "none of the above by t_end"),
    ("failed", "the integration did not succeed (see status)"),
    ("periodic", "oscillatory flow: the response repeats with the forcing period"),
    ("recovered", "after cessation: the particle relaxed to its rest shape, stress-free"),
)
STEPPER = (
    ("dopri5", "explicit Dormand-Prince 5(4)"),
    ("rodas4", "linearly implicit Rosenbrock RODAS4, for the stiff stress relaxation at small G"),
    ("dop853", "explicit Dormand-Prince 8(5,3)"),
)
SHAPE_TENSORS = (
    ("closed_form", "P and R from Carlson's elliptic integrals"),
    ("quadrature", "P and R from the surface integral (3.17), a slow cross-check (3-D only)"),
)
MATERIAL = (
    ("neo_hookean", "incompressible neo-Hookean solid, the seed paper's particle"),
    ("gent", "Gent's finitely extensible solid: the neo-Hookean stress stiffened by "
             "Jm / (Jm - (I1 - 3))"),
)
PROTOCOL = (
    ("steady", "a constant velocity gradient from t = 0"),
    ("oscillatory", "g(t) = cos(omega t): unit rate amplitude, strain amplitude 1/omega"),
    ("cessation", "g = 1 until t_off, then 0: the particle recovers its rest shape"),
    ("rest", "g = 0: no flow, a pre-stressed particle relaxes (cessation after t_off)"),
)

#: The stepper ``method = "auto"`` uses where G is not below ``stiff_below_G``.
AUTO_EXPLICIT = "dop853"
#: Values of the ``method`` setting: a stepper, or ``"auto"`` (RODAS4 below ``stiff_below_G``,
#: :data:`AUTO_EXPLICIT` elsewhere).
METHODS = (*(label for label, _ in STEPPER), "auto")
#: Default ``stiff_below_G`` of ``method = "auto"`` by dimension: about the G where RODAS4 and
#: DOP853 break even at rtol 1e-6 (it depends on the cases).
STIFF_BELOW_G = {2: 0.01, 3: 0.003}


def stiff_threshold(value, dim: int) -> float:
    """``stiff_below_G`` as given, or the dimension's default when None."""
    return STIFF_BELOW_G[dim] if value is None else float(value)


def _define(kind: str, table: tuple) -> None:
    names = globals()
    names[f"{kind}_LABELS"] = tuple(label for label, _ in table)
    names[f"{kind}_DESCRIPTIONS"] = dict(table)
    for code, (label, _) in enumerate(table):
        names[f"{kind}_{label.upper()}"] = code


for _kind, _table in (("STATUS", STATUS), ("REGIME", REGIME), ("STEPPER", STEPPER),
                      ("SHAPE_TENSORS", SHAPE_TENSORS), ("MATERIAL", MATERIAL),
                      ("PROTOCOL", PROTOCOL)):
    _define(_kind, _table)


def model_code(dim: int, shape_tensors: int = 0, material: int = 0, protocol: int = 0) -> int:
    """One integer for a model variant: ``dim + 10 shape_tensors + 100 material + 1000 protocol``.

    The seed's model in 2-D and 3-D (closed-form shape tensors, neo-Hookean, steady flow) is
    2 and 3.
    """
    for name, value, labels in (("shape_tensors", shape_tensors, SHAPE_TENSORS),
                                ("material", material, MATERIAL),
                                ("protocol", protocol, PROTOCOL)):
        if not 0 <= value < len(labels):
            raise ValueError(f"{name}: no code {value}")
    if dim not in (2, 3):
        raise ValueError(f"dim: expected 2 or 3, got {dim}")
    return dim + 10 * shape_tensors + 100 * material + 1000 * protocol


def model_parts(code: int) -> tuple[int, int, int, int]:
    """``(dim, shape_tensors, material, protocol)`` of a :func:`model_code`."""
    return code % 10, code // 10 % 10, code // 100 % 10, code // 1000
