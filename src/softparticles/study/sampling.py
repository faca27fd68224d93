"""The cases of a study, one chunk at a time: grid, random and Sobol' sampling.

(The cases of a ``refine`` study depend on results, level by level: see :mod:`.refine`.)

Everything here is a function of the validated spec (see :mod:`.spec`) and a case or chunk
index, so any process can build any chunk on its own, and the memory and time a chunk takes do
not depend on the size of the study: a grid is indexed with :func:`numpy.unravel_index` and
each axis is evaluated at the chunk's indices only (:func:`axis_values_at`), random draws come
in fixed blocks of :data:`RANDOM_BLOCK` cases, and the Sobol' sequence is fast-forwarded to
the chunk.
"""

from __future__ import annotations

import functools
import math
import warnings
from typing import NamedTuple

import numpy as np
import pandas as pd

from ..flows import mixed_velocity_gradients, resolve_flow
from .schema import CASE_NAMES, PROTOCOL_CASE_COLUMNS
from .spec import (
    MAX_CASES,
    RATIO_AXES,
    axis_length,
    case_values,
    flow_axis_length,
    sampled_axes,
)

RANDOM_BLOCK = 65536
#: Automatic chunk size: at most this many cases per chunk ...
AUTO_CHUNK_MAX = {2: 2048, 3: 256}
#: ... and at least this many, aiming at about AUTO_CHUNKS chunks for small studies.
AUTO_CHUNK_MIN = 64
AUTO_CHUNKS = 8
#: Range axes of at most this many values are built whole (``numpy.linspace`` /
#: ``numpy.geomspace``, cached); longer ones are evaluated at the indices a chunk needs.
WHOLE_AXIS_MAX = 2**20


class Layout(NamedTuple):
    """How a study splits into chunks (a function of the spec only)."""

    n_cases: int
    chunk_size: int
    n_chunks: int

    def bounds(self, chunk: int) -> tuple[int, int]:
        """First and one-past-last case id of ``chunk``."""
        if not 0 <= chunk < self.n_chunks:
            raise IndexError(f"chunk {chunk} out of range: the study has {self.n_chunks} chunks")
        start = chunk * self.chunk_size
        return start, min(start + self.chunk_size, self.n_cases)


def n_cases(spec: dict) -> int:
    """Number of cases of the study (a refine study has none fixed in advance: ValueError)."""
    method = spec["sampling"]["method"]
    if method == "refine":
        raise ValueError("sampling.method: a 'refine' study has no number of cases or chunks "
                         "fixed in advance (each level depends on the results of the level "
                         "before); its levels are planned by softparticles.study.refine and "
                         "run by the local backend")
    if method != "grid":
        return spec["sampling"]["n"]
    n = math.prod(grid_shape(spec))
    if n > MAX_CASES:  # spec.validate refuses it already; this guards a spec built by hand
        raise ValueError(f"parameters: the grid has {n:.3g} cases, more than 2**62 - 1")
    return n


def layout(spec: dict) -> Layout:
    """Number of cases, resolved chunk size (``output.chunk_size = 0``: automatic), chunks."""
    return layout_of(spec, n_cases(spec))


def layout_of(spec: dict, n: int) -> Layout:
    """Chunk layout of ``n`` cases under the spec's ``output.chunk_size`` (0: automatic).

    Also used for each level of a refine study, whose size is known only when it starts.
    """
    size = spec["output"]["chunk_size"]
    if size == 0:
        per_chunk = -(-n // AUTO_CHUNKS)
        per_chunk = -(-per_chunk // AUTO_CHUNK_MIN) * AUTO_CHUNK_MIN
        size = min(AUTO_CHUNK_MAX[spec["study"]["dim"]], max(AUTO_CHUNK_MIN, per_chunk))
    return Layout(n, size, -(-n // size))


def chunk_cases(spec: dict, chunk: int) -> pd.DataFrame:
    """Case table of one chunk (see :func:`cases`)."""
    return cases(spec, *layout(spec).bounds(chunk))


def cases(spec: dict, start: int, stop: int) -> pd.DataFrame:
    """Case table of the case ids ``start <= case_id < stop``.

    Returns
    -------
    pandas.DataFrame
        The columns of :data:`softparticles.study.schema.CASE_COLUMNS`, one row per case in case_id
        order, index 0..stop-start-1.
    """
    total = n_cases(spec)
    if not 0 <= start <= stop <= total:
        raise IndexError(f"cases [{start}, {stop}) out of range: the study has {total} cases")
    ids = np.arange(start, stop, dtype=np.int64)
    if spec["sampling"]["method"] == "grid":
        return _grid_cases(spec, ids)
    return _drawn_cases(spec, ids, _unit_cube(spec, start, stop))


def spread_cases(spec: dict, count: int) -> pd.DataFrame:
    """About ``count`` cases spread over the whole study (for timing a calibration run).

    A grid's first cases all lie in one corner, so the grid is sampled at evenly spaced case
    ids; random and Sobol' cases are spread already, so their first ``count`` cases are used.
    """
    total = n_cases(spec)
    count = min(count, total)
    if spec["sampling"]["method"] != "grid":
        return cases(spec, 0, count)
    # Python integers: exact for any study size (float64 would round ids beyond 2**53).
    ids = sorted({(k * (total - 1) + (count - 1) // 2) // max(count - 1, 1)
                  for k in range(count)})
    return _grid_cases(spec, np.array(ids, dtype=np.int64))


# --- axes -----------------------------------------------------------------------------------

def axis_values(axis) -> np.ndarray:
    """All grid values of a canonical axis (list or range table); see :func:`axis_values_at`."""
    if isinstance(axis, dict):
        return axis_values_at(axis, np.arange(axis["n"]))
    return np.asarray(axis, dtype=float)


def axis_values_at(axis, index) -> np.ndarray:
    """Grid values of a canonical axis at integer indices, without building the whole axis.

    A list axis is indexed. A range table's value ``i`` is that of ``numpy.linspace`` (linear)
    or ``numpy.geomspace`` (log) with its ``n``: axes of up to :data:`WHOLE_AXIS_MAX` values
    are built by numpy itself (once, cached); longer ones with numpy's arithmetic applied to
    the requested indices alone, so a chunk costs the same at any axis length.
    """
    index = np.asarray(index, dtype=np.int64)
    if not isinstance(axis, dict):
        return np.asarray(axis, dtype=float)[index]
    kind = "log" if "log" in axis else "linear"
    low, high = axis[kind]
    if axis["n"] <= WHOLE_AXIS_MAX:
        return _whole_axis(kind, low, high, axis["n"])[index]
    return _range_values_at(kind, low, high, axis["n"], index)


@functools.lru_cache(maxsize=64)
def _whole_axis(kind: str, low: float, high: float, n: int) -> np.ndarray:
    values = np.geomspace(low, high, n) if kind == "log" else np.linspace(low, high, n)
    values.flags.writeable = False
    return values


def _linspace_at(start, stop, n: int, index: np.ndarray) -> np.ndarray:
    """``numpy.linspace(start, stop, n)[index]``, by the same floating-point operations."""
    delta = np.subtract(stop, start)
    step = delta / (n - 1)
    y = index.astype(np.float64)
    y = y / (n - 1) * delta if step == 0 else y * step
    y += start
    y[index == n - 1] = stop
    return y


def _range_values_at(kind: str, low: float, high: float, n: int, index) -> np.ndarray:
    """``numpy.linspace`` / ``numpy.geomspace`` values at ``index`` (numpy's arithmetic)."""
    if kind == "linear":
        return _linspace_at(np.asarray(low), np.asarray(high), n, index)
    # geomspace: powers of 10 of a linspace of the logarithms, with the ends exact.
    values = np.power(10.0, _linspace_at(np.log10(np.asarray(low)), np.log10(np.asarray(high)),
                                         n, index))
    values[index == 0] = low
    values[index == n - 1] = high
    return values


def _varies(axis) -> bool:
    return isinstance(axis, dict) or len(axis) > 1


class FlowAxis:
    """The flow axis of a grid (names in order, "mixed" once per lam value, then matrices).

    Its entries are evaluated at indices (:meth:`entries`), so a lam axis of any length costs
    nothing up front.
    """

    def __init__(self, spec: dict):
        params = spec["parameters"]
        self.dim = spec["study"]["dim"]
        self.lam_axis = params.get("lam")
        names = [*params["flow"], *["matrix"] * len(params.get("velocity_gradient", []))]
        sizes = [axis_length(self.lam_axis) if name == "mixed" else 1 for name in names]
        self.names = np.array(names, dtype=object)
        self.starts = np.cumsum([0, *sizes[:-1]]).astype(np.int64)
        self.length = int(sum(sizes))
        self.gradients = np.array(
            [np.zeros((3, 3)) if name == "mixed" else resolve_flow(name, None, None, self.dim)
             for name in params["flow"]]
            + [np.asarray(matrix, dtype=float) for matrix in params.get("velocity_gradient", [])])

    def entries(self, index):
        """Names, lam (NaN unless mixed) and 3x3 gradients of the entries at ``index``."""
        index = np.asarray(index, dtype=np.int64)
        block = np.searchsorted(self.starts, index, side="right") - 1
        names, gradients = self.names[block], self.gradients[block]
        lams = np.full(index.shape, np.nan)
        mixed = names == "mixed"
        if mixed.any():
            lams[mixed] = axis_values_at(self.lam_axis, index[mixed] - self.starts[block[mixed]])
            gradients[mixed] = mixed_velocity_gradients(lams[mixed])
        return names, lams, gradients


def flow_entries(spec: dict):
    """All entries of the flow axis of a grid: names, lam (NaN unless mixed), 3x3 gradients."""
    axis = FlowAxis(spec)
    return axis.entries(np.arange(axis.length))


def grid_shape(spec: dict) -> tuple[int, ...]:
    """Lengths of the grid axes in grid order (numeric axes, then the flow axis)."""
    params = spec["parameters"]
    lengths = [axis_length(params[name]) for name in sampled_axes(params, spec["study"]["dim"])]
    return (*lengths, flow_axis_length(params))


def _grid_cases(spec: dict, ids: np.ndarray) -> pd.DataFrame:
    params, dim = spec["parameters"], spec["study"]["dim"]
    index = np.unravel_index(ids, grid_shape(spec))
    values = {name: axis_values_at(params[name], index[i])
              for i, name in enumerate(sampled_axes(params, dim))}
    names, lams, gradients = FlowAxis(spec).entries(index[-1])
    return case_frame(ids, case_values(params, dim, values), names, lams, gradients,
                      spec["study"]["material"])


# --- random and Sobol' ------------------------------------------------------------------------

def _coordinates(spec: dict) -> list[str]:
    """What each coordinate of the unit cube drives, in order (only what varies)."""
    params = spec["parameters"]
    coords = [name for name in sampled_axes(params, spec["study"]["dim"])
              if _varies(params[name])]
    if len(params["flow"]) + len(params.get("velocity_gradient", [])) > 1:
        coords.append("flow")
    if "lam" in params and _varies(params["lam"]):
        coords.append("lam")
    return coords


def _unit_cube(spec: dict, start: int, stop: int) -> np.ndarray:
    """Uniform points in [0, 1)^d of cases start..stop-1, each depending on (seed, case_id)."""
    d = len(_coordinates(spec))
    m = stop - start
    if d == 0 or m == 0:
        return np.empty((m, d))
    seed = spec["sampling"]["seed"]
    if spec["sampling"]["method"] == "sobol":
        return _sobol_points(d, seed, start, stop)
    out = np.empty((m, d))
    for block in range(start // RANDOM_BLOCK, (stop - 1) // RANDOM_BLOCK + 1):
        first = block * RANDOM_BLOCK
        rng = np.random.default_rng(np.random.SeedSequence([seed, block]))
        draws = rng.random((RANDOM_BLOCK, d))
        lo, hi = max(start, first), min(stop, first + RANDOM_BLOCK)
        out[lo - start:hi - start] = draws[lo - first:hi - first]
    return out


def _sobol_points(d: int, seed: int, start: int, stop: int) -> np.ndarray:
    """Points ``start .. stop-1`` of the scrambled Sobol' sequence of :func:`_sobol_engine`.

    Point ``k`` of scipy's sequence (Gray-code order) is ``shift XOR`` the direction numbers
    of the set bits of ``gray(k) = k ^ (k >> 1)``, scaled by ``2**-bits``; computing it so
    costs the same for any ``k``, where ``fast_forward(k)`` steps through all ``k`` points.
    The scrambled direction numbers and shift are read from the engine; a scipy without them
    falls back to ``fast_forward`` (same points, slower).
    """
    sobol = _sobol_engine(d, seed)
    directions, shift = getattr(sobol, "_sv", None), getattr(sobol, "_shift", None)
    if directions is None or shift is None or directions.shape != (d, sobol.bits):
        if start:
            sobol.fast_forward(start)
        with warnings.catch_warnings():
            # Chunks need not be powers of 2: the points are the same whatever the chunking.
            warnings.filterwarnings("ignore", message="The balance properties of Sobol")
            return sobol.random(stop - start)
    ids = np.arange(start, stop, dtype=np.uint64)
    gray = ids ^ (ids >> np.uint64(1))
    quasi = np.repeat(shift[np.newaxis, :].astype(np.uint64), len(ids), axis=0)
    for bit in range(sobol.bits):
        has_bit = ((gray >> np.uint64(bit)) & np.uint64(1)).astype(bool)
        quasi[has_bit] ^= directions[:, bit].astype(np.uint64)
    return quasi.astype(np.float64) * (1.0 / 2**sobol.bits)


def _sobol_engine(d: int, seed: int):
    from scipy.stats import qmc

    generator = np.random.default_rng(seed)
    try:
        return qmc.Sobol(d, scramble=True, rng=generator)
    except TypeError:  # scipy < 1.15 names it seed (same stream for a Generator)
        return qmc.Sobol(d, scramble=True, seed=generator)


def _draw(axis, u: np.ndarray) -> np.ndarray:
    """Map uniforms to an axis: uniform or log-uniform in a range, uniform choice in a list."""
    if isinstance(axis, dict):
        if "log" in axis:
            low, high = axis["log"]
            return np.clip(np.exp(np.log(low) + u * np.log(high / low)), low, high)
        low, high = axis["linear"]
        return np.clip(low + u * (high - low), low, high)
    values = np.asarray(axis, dtype=float)
    return values[np.minimum((u * len(values)).astype(np.int64), len(values) - 1)]


def _drawn_cases(spec: dict, ids: np.ndarray, unit: np.ndarray) -> pd.DataFrame:
    params, dim = spec["parameters"], spec["study"]["dim"]
    m = len(ids)
    column = {name: unit[:, i] for i, name in enumerate(_coordinates(spec))}

    def draw(name):
        axis = params[name]
        return _draw(axis, column[name]) if name in column else np.full(m, axis[0])

    values = case_values(params, dim, {name: draw(name) for name in sampled_axes(params, dim)})
    matrices = params.get("velocity_gradient", [])
    option_names = np.array([*params["flow"], *["matrix"] * len(matrices)], dtype=object)
    option_gradients = np.array(
        [resolve_flow(flow, None, None, dim) if flow != "mixed" else np.zeros((3, 3))
         for flow in params["flow"]] + [np.asarray(mat, dtype=float) for mat in matrices])
    pick = np.zeros(m, dtype=np.int64)
    if "flow" in column:
        pick = np.minimum((column["flow"] * len(option_names)).astype(np.int64),
                          len(option_names) - 1)
    names, gradients = option_names[pick], option_gradients[pick]
    lams = np.full(m, np.nan)
    mixed = names == "mixed"
    if mixed.any():
        lams[mixed] = draw("lam")[mixed]
        gradients[mixed] = mixed_velocity_gradients(lams[mixed])
    return case_frame(ids, values, names, lams, gradients, spec["study"]["material"])


def case_frame(ids, values: dict, flows, lams, gradients,
               material: str = "neo_hookean") -> pd.DataFrame:
    """Assemble the case table in the column order of CASE_COLUMNS (2-D defaults filled).

    ``values`` maps numeric axis names to per-case arrays (2-D: without the 3-D-only axes;
    with the ratio axes a study gives, which become columns after CASE_COLUMNS);
    ``flows``, ``lams`` and ``gradients`` (3x3 each) are per case too; ``material`` is the
    study's (``study.material``).
    """
    m = len(ids)
    columns = {"case_id": np.asarray(ids, dtype=np.int64)}
    defaults = {"viscosity_ratio": 0.0, "Jm": np.inf, "aspect_c": np.nan}  # aspect_c: 2-D
    for name in ("G", "viscosity_ratio", "Jm", "aspect_b", "aspect_c", "theta0_deg",
                 "phi0_deg", "psi0_deg"):
        columns[name] = np.asarray(values[name], dtype=float) if name in values else np.full(
            m, defaults.get(name, 0.0))
    columns["material"] = pd.array(np.full(m, material, dtype=object), dtype="string")
    columns["flow"] = pd.array(np.asarray(flows, dtype=object), dtype="string")
    columns["lam"] = np.asarray(lams, dtype=float)
    gradients = np.asarray(gradients, dtype=float).reshape(m, 3, 3)
    for i in range(3):
        for j in range(3):
            columns[f"L0_{i + 1}{j + 1}"] = np.ascontiguousarray(gradients[:, i, j])
    ratios = [ratio for ratio in RATIO_AXES if ratio in values]
    for ratio in ratios:
        columns[ratio] = np.asarray(values[ratio], dtype=float)
    # The flow protocol's columns (schema.PROTOCOL_CASE_COLUMNS), of a study that has one:
    # its axes are among the values (spec.case_values).
    protocol = ("oscillatory" if "omega" in values else "cessation" if "t_off" in values
                else "steady")
    extra = [name for name, *_ in PROTOCOL_CASE_COLUMNS[protocol]]
    for name in extra:
        columns[name] = (pd.array([protocol] * m, dtype="string") if name == "protocol" else
                         np.broadcast_to(np.asarray(values[name], dtype=float), (m,)).copy())
    return pd.DataFrame({name: columns[name] for name in (*CASE_NAMES, *ratios, *extra)})
