"""Adaptive phase-boundary refinement: the lattice, the cases of each level, boundaries.

A ``refine`` study (``sampling.method = "refine"``; format in :mod:`.spec`) evaluates the nodes
of a dyadic lattice level by level: level 0 is the coarse grid, and level ``k + 1`` adds the
nodes of the level-``k`` cells whose corners disagree. Everything here is a pure function of
the spec and of results handed in, so a resumed run recomputes every level's nodes from the
data on disk and gets the same ones:

* :class:`Lattice` -- the finest lattice of a spec: case ids <-> (slice, node coordinates),
  node levels, parameter values and the case table of any case ids;
* :class:`Refinement` -- the case ids of the current level (:meth:`Refinement.case_ids`) and,
  from that level's results, those of the next one (:meth:`Refinement.advance`). A backend
  runs each level's ids in chunks (:func:`softparticles.study.sampling.layout_of`) and writes
  them with :func:`softparticles.study.sink.write_level_chunk`;
* :func:`boundary_pairs`, :func:`boundary_midpoints`, :func:`grid_coordinates` and
  :func:`distance_to` -- the boundary between neighbours of different regime on any integer
  lattice: a refinement's finest lattice or a plain grid.
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import pandas as pd

from ..flows import mixed_velocity_gradients
from .sampling import FlowAxis, axis_values, axis_values_at, case_frame
from .schema import COORDINATE_COLUMNS
from .spec import axis_length, case_values, sampled_axes


@functools.lru_cache(maxsize=16)
def _lattice_values(kind: str, low: float, high: float, count: int) -> np.ndarray:
    values = axis_values({kind: [low, high], "n": count})
    values.flags.writeable = False
    return values


class Lattice:
    """The finest lattice of a refine spec and the case behind every node.

    Parameters
    ----------
    spec : dict
        Validated spec with ``sampling.method = "refine"``.

    Attributes
    ----------
    axes : tuple of str
        The refined axes (``sampling.axes``), in the order of the node coordinates.
    max_depth : int
    step : int
        Finest lattice spacings per coarse cell, ``2**max_depth``.
    shape : tuple of int
        Finest lattice points per refined axis, ``(n - 1) * step + 1``.
    size : int
        Finest lattice points per slice: the case ids of slice ``s`` are ``s * size`` ..
        ``(s + 1) * size - 1``.
    outer_axes : tuple of str
        The other numeric axes, which with the flow axis make the slices.
    n_slices : int
        Combinations of the other axes, each refined on its own.
    """

    def __init__(self, spec: dict):
        sampling, params = spec["sampling"], spec["parameters"]
        if sampling["method"] != "refine":
            raise ValueError(f"sampling.method: expected 'refine', got {sampling['method']!r}")
        self.dim = spec["study"]["dim"]
        self.axes = tuple(sampling["axes"])
        self.max_depth = sampling["max_depth"]
        self.step = 2**self.max_depth
        self.ranges = tuple(params[name] for name in self.axes)
        self.coarse_shape = tuple(axis["n"] for axis in self.ranges)
        self.shape = tuple((n - 1) * self.step + 1 for n in self.coarse_shape)
        self.size = math.prod(self.shape)
        self._params = params
        self._material = spec["study"]["material"]
        self.outer_axes = tuple(name for name in sampled_axes(params, self.dim)
                                if name not in self.axes)
        self._outer_ranges = [params[name] for name in self.outer_axes]
        # With lam refined the flow is "mixed" alone and each node has its own lam.
        self._flows = None if "lam" in self.axes else FlowAxis(spec)
        self.outer_shape = (*(axis_length(axis) for axis in self._outer_ranges),
                            1 if self._flows is None else self._flows.length)
        self.n_slices = math.prod(self.outer_shape)

    # --- ids and coordinates ------------------------------------------------------------------

    def case_ids(self, slices, coords) -> np.ndarray:
        """Case ids of nodes: ``slice * size`` plus the row-major index of ``coords`` (m, d)."""
        coords = np.asarray(coords, dtype=np.int64).reshape(-1, len(self.axes))
        index = np.ravel_multi_index(tuple(coords.T), self.shape)
        return np.asarray(slices, dtype=np.int64) * self.size + index

    def nodes(self, case_ids) -> tuple[np.ndarray, np.ndarray]:
        """Slice indices (m,) and finest lattice coordinates (m, d) of case ids."""
        slices, index = np.divmod(np.asarray(case_ids, dtype=np.int64), self.size)
        return slices, np.stack(np.unravel_index(index, self.shape), axis=1).astype(np.int64)

    def levels(self, coords) -> np.ndarray:
        """Refinement level of nodes: the first level whose lattice holds them.

        A node is on the lattice of level ``L`` when each coordinate is a multiple of
        ``2**(max_depth - L)``, and it is evaluated at that level (or never).
        """
        combined = np.bitwise_or.reduce(np.asarray(coords, dtype=np.int64), axis=1) | self.step
        lowest_bit = combined & -combined
        return (self.max_depth - (np.frexp(lowest_bit.astype(float))[1] - 1)).astype(np.int64)

    def values(self, axis: int) -> np.ndarray:
        """Parameter values at the finest lattice points of refined axis ``axis`` (read-only)."""
        kind = "log" if "log" in self.ranges[axis] else "linear"
        return _lattice_values(kind, *self.ranges[axis][kind], self.shape[axis])

    def coordinate(self, axis: int, index) -> np.ndarray:
        """Parameter value at a fractional lattice index (e.g. cell edges at i +- 0.5)."""
        kind = "log" if "log" in self.ranges[axis] else "linear"
        low, high = self.ranges[axis][kind]
        fraction = np.asarray(index, dtype=float) / (self.shape[axis] - 1)
        if kind == "log":
            return low * (high / low) ** fraction
        return low + (high - low) * fraction

    # --- cases ----------------------------------------------------------------------------------

    def cases(self, case_ids) -> pd.DataFrame:
        """Case table of the given case ids (columns of ``schema.CASE_COLUMNS``, same order)."""
        ids = np.asarray(case_ids, dtype=np.int64)
        slices, coords = self.nodes(ids)
        outer = np.unravel_index(slices, self.outer_shape)
        values = {name: axis_values_at(axis, outer[i])
                  for i, (name, axis) in enumerate(zip(self.outer_axes, self._outer_ranges,
                                                       strict=True))}
        values.update({name: self.values(a)[coords[:, a]] for a, name in enumerate(self.axes)})
        if self._flows is not None:
            names, lams, gradients = self._flows.entries(outer[-1])
        else:
            names = np.full(len(ids), "mixed", dtype=object)
            gradients = np.zeros((len(ids), 3, 3))
            lams = values.pop("lam")
            gradients = mixed_velocity_gradients(lams)
        return case_frame(ids, case_values(self._params, self.dim, values), names, lams,
                          gradients, self._material)

    def lattice_columns(self, case_ids) -> dict[str, np.ndarray]:
        """The refine columns (:data:`.schema.REFINE_COLUMNS`) of the given case ids, as int64."""
        _, coords = self.nodes(case_ids)
        out = {"refine_level": self.levels(coords)}
        out.update({name: coords[:, a]
                    for a, name in enumerate(COORDINATE_COLUMNS[:len(self.axes)])})
        return out


def _offsets(d: int, values) -> np.ndarray:
    """All ``d``-tuples of ``values`` (row-major), as an int64 array (len(values)**d, d)."""
    return np.array(list(itertools.product(values, repeat=d)), dtype=np.int64)


class Refinement:
    """The case ids of each level of a refine study, from the results of the levels before.

    Start with :meth:`case_ids` (level 0: every coarse grid node of every slice); after the
    level's cases are evaluated, :meth:`advance` with their results gives the next level's.
    The node sets depend only on the spec and the results handed in, never on chunking or on
    the order in which results arrive, so a resumed run replays them from the data on disk.

    Parameters
    ----------
    spec : dict
        Validated spec with ``sampling.method = "refine"``.
    """

    def __init__(self, spec: dict):
        self.lattice = lattice = Lattice(spec)
        self.criterion = spec["sampling"]["criterion"]
        self.tolerance = spec["sampling"].get("tolerance")
        self.level = 0
        d = len(lattice.axes)
        lower = np.stack(np.meshgrid(*(np.arange(n - 1) * lattice.step
                                       for n in lattice.coarse_shape), indexing="ij"), axis=-1)
        lower = lower.reshape(-1, d)
        slices = np.arange(lattice.n_slices, dtype=np.int64)
        #: The cells of the current level: slice and lower corner (finest lattice units).
        self._cell_slices = np.repeat(slices, len(lower))
        self._cell_lower = np.tile(lower, (lattice.n_slices, 1))
        nodes = np.stack(np.meshgrid(*(np.arange(n) * lattice.step
                                       for n in lattice.coarse_shape), indexing="ij"), axis=-1)
        nodes = nodes.reshape(-1, d)
        self._ids = np.sort(lattice.case_ids(np.repeat(slices, len(nodes)),
                                             np.tile(nodes, (lattice.n_slices, 1))))
        self._known_ids = np.empty(0, dtype=np.int64)
        self._known_values = np.empty(0, dtype=object if self.criterion == "regime" else float)

    @property
    def finished(self) -> bool:
        """Whether every level is done (after ``max_depth``, or when no cell was split)."""
        return self._ids.size == 0

    def case_ids(self) -> np.ndarray:
        """Sorted case ids of the current level (empty when :attr:`finished`)."""
        return self._ids

    def advance(self, results: pd.DataFrame) -> np.ndarray:
        """Take the current level's results and return the next level's case ids.

        Parameters
        ----------
        results : pandas.DataFrame
            One row per case of the current level (any order), with ``case_id`` and the
            criterion column (``sampling.criterion``).

        Returns
        -------
        numpy.ndarray
            Sorted case ids of the new current level; empty when the refinement is finished.
        """
        if self.finished:
            raise RuntimeError("the refinement is finished; there is no level to advance")
        ids = results["case_id"].to_numpy(dtype=np.int64)
        order = np.argsort(ids, kind="stable")
        if not np.array_equal(ids[order], self._ids):
            raise ValueError(f"results: level {self.level} must hold exactly its "
                             f"{self._ids.size} planned cases, got {ids.size} rows")
        values = self._criterion_values(results)[order]
        merged = np.concatenate([self._known_ids, ids[order]])
        by_id = np.argsort(merged, kind="stable")
        self._known_ids = merged[by_id]
        self._known_values = np.concatenate([self._known_values, values])[by_id]
        if self.level == self.lattice.max_depth:
            self._ids = np.empty(0, dtype=np.int64)
        else:
            self._split(self._disagreeing_cells())
        self.level += 1
        return self._ids

    def _criterion_values(self, results: pd.DataFrame) -> np.ndarray:
        column = results[self.criterion]
        if self.criterion == "regime":
            return np.asarray(column.astype(str), dtype=object)
        return column.to_numpy(dtype=float)

    def _corner_values(self) -> np.ndarray:
        """Criterion values at the corners of the current cells, shape (cells, 2**d)."""
        d = len(self.lattice.axes)
        size = self.lattice.step >> self.level
        corners = self._cell_lower[:, None, :] + size * _offsets(d, (0, 1))[None]
        ids = self.lattice.case_ids(np.repeat(self._cell_slices, 2**d), corners.reshape(-1, d))
        position = np.minimum(np.searchsorted(self._known_ids, ids), self._known_ids.size - 1)
        if not np.array_equal(self._known_ids[position], ids):
            raise RuntimeError(f"level {self.level}: corner nodes without results")
        return self._known_values[position].reshape(len(corners), 2**d)

    def _disagreeing_cells(self) -> np.ndarray:
        """Mask of the current cells to split (their corners disagree under the criterion)."""
        values = self._corner_values()
        if self.criterion == "regime":
            return (values != values[:, :1]).any(axis=1)
        finite = np.isfinite(values)
        partly_defined = finite.any(axis=1) & ~finite.all(axis=1)
        spread = (np.where(finite, values, -np.inf).max(axis=1)
                  - np.where(finite, values, np.inf).min(axis=1))
        return partly_defined | (spread > self.tolerance)

    def _split(self, mask: np.ndarray) -> None:
        """Replace the cells by the children of the masked ones; their new nodes come next."""
        d = len(self.lattice.axes)
        half = (self.lattice.step >> self.level) // 2
        slices, lower = self._cell_slices[mask], self._cell_lower[mask]
        sub_lattice = _offsets(d, (0, 1, 2))
        new_offsets = sub_lattice[(sub_lattice == 1).any(axis=1)]  # all but the corners
        new_nodes = lower[:, None, :] + half * new_offsets[None]
        self._ids = np.unique(self.lattice.case_ids(np.repeat(slices, len(new_offsets)),
                                                    new_nodes.reshape(-1, d)))
        children = _offsets(d, (0, 1))
        self._cell_slices = np.repeat(slices, len(children))
        self._cell_lower = (lower[:, None, :] + half * children[None]).reshape(-1, d)


# --- boundaries on a lattice --------------------------------------------------------------------

def boundary_pairs(coords, labels) -> tuple[np.ndarray, np.ndarray]:
    """Neighbouring lattice points whose labels differ.

    Parameters
    ----------
    coords : array_like of int, shape (m, d)
        Distinct integer lattice coordinates, e.g. a refinement's ``refine_i``, ``refine_j``
        (finest lattice) or a grid's :func:`grid_coordinates`.
    labels : array_like, shape (m,)
        A label per point (regime, ...); missing values (NaN, None) count as one label.

    Returns
    -------
    first, second : numpy.ndarray of int
        Row indices of the pairs: ``coords[second]`` is ``coords[first]`` plus one along one
        axis. Only pairs where both points are present count.
    """
    coords = np.asarray(coords, dtype=np.int64)
    if coords.ndim != 2 or len(coords) != len(labels):
        raise ValueError("coords: expected an (m, d) array with one row per label")
    codes = pd.factorize(pd.Series(np.asarray(labels, dtype=object)), use_na_sentinel=False)[0]
    if coords.size == 0:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    shifted = coords - coords.min(axis=0)
    extent = shifted.max(axis=0) + 2  # a margin, so that the neighbour of the last never wraps
    keys = np.ravel_multi_index(tuple(shifted.T), tuple(extent))
    order = np.argsort(keys)
    sorted_keys = keys[order]
    if np.any(sorted_keys[1:] == sorted_keys[:-1]):
        raise ValueError("coords: repeated lattice points (select one value of the other "
                         "parameters first)")
    firsts, seconds = [], []
    for axis in range(coords.shape[1]):
        target = keys + math.prod(extent[axis + 1:])
        position = np.minimum(np.searchsorted(sorted_keys, target), len(keys) - 1)
        found = np.flatnonzero(sorted_keys[position] == target)
        neighbour = order[position[found]]
        differ = codes[found] != codes[neighbour]
        firsts.append(found[differ])
        seconds.append(neighbour[differ])
    return np.concatenate(firsts), np.concatenate(seconds)


def boundary_midpoints(coords, labels) -> np.ndarray:
    """Midpoints (lattice units, shape (pairs, d)) of the :func:`boundary_pairs`."""
    coords = np.asarray(coords, dtype=float)
    first, second = boundary_pairs(coords, labels)
    return 0.5 * (coords[first] + coords[second])


def grid_coordinates(df: pd.DataFrame, columns) -> np.ndarray:
    """Integer coordinates of grid data: the rank of each row's value among a column's values."""
    return np.stack([np.unique(df[column].to_numpy(), return_inverse=True)[1].reshape(-1)
                     for column in columns], axis=1).astype(np.int64)


def distance_to(points, reference) -> np.ndarray:
    """Largest-coordinate (L-infinity) distance from each point to the nearest reference point.

    ``inf`` for every point when there is no reference point.
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    reference = np.asarray(reference, dtype=float)
    if len(reference) == 0:
        return np.full(len(points), np.inf)
    if len(points) == 0:
        return np.empty(0)
    return cKDTree(reference).query(points, p=np.inf)[0]
