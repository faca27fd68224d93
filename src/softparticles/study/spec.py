"""Study files: parse, validate, fill in defaults, canonical JSON and hash.

A parameter study is one TOML file, or the equivalent nested ``dict`` passed to
:func:`softparticles.run_study`; ``softparticles run STUDY.toml`` runs it. The format (every
section, key, default and rule, sampling and case order, refinement, size limits) is
documented in ``docs/study-format.md``, whose examples the test suite validates with
:func:`read_spec`.

:func:`validate` checks every field before any work and returns the canonical spec (all seven
sections, every default filled in). Errors are ``ValueError`` whose message starts with the
dotted field name, e.g. ``parameters.G: must be > 0, got -1.0``. :func:`spec_hash` identifies a
study by everything but ``study.output`` and ``[plot]``, which do not change the results.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .. import checks
from ..codes import MATERIAL_LABELS
from ..flows import check_velocity_gradient, resolve_flow
from ..settings import (
    INTEGRATION_DEFAULTS,
    PROTOCOL_CLASSIFICATION_DEFAULTS,
    STUDY_PROTOCOLS,
    stiff_threshold,
)
from ..settings import METHODS as STEPPER_METHODS
from .schema import CASE_COLUMNS, PROTOCOL_CASE_COLUMNS, PROTOCOL_SUMMARY_COLUMNS, SUMMARY_COLUMNS

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

SECTIONS = ("study", "parameters", "sampling", "integration", "classification", "output",
            "plot")
#: Keys of the optional [plot] section and their defaults (None: required).
PLOT_DEFAULTS = {"x": None, "y": None, "color": "regime", "where": None, "facet": None,
                 "file": "_phase.png"}
#: Optional [plot] switches, kept in the validated section only when given.
PLOT_SWITCHES = ("boundary",)
METHODS = ("grid", "random", "sobol", "refine")
#: Keys of [sampling] that only method "refine" uses.
REFINE_KEYS = ("axes", "max_depth", "criterion", "tolerance")
#: Lattice points per refined axis, at most (the finest lattice of a refine study).
REFINE_MAX_POINTS = 2**20 + 1
#: Nodes of a refine study's coarse grid (level 0, all slices), at most.
REFINE_MAX_COARSE = 2**22
#: Numeric parameter axes in grid order (the flow axis follows them).
NUMERIC_AXES = {
    2: ("G", "viscosity_ratio", "Jm", "aspect_b", "theta0_deg"),
    3: ("G", "viscosity_ratio", "Jm", "aspect_b", "aspect_c", "theta0_deg", "phi0_deg",
        "psi0_deg"),
}
#: Axes given as the ratio users quote, a/b (or a/c) >= 1, in place of the axis ``aspect_b``
#: = b/a (``aspect_c`` = c/a) that is its reciprocal; the case table then has both columns.
RATIO_AXES = {"a_over_b": "aspect_b", "a_over_c": "aspect_c"}
#: Axes that may be tied to another of their group (``aspect_c = "aspect_b"``): a tied axis
#: takes that axis's value in every case instead of being an axis of its own.
TIE_GROUPS = (("aspect_b", "aspect_c"), ("theta0_deg", "phi0_deg", "psi0_deg"))
#: The parameter axes of each flow protocol (``parameters.protocol``), after the numeric axes
#: in grid order: one of each tuple (``omega`` or its reciprocal ``strain_amplitude``).
PROTOCOL_AXES = {"steady": (), "oscillatory": (("omega", "strain_amplitude"),),
                 "cessation": (("t_off",),)}
PARAMETER_KEYS = ("G", "viscosity_ratio", "Jm", "aspect_b", "aspect_c", "a_over_b", "a_over_c",
                  "theta0_deg", "phi0_deg", "psi0_deg", "flow", "lam", "velocity_gradient",
                  "protocol", "omega", "strain_amplitude", "De", "t_off")
AXIS_DEFAULTS = {"viscosity_ratio": 0.0, "Jm": math.inf, "aspect_b": 1.0, "aspect_c": 1.0,
                 "theta0_deg": 0.0, "phi0_deg": 0.0, "psi0_deg": 0.0}
#: ``study.material`` by default: the seed paper's particle.
DEFAULT_MATERIAL = "neo_hookean"
#: What a 2-D study lacks, for the error message when a 3-D-only axis is set.
_NOT_IN_2D = {"aspect_c": "c axis (set it to 1 or remove it)",
              "phi0_deg": "out-of-plane angle (set it to 0 or remove it)",
              "psi0_deg": "roll angle (set it to 0 or remove it)"}
SOBOL_MAX_CASES = 2**30
#: Most cases a study may have: case ids are int64, and chunk arithmetic must not overflow.
MAX_CASES = 2**62 - 1
HASH_LENGTH = 16


# --- value rules: (value, dotted field name) -> validated value --------------------------------

_positive = checks.positive_float
_nonnegative = checks.nonnegative_float
_finite = checks.finite_float


def _method(value, name: str) -> str:
    return checks.choice(value, name, STEPPER_METHODS)


def _stiff_below_g(value, name: str) -> float | None:
    return None if value is None else _nonnegative(value, name)


def _lam(value, name: str) -> float:
    out = _finite(value, name)
    try:
        resolve_flow("mixed", out, None, 3)  # the flows module owns the range of lam
    except ValueError as exc:
        raise _renamed(exc, name) from None
    return out


def _ratio(value, name: str) -> float:
    out = _positive(value, name)
    if out < 1.0:
        axis = next(axis for ratio, axis in RATIO_AXES.items() if f".{ratio}" in name)
        raise ValueError(f"{name}: must be >= 1 (a is the longer axis; give {axis} for a "
                         f"shorter one), got {out}")
    return out


#: Settings added after the first release, whose default leaves a spec's hash as it was.
OPTIONAL_SETTINGS = (("integration", "max_cpu_seconds"),)
#: (Only integration settings so far: the classification defaults depend on the protocol.)
DEFAULTS_OF = {"integration": INTEGRATION_DEFAULTS}

AXIS_RULES = {"G": _positive, "viscosity_ratio": checks.viscosity_ratio,
              "Jm": checks.extensibility, "aspect_b": _positive, "aspect_c": _positive,
              "a_over_b": _ratio, "a_over_c": _ratio, "theta0_deg": _finite,
              "phi0_deg": _finite, "psi0_deg": _finite, "lam": _lam, "omega": _positive,
              "strain_amplitude": _positive, "De": _positive, "t_off": _positive}
# t_end may be inf in an oscillatory study only (validate).
INTEGRATION_RULES = {"t_end": checks.end_time, "rtol": checks.relative_tolerance,
                     "atol": _positive,
                     "max_steps": checks.positive_int, "h_max": checks.step_limit,
                     "max_cpu_seconds": checks.time_budget, "method": _method,
                     "stiff_below_G": _stiff_below_g}
CLASSIFICATION_RULES = {"transient": _nonnegative, "periods": checks.positive_int,
                        "steady_tol": _positive, "steady_hold": _nonnegative,
                        "max_aspect": checks.aspect_limit, "min_amplitude": _nonnegative,
                        "early_stop": checks.boolean,
                        # oscillatory
                        "transient_cycles": checks.nonnegative_int,
                        "max_cycles": checks.positive_int, "periodic_tol": _positive,
                        # cessation
                        "rest_tol": _positive}


def _renamed(exc: ValueError, field: str) -> ValueError:
    """Re-address a ``'name: text'`` message of the flows/checks modules to a spec field."""
    _, sep, text = str(exc).partition(": ")
    return ValueError(f"{field}: {text if sep else exc}")


def _check_keys(table: Mapping, allowed, prefix: str) -> None:
    for key in table:
        if key in allowed:
            continue
        field = f"{prefix}.{key}" if prefix else str(key)
        close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        kind = "key" if prefix else "section"
        raise ValueError(f"{field}: unknown {kind}{hint}; expected one of {', '.join(allowed)}")


# --- sections -------------------------------------------------------------------------------

def _study(raw) -> dict:
    if raw is None:
        raise ValueError("study: missing section; it needs name and dim")
    _check_keys(raw, ("name", "dim", "output", "material"), "study")
    name = raw.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"study.name: expected a non-empty string, got {name!r}")
    if "dim" not in raw:
        raise ValueError("study.dim: required (2 or 3)")
    dim = raw["dim"]
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim not in (2, 3):
        raise ValueError(f"study.dim: must be 2 or 3, got {dim!r}")
    output = raw.get("output")
    if output is not None and (not isinstance(output, (str, os.PathLike)) or not str(output)):
        raise ValueError(f"study.output: expected a directory path, got {output!r}")
    material = checks.choice(raw.get("material", DEFAULT_MATERIAL), "study.material",
                             MATERIAL_LABELS)
    return {"name": name, "dim": int(dim), "output": None if output is None else str(output),
            "material": material}


def _sampling(raw: Mapping, dim: int) -> dict:
    _check_keys(raw, ("method", "n", "seed", *REFINE_KEYS), "sampling")
    method = raw.get("method", "grid")
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"sampling.method: unknown method {method!r}; expected one of "
                         f"{', '.join(METHODS)}")
    if method != "refine":
        for key in REFINE_KEYS:
            if key in raw:
                raise ValueError(f"sampling.{key}: only used by method 'refine'; remove it")
    if method in ("grid", "refine"):
        why = ("a grid's size is the product of its axes" if method == "grid" else
               "the coarse grid is set by the n of the refined axes")
        for key in ("n", "seed"):
            if key in raw:
                raise ValueError(f"sampling.{key}: not used by method {method!r} ({why}); "
                                 "remove it")
        return {"method": method, **_refine_settings(raw, dim)} if method == "refine" else {
            "method": method}
    if "n" not in raw:
        raise ValueError(f"sampling.n: required for method {method!r} (number of cases)")
    n = checks.positive_int(raw["n"], "sampling.n")
    if method == "sobol" and n > SOBOL_MAX_CASES:
        raise ValueError(f"sampling.n: a Sobol' sequence has at most 2**30 points, got {n}")
    if n > MAX_CASES:
        raise ValueError(f"sampling.n: at most 2**62 - 1 cases (case ids are int64), got {n}")
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"sampling.seed: expected an integer >= 0, got {seed!r}")
    return {"method": method, "n": n, "seed": int(seed)}


def refine_criteria() -> tuple[str, ...]:
    """Values of ``sampling.criterion``: ``"regime"`` and the numeric summary columns."""
    return ("regime", *(name for name, dtype, _, _ in SUMMARY_COLUMNS
                        if dtype in ("float64", "int64")))


def _refine_settings(raw: Mapping, dim: int) -> dict:
    """axes, max_depth, criterion (and tolerance) of method 'refine'."""
    axes = raw.get("axes")
    allowed = (*NUMERIC_AXES[dim], *(r for r, a in RATIO_AXES.items() if a in NUMERIC_AXES[dim]),
               "lam")
    if axes is None:
        raise ValueError("sampling.axes: required by method 'refine' (the 2 or 3 parameter "
                         "axes to refine, e.g. [\"G\", \"aspect_b\"])")
    if (not isinstance(axes, (list, tuple)) or not 2 <= len(axes) <= 3
            or not all(isinstance(name, str) for name in axes)):
        raise ValueError(f"sampling.axes: expected a list of 2 or 3 axis names, got {axes!r}")
    for i, name in enumerate(axes):
        if name in axes[:i]:
            raise ValueError(f"sampling.axes: {name!r} is repeated; axes must be distinct")
        if name not in allowed:
            close = difflib.get_close_matches(name, allowed, n=1, cutoff=0.5)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"sampling.axes: {name!r} is not a numeric parameter axis of a "
                             f"{dim}-D study{hint}; expected some of {', '.join(allowed)}")
    if "max_depth" not in raw:
        raise ValueError("sampling.max_depth: required by method 'refine' (number of "
                         "refinement levels after the coarse grid, e.g. 5)")
    depth = raw["max_depth"]
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)) or depth < 0:
        raise ValueError(f"sampling.max_depth: expected an integer >= 0, got {depth!r}")
    criterion = raw.get("criterion", "regime")
    criteria = refine_criteria()
    if not isinstance(criterion, str) or criterion not in criteria:
        close = difflib.get_close_matches(str(criterion), criteria, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"sampling.criterion: {criterion!r} is neither 'regime' nor a numeric "
                         f"summary column{hint}")
    out = {"axes": list(axes), "max_depth": int(depth), "criterion": criterion}
    if criterion == "regime":
        if "tolerance" in raw:
            raise ValueError("sampling.tolerance: only used with a column criterion, not with "
                             "criterion = 'regime' (cells split where the regime changes)")
        return out
    if "tolerance" not in raw:
        raise ValueError(f"sampling.tolerance: required by criterion {criterion!r} (cells "
                         "whose corner values differ by more than it are split)")
    tolerance = _positive(raw["tolerance"], "sampling.tolerance")
    if not math.isfinite(tolerance):
        raise ValueError(f"sampling.tolerance: must be finite, got {tolerance}")
    return {**out, "tolerance": tolerance}


def _check_refined_axes(sampling: dict, params: dict, dim: int) -> None:
    """Refined axes are range tables, lam only alone with 'mixed', and the lattice fits."""
    points = []
    for name in sampling["axes"]:
        field = f"parameters.{name}"
        if name not in (*sampled_axes(params, dim), "lam"):
            instead = (_RATIO_OF[name] if _RATIO_OF.get(name) in params else
                       params[name] if isinstance(params.get(name), str) else
                       RATIO_AXES.get(name))
            raise ValueError(f"sampling.axes: {name!r} is not an axis of this study's "
                             f"parameters; refine {instead!r}, the axis given for it")
        if name == "lam" and (params["flow"] != ["mixed"] or "velocity_gradient" in params):
            raise ValueError("sampling.axes: 'lam' can only be refined when parameters.flow = "
                             "'mixed' is the only flow (no other flow, no velocity_gradient)")
        axis = params[name]
        if not isinstance(axis, dict):
            raise ValueError(f"{field}: refined (sampling.axes), so it must be a range table "
                             f"{{ log = [low, high], n = N }} or {{ linear = [low, high], "
                             f"n = N }} with N coarse grid points, got {axis!r}")
        count = (axis["n"] - 1) * 2 ** sampling["max_depth"] + 1
        if count > REFINE_MAX_POINTS:
            raise ValueError(f"sampling.max_depth: the finest lattice of {field} would have "
                             f"{count:,} points, more than 2**20 + 1; lower max_depth or "
                             f"{field}.n")
        points.append(count)
    outer = [axis_length(params[name]) for name in sampled_axes(params, dim)
             if name not in sampling["axes"]]
    slices = math.prod(outer) * (1 if "lam" in sampling["axes"] else flow_axis_length(params))
    if slices * math.prod(points) > MAX_CASES:
        raise ValueError(f"sampling.max_depth: the finest lattices have "
                         f"{slices * math.prod(points):.3g} nodes in all ({slices:,} "
                         "combination(s) of the other axes), more than 2**62 - 1 (case ids "
                         "are int64); lower max_depth or the number of values")
    coarse = slices * math.prod(params[name]["n"] for name in sampling["axes"])
    if coarse > REFINE_MAX_COARSE:
        raise ValueError(f"sampling.axes: the coarse grid has {coarse:,} nodes ({slices:,} "
                         "combination(s) of the other axes x the coarse points of the refined "
                         "ones), more than 2**22: a refinement holds its cells in memory; use "
                         "fewer values, or sampling.method = 'grid'")


def _axis(raw, field: str, method: str, rule):
    """Canonical axis: a list of distinct values, or a range table ``{kind: [lo, hi], n}``."""
    if isinstance(raw, Mapping):
        return _range(raw, field, method, rule)
    values = list(raw) if isinstance(raw, (list, tuple)) else [raw]
    if not values:
        raise ValueError(f"{field}: empty list")
    values = [rule(value, field) for value in values]
    repeated = sorted({v for v in values if values.count(v) > 1})
    if repeated:
        raise ValueError(f"{field}: repeated value(s) {repeated}; values must be distinct")
    return values


def _range(raw: Mapping, field: str, method: str, rule) -> dict:
    _check_keys(raw, ("linear", "log", "n"), field)
    kinds = [kind for kind in ("linear", "log") if kind in raw]
    if len(kinds) != 1:
        raise ValueError(f"{field}: a range table needs exactly one of 'linear' or 'log'")
    kind = kinds[0]
    bounds = raw[kind]
    if not isinstance(bounds, (list, tuple)) or len(bounds) != 2:
        raise ValueError(f"{field}.{kind}: expected [low, high], got {bounds!r}")
    low, high = (rule(bound, f"{field}.{kind}") for bound in bounds)
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"{field}.{kind}: range bounds must be finite, got [{low}, {high}]; "
                         "list an infinite value instead (e.g. [5.0, 50.0, inf])")
    if not low < high:
        raise ValueError(f"{field}.{kind}: expected low < high, got [{low}, {high}]")
    if kind == "log" and low <= 0.0:
        raise ValueError(f"{field}.log: log spacing needs bounds > 0, got [{low}, {high}]")
    out = {kind: [low, high]}
    if method in ("grid", "refine"):
        if "n" not in raw:
            what = ("number of values" if method == "grid" else
                    "number of values; on a refined axis, of coarse grid points")
            raise ValueError(f"{field}.n: required by the {method} method ({what})")
        n = raw["n"]
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ValueError(f"{field}.n: expected an integer >= 2 (use a number for a single "
                             f"value), got {n!r}")
        out["n"] = int(n)
    elif "n" in raw:
        raise ValueError(f"{field}.n: not used by sampling.method = {method!r}, which draws "
                         "continuously in the range; remove it")
    return out


def _matrices(raw, dim: int) -> list:
    field = "parameters.velocity_gradient"
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{field}: expected a matrix or a list of matrices of numbers") from None
    if arr.ndim == 2:
        arr = arr[np.newaxis]
    if arr.ndim != 3 or len(arr) == 0:
        raise ValueError(f"{field}: expected a matrix or a list of matrices, got shape "
                         f"{arr.shape}")
    matrices = [check_velocity_gradient(m, dim, name=f"{field}[{i}]").tolist()
                for i, m in enumerate(arr)]
    for i, m in enumerate(matrices):
        if m in matrices[:i]:
            raise ValueError(f"{field}[{i}]: repeats an earlier matrix; matrices must be distinct")
    return matrices


def _flow_axis(raw: Mapping, dim: int, method: str) -> dict:
    field = "parameters.flow"
    matrices = _matrices(raw["velocity_gradient"], dim) if "velocity_gradient" in raw else []
    names = raw.get("flow", [] if matrices else ["shear"])
    names = [names] if isinstance(names, str) else names
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{field}: expected a flow name or a list of names, got {names!r}")
    if not names and not matrices:
        raise ValueError(f"{field}: no flow; give flow names or parameters.velocity_gradient")
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ValueError(f"{field}: {name!r} is repeated; names must be distinct")
        try:
            resolve_flow(name, 0.0 if name == "mixed" else None, None, dim)
        except ValueError as exc:
            raise _renamed(exc, field) from None
    out = {"flow": list(names)}
    if "mixed" in names:
        if "lam" not in raw:
            raise ValueError("parameters.lam: required by flow 'mixed' (values in [-1, 1])")
        out["lam"] = _axis(raw["lam"], "parameters.lam", method, _lam)
    elif "lam" in raw:
        raise ValueError(f"parameters.lam: only used by flow 'mixed', not in {field} = {names}")
    if matrices:
        out["velocity_gradient"] = matrices
    return out


def _parameters(raw, dim: int, method: str, material: str = DEFAULT_MATERIAL) -> dict:
    if raw is None:
        raise ValueError("parameters: missing section; parameters.G is required")
    _check_keys(raw, PARAMETER_KEYS, "parameters")
    protocol = checks.choice(raw.get("protocol", "steady"), "parameters.protocol",
                             STUDY_PROTOCOLS)
    protocol_axes = _protocol_axes(raw, protocol, method)
    if "De" in protocol_axes:
        raw = {name: value for name, value in raw.items() if name != "De"}
        raw["G"] = protocol_axes.pop("De")  # validated; marked below
    elif "G" not in raw:
        raise ValueError("parameters.G: required (viscous/elastic stress ratio, > 0)")
    if material == "gent" and "Jm" not in raw:
        raise ValueError("parameters.Jm: required by study.material = 'gent' (its "
                         "extensibility, the limit of I1 - 3: > 0, or inf for none)")
    if dim == 2:
        for name, missing in _NOT_IN_2D.items():
            field = f"parameters.{name}"
            if name in raw and (isinstance(raw[name], str) or _axis(
                    raw[name], field, method, AXIS_RULES[name]) != [AXIS_DEFAULTS[name]]):
                raise ValueError(f"{field}: a 2-D study has no {missing}")
        if "a_over_c" in raw:
            raise ValueError(f"parameters.a_over_c: a 2-D study has no {_NOT_IN_2D['aspect_c']}")
    out = {}
    for name in NUMERIC_AXES[dim]:
        ratio = _RATIO_OF.get(name)
        if ratio in raw:
            if name in raw:
                raise ValueError(f"parameters.{ratio}: gives {name} as its reciprocal; set "
                                 f"{name} or {ratio}, not both")
            out[ratio] = _axis(raw[ratio], f"parameters.{ratio}", method, AXIS_RULES[ratio])
            continue
        value = raw.get(name, AXIS_DEFAULTS.get(name))
        if isinstance(value, str) and any(name in group for group in TIE_GROUPS):
            out[name] = _tie(name, value, raw, dim)
        else:
            out[name] = _axis(value, f"parameters.{name}", method, AXIS_RULES[name])
    if protocol_axes.get("De_given"):
        del protocol_axes["De_given"]
        out["De"] = out.pop("G")
    if material != "gent" and out["Jm"] != [math.inf]:
        raise ValueError(f"parameters.Jm: only study.material = 'gent' has an extensibility; "
                         f"the {material} solid has none (set study.material = 'gent', or "
                         "remove parameters.Jm)")
    out.update(_flow_axis(raw, dim, method))
    if protocol != "steady":  # steady specs (and their hashes) stay as they were
        out["protocol"] = protocol
        out.update(protocol_axes)
    return out


def _protocol_axes(raw: Mapping, protocol: str, method: str) -> dict:
    """The validated axes of the flow protocol (see "Flow protocols" in the module docstring).

    ``De`` (oscillatory, instead of G) comes back under its name with ``De_given`` set.
    """
    given = [name for group in PROTOCOL_AXES[protocol] for name in group]
    for name in ("omega", "strain_amplitude", "t_off", "De"):
        if name in raw and name not in given and not (name == "De" and protocol ==
                                                      "oscillatory"):
            takes = next(p for p, groups in PROTOCOL_AXES.items()
                         if any(name in g for g in groups)) if name != "De" else "oscillatory"
            raise ValueError(f"parameters.{name}: only the {takes} protocol takes {name}; set "
                             f"parameters.protocol = {takes!r}")
    out = {}
    for group in PROTOCOL_AXES[protocol]:
        present = [name for name in group if name in raw]
        if len(present) != 1:
            names = " or ".join(group)
            raise ValueError(f"parameters.{group[0]}: the {protocol} protocol takes "
                             f"{names}{', one of them' if len(group) > 1 else ''}")
        name = present[0]
        out[name] = _axis(raw[name], f"parameters.{name}", method, AXIS_RULES[name])
    if "De" in raw:
        if "G" in raw:
            raise ValueError("parameters.De: gives G = De / omega; set G or De, not both")
        out["De"] = _axis(raw["De"], "parameters.De", method, AXIS_RULES["De"])
        out["De_given"] = True
    return out


def protocol_axis_names(params: Mapping) -> tuple[str, ...]:
    """The protocol's axes a validated study gives, in grid order (after the numeric axes)."""
    protocol = params.get("protocol", "steady")
    return tuple(name for group in PROTOCOL_AXES[protocol] for name in group if name in params)


_RATIO_OF = {axis: ratio for ratio, axis in RATIO_AXES.items()}


def _tie(name: str, target: str, raw: Mapping, dim: int) -> str:
    """``name = "target"``: ``name`` takes the value of ``target`` in every case."""
    field = f"parameters.{name}"
    group = next(group for group in TIE_GROUPS if name in group)
    allowed = [other for other in group if other != name and other in NUMERIC_AXES[dim]]
    if target not in allowed:
        close = difflib.get_close_matches(target, allowed, n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        try:
            float(target)
            hint = " (a number must be written without quotes)"
        except ValueError:
            pass
        raise ValueError(f"{field}: a string ties the axis to another one, which must be "
                         f"one of {', '.join(allowed) or 'none in this dimension'}; got "
                         f"{target!r}{hint}")
    if isinstance(raw.get(target), str):
        raise ValueError(f"{field}: tied to {target!r}, which is itself tied to "
                         f"{raw[target]!r}; tie both to {raw[target]!r}")
    return target


def sampled_axes(params: Mapping, dim: int) -> tuple[str, ...]:
    """The numeric axes that are sampled, in grid order (the flow axis follows them).

    Each axis of :data:`NUMERIC_AXES`, or the ratio given in its place (``a_over_b`` for
    ``aspect_b``); a tied axis is left out: it follows the axis it names.
    """
    out = []
    for name in NUMERIC_AXES[dim]:
        if _RATIO_OF.get(name) in params:
            out.append(_RATIO_OF[name])
        elif name == "G" and "De" in params:
            out.append("De")
        elif not isinstance(params[name], str):
            out.append(name)
    return (*out, *protocol_axis_names(params))


def grid_axis_names(params: Mapping, dim: int) -> tuple[str, ...]:
    """The names of a grid's axes in grid order, as the plots address them.

    :data:`NUMERIC_AXES` (an axis given as a ratio or tied keeps its name; G given as ``De``
    is ``De``), the protocol's axes, then ``flow``.
    """
    numeric = tuple("De" if name == "G" and "De" in params else name
                    for name in NUMERIC_AXES[dim])
    return (*numeric, *protocol_axis_names(params), "flow")


def ratio_columns(params: Mapping) -> tuple[str, ...]:
    """The ratio axes a study gives (``a_over_b``, ``a_over_c``), in that order."""
    return tuple(ratio for ratio in RATIO_AXES if ratio in params)


def case_values(params: Mapping, dim: int, sampled: Mapping) -> dict:
    """Per-case values of every numeric case column from those of the sampled axes.

    An axis given as a ratio is its reciprocal (``aspect_b = 1 / a_over_b``); a tied axis
    has the values of the axis it names. The ratios are kept as columns of their own.
    """
    values = dict(sampled)
    for ratio, axis in RATIO_AXES.items():
        if ratio in values:
            values[axis] = 1.0 / values[ratio]
    for name in NUMERIC_AXES[dim]:
        if name in params and isinstance(params[name], str):
            values[name] = values[params[name]]
    if params.get("protocol") == "oscillatory":
        # omega or its reciprocal strain_amplitude; G or the Deborah number De = omega G.
        if "omega" in values:
            values["strain_amplitude"] = 1.0 / np.asarray(values["omega"], dtype=float)
        else:
            values["omega"] = 1.0 / np.asarray(values["strain_amplitude"], dtype=float)
        if "De" in values:
            values["G"] = np.asarray(values["De"], dtype=float) / values["omega"]
        else:
            values["De"] = values["omega"] * np.asarray(values["G"], dtype=float)
    return values


def axis_length(axis) -> int:
    """Number of grid values of a canonical axis (list or range table)."""
    return axis["n"] if isinstance(axis, Mapping) else len(axis)


def flow_axis_length(params: Mapping) -> int:
    """Entries of the flow axis: one per flow name ("mixed": one per lam value), per matrix."""
    return (sum(axis_length(params["lam"]) if name == "mixed" else 1 for name in params["flow"])
            + len(params.get("velocity_gradient", [])))


def _check_grid_size(params: Mapping, dim: int) -> None:
    """A grid must be indexable by int64 case ids: at most :data:`MAX_CASES` cases."""
    lengths = {name: axis_length(params[name]) for name in sampled_axes(params, dim)}
    lengths["flow"] = flow_axis_length(params)
    n = math.prod(lengths.values())
    if n > MAX_CASES:
        product = " x ".join(f"{name} {length:,}" for name, length in lengths.items()
                             if length > 1)
        raise ValueError(f"parameters: the grid has {n:.3g} cases ({product}), more than "
                         "2**62 - 1, the most that int64 case ids can number; use fewer "
                         "values or sampling.method = 'random' or 'sobol'")


def _settings(raw: Mapping, section: str, defaults: Mapping, rules: Mapping) -> dict:
    _check_keys(raw, tuple(defaults), section)
    return {key: rules[key](raw.get(key, default), f"{section}.{key}")
            for key, default in defaults.items()}


def _plot(raw, extra_columns=(), protocol="steady") -> dict | None:
    """The optional [plot] section: a phase diagram drawn after the run."""
    if raw is None:
        return None
    _check_keys(raw, (*PLOT_DEFAULTS, *PLOT_SWITCHES), "plot")
    columns = [c[0] for c in (*CASE_COLUMNS, *PROTOCOL_CASE_COLUMNS[protocol],
                              *PROTOCOL_SUMMARY_COLUMNS[protocol])] + list(extra_columns)
    out = {}
    for key in PLOT_SWITCHES:
        if key in raw:
            out[key] = checks.boolean(raw[key], f"plot.{key}")
    for key, default in PLOT_DEFAULTS.items():
        value = raw.get(key, default)
        if value is None:
            if default is None and key in ("x", "y"):
                raise ValueError(f"plot.{key}: required (a column name, e.g. 'G')")
            out[key] = None
            continue
        if not isinstance(value, str) or not value:
            raise ValueError(f"plot.{key}: expected a non-empty string, got {value!r}")
        if key in ("x", "y", "color", "facet") and value not in columns:
            hint = difflib.get_close_matches(value, columns, n=1)
            raise ValueError(f"plot.{key}: unknown column {value!r}"
                             + (f"; did you mean {hint[0]!r}?" if hint else ""))
        out[key] = value
    file = Path(out["file"])
    if not file.is_absolute() and len(file.parts) == 1 and not file.name.startswith(("_", ".")):
        raise ValueError(f"plot.file: {out['file']!r} would sit among the part files, where "
                         "pandas.read_parquet(DIR) would try to read it; start the name with "
                         "'_' (e.g. '_phase.png') or give a path outside the directory")
    if file.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ValueError(f"plot.file: expected a .png, .pdf or .svg file, got {out['file']!r}")
    return out


def _output(raw: Mapping) -> dict:
    _check_keys(raw, ("chunk_size",), "output")
    size = raw.get("chunk_size", 0)
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 0:
        raise ValueError(f"output.chunk_size: expected an integer >= 0 (0 = automatic), "
                         f"got {size!r}")
    return {"chunk_size": int(size)}


# --- public functions -----------------------------------------------------------------------

def validate(raw: Mapping) -> dict:
    """Check every field of a raw study spec and fill in the defaults.

    Parameters
    ----------
    raw : Mapping
        Sections as parsed from TOML (the format: ``docs/study-format.md``).

    Returns
    -------
    dict
        The canonical spec: all seven sections (``plot`` None when absent), every setting
        present, numbers as float (or int for counts), a number axis as a one-element list,
        3-D-only axes left out in 2-D, and ``study.output`` None when not given.

    Raises
    ------
    ValueError
        With a message starting with the dotted name of the offending field.
    """
    if not isinstance(raw, Mapping):
        raise ValueError(f"spec: expected a table of sections, got {type(raw).__name__}")
    _check_keys(raw, SECTIONS, "")
    for name, section in raw.items():
        if name == "plot" and section is None:  # as validate() returns it: a spec validates
            continue                            # to itself
        if not isinstance(section, Mapping):
            raise ValueError(f"{name}: expected a table [{name}], got {section!r}")
    study = _study(raw.get("study"))
    sampling = _sampling(raw.get("sampling", {}), study["dim"])
    parameters = _parameters(raw.get("parameters"), study["dim"], sampling["method"],
                             study["material"])
    if sampling["method"] == "refine":
        _check_refined_axes(sampling, parameters, study["dim"])
    elif sampling["method"] == "grid":
        _check_grid_size(parameters, study["dim"])
    integration = _settings(raw.get("integration", {}), "integration", INTEGRATION_DEFAULTS,
                            INTEGRATION_RULES)
    # The dimension's default, stored explicitly (it selects the stepper of every case).
    integration["stiff_below_G"] = stiff_threshold(integration["stiff_below_G"], study["dim"])
    protocol = parameters.get("protocol", "steady")
    if protocol != "oscillatory" and not math.isfinite(integration["t_end"]):
        raise ValueError("integration.t_end: must be finite (only an oscillatory study may run "
                         "until classification.max_cycles), got inf")
    classification = _settings(raw.get("classification", {}), "classification",
                               PROTOCOL_CLASSIFICATION_DEFAULTS[protocol], CLASSIFICATION_RULES)
    if protocol == "steady" and classification["transient"] >= integration["t_end"]:
        raise ValueError(f"classification.transient: must be < integration.t_end "
                         f"({integration['t_end']}), got {classification['transient']}")
    if protocol == "cessation":
        _check_t_off(parameters["t_off"], integration["t_end"])
    return {"study": study, "parameters": parameters, "sampling": sampling,
            "integration": integration, "classification": classification,
            "output": _output(raw.get("output", {})),
            "plot": _plot(raw.get("plot"), ratio_columns(parameters), protocol)}


def _check_t_off(axis, t_end: float) -> None:
    """Every t_off of a cessation study lies before t_end."""
    high = axis[next(k for k in ("linear", "log") if k in axis)][1] if isinstance(
        axis, Mapping) else max(axis)
    if high > t_end:
        raise ValueError(f"parameters.t_off: must not exceed integration.t_end ({t_end}), "
                         f"got {high}")


def read_spec(source) -> tuple[dict, str]:
    """Validated spec and its TOML text, from a study file path or a dict.

    Parameters
    ----------
    source : str, os.PathLike or Mapping
        Path of a TOML study file, or the spec as a dict.

    Returns
    -------
    spec : dict
        See :func:`validate`.
    text : str
        The file's text as written, or for a dict the TOML rendering of the validated spec
        (:func:`to_toml`); stored as ``_spec.toml`` next to the results.
    """
    if isinstance(source, Mapping):
        spec = validate(source)
        return spec, to_toml(spec)
    if not isinstance(source, (str, os.PathLike)):
        raise TypeError(f"spec: expected a path or a dict, got {type(source).__name__}")
    path = Path(source)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    return validate(raw), text


def resolve_output(spec: dict, out=None) -> Path:
    """The output directory: ``out`` if given, else ``study.output`` (relative to the cwd)."""
    if out is not None:
        return Path(out).absolute()
    if spec["study"]["output"] is None:
        raise ValueError("study.output: no output directory; set study.output in the spec or "
                         "pass out= (on the command line: --out DIR)")
    return Path(spec["study"]["output"]).absolute()


def canonical(spec: dict) -> dict:
    """The part of a validated spec that determines the dataset.

    All but ``study.output`` and the ``[plot]`` section, which do not change the results, and
    the particle's constitution where it is the seed paper's (``study.material``
    neo-Hookean, ``parameters.viscosity_ratio = [0]``, ``parameters.Jm = [inf]``) and the
    settings of :data:`OPTIONAL_SETTINGS` at their defaults: a study that does not use them
    keeps the canonical form, and the hash, it had before they existed.
    """
    out = {section: dict(table) for section, table in spec.items() if section != "plot"}
    del out["study"]["output"]
    if out["study"].get("material") == DEFAULT_MATERIAL:
        del out["study"]["material"]
        if out["parameters"].get("Jm") == [math.inf]:
            del out["parameters"]["Jm"]
    if out["parameters"].get("viscosity_ratio") == [0.0]:
        del out["parameters"]["viscosity_ratio"]
    for section, name in OPTIONAL_SETTINGS:  # left out at their default: the hash of a spec
        if out[section][name] == DEFAULTS_OF[section][name]:  # written before they existed
            del out[section][name]                            # is unchanged
    return out


def canonical_json(spec: dict) -> str:
    """Canonical JSON of a validated spec: sorted keys, no spaces, ``inf`` as ``"inf"``."""
    return json.dumps(_json_safe(canonical(spec)), sort_keys=True, separators=(",", ":"),
                      allow_nan=False)


def spec_hash(spec: dict) -> str:
    """First 16 hex digits of the SHA-256 of :func:`canonical_json`."""
    return hashlib.sha256(canonical_json(spec).encode()).hexdigest()[:HASH_LENGTH]


def spec_from_json(text: str) -> dict:
    """Validated spec from its canonical JSON (as stored in the Parquet metadata)."""
    return validate(json.loads(text))


def _json_safe(obj):
    if isinstance(obj, dict):
        return {key: _json_safe(value) for key, value in obj.items()}
    if isinstance(obj, list):
        return [_json_safe(value) for value in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return "inf" if obj > 0 else str(obj)
    return obj


def to_toml(spec: dict) -> str:
    """Render a validated spec as a study file that :func:`read_spec` reads back."""
    lines = []
    for section in SECTIONS:
        if spec.get(section) is None:
            continue
        lines.append(f"[{section}]")
        lines += [f"{key} = {_toml_value(value)}" for key, value in spec[section].items()
                  if value is not None]
        lines.append("")
    return "\n".join(lines)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return json.dumps(value)  # JSON string escapes are valid TOML basic strings
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def describe(spec: dict) -> list[tuple[str, str]]:
    """Human-readable ``(field, summary)`` lines of a validated spec, for ``info`` and logs."""
    study, sampling, params = spec["study"], spec["sampling"], spec["parameters"]
    method = sampling["method"]
    refined = sampling.get("axes", [])
    if method == "grid":
        how = "grid (cartesian product)"
    elif method == "refine":
        split = ("the regime changes" if sampling["criterion"] == "regime" else
                 f"{sampling['criterion']} varies by more than {sampling['tolerance']:g}")
        how = (f"refine {' x '.join(refined)} to depth {sampling['max_depth']}, splitting "
               f"cells where {split}; other axes: one refinement per combination")
    else:
        how = f"{method}, {sampling['n']:,} cases, seed {sampling['seed']}"
    lines = [("study", f"{study['name']} ({study['dim']}-D)"), ("sampling", how)]
    if study.get("material", DEFAULT_MATERIAL) != DEFAULT_MATERIAL:
        lines.append(("material", study["material"]))
    for name in (*NUMERIC_AXES[study["dim"]], "lam"):
        ratio = _RATIO_OF.get(name)
        if params.get(name) == [AXIS_DEFAULTS.get(name)] and name in ("viscosity_ratio", "Jm"):
            continue  # the seed paper's particle: not worth a line
        if ratio in params:
            lines.append((ratio, _describe_axis(params[ratio], method, ratio in refined)
                          + f" ({name} = 1/{ratio})"))
        elif isinstance(params.get(name), str):
            lines.append((name, f"same as {params[name]} in every case"))
        elif name in params:
            lines.append((name, _describe_axis(params[name], method, name in refined)))
    if "De" in params:
        lines.append(("De", _describe_axis(params["De"], method, "De" in refined)
                      + " (G = De / omega)"))
    if "protocol" in params:
        lines.append(("protocol", params["protocol"]))
        for name in protocol_axis_names(params):
            lines.append((name, _describe_axis(params[name], method, name in refined)))
    flows = list(params["flow"])
    if "velocity_gradient" in params:
        flows.append(f"{len(params['velocity_gradient'])} explicit matrix(es)")
    lines.append(("flow", ", ".join(flows)))
    for section in ("integration", "classification"):
        lines.append((section, ", ".join(f"{k}={_short(v)}" for k, v in spec[section].items())))
    size = spec["output"]["chunk_size"]
    lines.append(("chunk_size", str(size) if size else "automatic"))
    return lines


def _describe_axis(axis, method: str, refined: bool = False) -> str:
    gridded = method in ("grid", "refine")
    if isinstance(axis, dict):
        kind = "log" if "log" in axis else "linear"
        low, high = axis[kind]
        if gridded:
            spacing = "log-spaced" if kind == "log" else "linearly spaced"
            what = "coarse grid values, refined" if refined else "values"
            return f"{axis['n']} {spacing} {what} in [{low:g}, {high:g}]"
        return f"{'log-uniform' if kind == 'log' else 'uniform'} in [{low:g}, {high:g}]"
    shown = ", ".join(f"{v:g}" for v in axis[:6]) + (", ..." if len(axis) > 6 else "")
    if len(axis) == 1:
        return shown
    return f"{len(axis)} values: {shown}" if gridded else f"one of {shown}"


def _short(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value).lower()
