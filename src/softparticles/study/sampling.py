"""The cases of a study, one chunk at a time: grid, random and Sobol' sampling.

(The cases of a ``refine`` study depend on results, level by level: see :mod:`.refine`.)

Everything here is a function of the validated spec (see :mod:`.spec`) and a case or chunk
index, so any process can build any chunk on its own and memory never depends on the size of
the study: a grid is indexed with :func:`numpy.unravel_index`, random draws come in fixed
blocks of :data:`RANDOM_BLOCK` cases, and the Sobol' sequence is fast-forwarded to the chunk.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np
import pandas as pd

from ..flows import resolve_flow
from .schema import CASE_NAMES
from .spec import NUMERIC_AXES

RANDOM_BLOCK = 65536
#: Automatic chunk size: at most this many cases per chunk ...
AUTO_CHUNK_MAX = {2: 2048, 3: 256}
#: ... and at least this many, aiming at about AUTO_CHUNKS chunks for small studies.
AUTO_CHUNK_MIN = 64
AUTO_CHUNKS = 8
MAX_CASES = 2**62  # case ids are int64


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
    if n >= MAX_CASES:
        raise ValueError(f"parameters: the grid has {n:.3g} cases, more than 2**62")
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
    ids = np.unique(np.linspace(0, total - 1, count).round().astype(np.int64))
    return _grid_cases(spec, ids)


# --- axes -----------------------------------------------------------------------------------

def axis_values(axis) -> np.ndarray:
    """Grid values of a canonical axis (list or range table)."""
    if isinstance(axis, dict):
        if "log" in axis:
            return np.geomspace(*axis["log"], axis["n"])
        return np.linspace(*axis["linear"], axis["n"])
    return np.asarray(axis, dtype=float)


def _varies(axis) -> bool:
    return isinstance(axis, dict) or len(axis) > 1


def flow_entries(spec: dict):
    """The flow axis of a grid: names, lam (NaN unless mixed) and 3x3 gradients per entry."""
    params, dim = spec["parameters"], spec["study"]["dim"]
    names, lams, gradients = [], [], []
    for flow in params["flow"]:
        for lam in axis_values(params["lam"]) if flow == "mixed" else [None]:
            names.append(flow)
            lams.append(np.nan if lam is None else lam)
            gradients.append(resolve_flow(flow, None if lam is None else float(lam), None, dim))
    for matrix in params.get("velocity_gradient", []):
        names.append("matrix")
        lams.append(np.nan)
        gradients.append(np.asarray(matrix, dtype=float))
    return np.array(names, dtype=object), np.array(lams), np.array(gradients)


def grid_shape(spec: dict) -> tuple[int, ...]:
    """Lengths of the grid axes in grid order (numeric axes, then the flow axis)."""
    params = spec["parameters"]
    lengths = [axis["n"] if isinstance(axis, dict) else len(axis)
               for axis in (params[name] for name in NUMERIC_AXES[spec["study"]["dim"]])]
    return (*lengths, len(flow_entries(spec)[0]))


def _grid_cases(spec: dict, ids: np.ndarray) -> pd.DataFrame:
    params, dim = spec["parameters"], spec["study"]["dim"]
    index = np.unravel_index(ids, grid_shape(spec))
    values = {name: axis_values(params[name])[index[i]]
              for i, name in enumerate(NUMERIC_AXES[dim])}
    names, lams, gradients = flow_entries(spec)
    entry = index[-1]
    return case_frame(ids, values, names[entry], lams[entry], gradients[entry])


# --- random and Sobol' ------------------------------------------------------------------------

def _coordinates(spec: dict) -> list[str]:
    """What each coordinate of the unit cube drives, in order (only what varies)."""
    params = spec["parameters"]
    coords = [name for name in NUMERIC_AXES[spec["study"]["dim"]] if _varies(params[name])]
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
        sobol = _sobol_engine(d, seed)
        if start:
            sobol.fast_forward(start)
        with warnings.catch_warnings():
            # Chunks need not be powers of 2: the points are the same whatever the chunking.
            warnings.filterwarnings("ignore", message="The balance properties of Sobol")
            return sobol.random(m)
    out = np.empty((m, d))
    for block in range(start // RANDOM_BLOCK, (stop - 1) // RANDOM_BLOCK + 1):
        first = block * RANDOM_BLOCK
        rng = np.random.default_rng(np.random.SeedSequence([seed, block]))
        draws = rng.random((RANDOM_BLOCK, d))
        lo, hi = max(start, first), min(stop, first + RANDOM_BLOCK)
        out[lo - start:hi - start] = draws[lo - first:hi - first]
    return out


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

    values = {name: draw(name) for name in NUMERIC_AXES[dim]}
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
        for lam in np.unique(lams[mixed]):
            gradients[mixed & (lams == lam)] = resolve_flow("mixed", float(lam), None, dim)
    return case_frame(ids, values, names, lams, gradients)


def case_frame(ids, values: dict, flows, lams, gradients) -> pd.DataFrame:
    """Assemble the case table in the column order of CASE_COLUMNS (2-D defaults filled).

    ``values`` maps numeric axis names to per-case arrays (2-D: without the 3-D-only axes);
    ``flows``, ``lams`` and ``gradients`` (3x3 each) are per case too.
    """
    m = len(ids)
    columns = {"case_id": np.asarray(ids, dtype=np.int64)}
    for name in ("G", "aspect_b", "aspect_c", "theta0_deg", "phi0_deg", "psi0_deg"):
        default = np.nan if name == "aspect_c" else 0.0  # absent only in 2-D
        columns[name] = np.asarray(values[name], dtype=float) if name in values else np.full(
            m, default)
    columns["flow"] = pd.array(np.asarray(flows, dtype=object), dtype="string")
    columns["lam"] = np.asarray(lams, dtype=float)
    gradients = np.asarray(gradients, dtype=float).reshape(m, 3, 3)
    for i in range(3):
        for j in range(3):
            columns[f"L0_{i + 1}{j + 1}"] = np.ascontiguousarray(gradients[:, i, j])
    return pd.DataFrame({name: columns[name] for name in CASE_NAMES})
