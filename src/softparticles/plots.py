"""Phase diagrams of study results with matplotlib (no pyplot, no display needed).

:func:`phase_diagram` draws one result column over two parameters: the regime (or any other
label column) as fixed discrete colours with a legend, a numeric column (``mu_int_mean``,
``period``, ...) as a colour map with a colorbar. Grid data are drawn as cells, one rectangle
per case centred on the sampled point; scattered (random, Sobol') data as points. Refined data
(``sampling.method = "refine"``, plotted over two refined axes) are drawn as one rectangle per
node, as wide as a cell of the node's level and centred on it, finer levels on top: the
finest nodes along a boundary show it at the finest resolution, while a coarse node covers
the uniform region around it. ``boundary=True`` draws the lines between neighbouring nodes
(grid points, or nodes one finest spacing apart) whose regime differs.

Grid data stay cells when filtered to any subset: the cells sit on the study's grid (from
``df.attrs``), so a gap left by a filter stays a gap. Several studies combined with
:func:`softparticles.datasets.combine` are drawn over the union of their grids. A numeric colour
column of both signs, or a signed quantity (``mu_int_*``, ``N1_*``, ``N2_*``, ...), gets a
diverging colour map centred at 0; a log axis spanning less than two decades gets plain
tick labels (0.2, 0.5, 1, ...).
"""

from __future__ import annotations

import difflib
import functools
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from .datasets import specs_of
from .study.refine import COORDINATE_COLUMNS, Lattice, boundary_pairs
from .study.schema import (
    CASE_COLUMNS,
    PROTOCOL_CASE_COLUMNS,
    PROTOCOL_SUMMARY_COLUMNS,
    REGIME_LABELS,
    STATUS_LABELS,
    SUMMARY_COLUMNS,
)


class PlotWarning(UserWarning):
    """A study finished, but the phase diagram of its ``[plot]`` section could not be drawn."""


#: One colour per regime, always the same (Okabe-Ito palette, colour-blind safe).
REGIME_COLORS = {
    "steady": "#0072B2",
    "trembling": "#E69F00",
    "tumbling": "#009E73",
    "stretching": "#D55E00",
    "undetermined": "#BBBBBB",
    "failed": "#000000",
}
NAN_COLOR = "#E4E4E4"
BOUNDARY_STYLE = {"color": "black", "linewidth": 0.9}
#: Case parameters: the columns that can vary across a study.
PARAMETERS = ("G", "viscosity_ratio", "material", "Jm", "aspect_b", "aspect_c", "theta0_deg",
              "phi0_deg", "psi0_deg", "flow", "lam", "omega", "strain_amplitude", "De", "t_off")
#: Parameters of an oscillatory study that depend on each other: ``strain_amplitude = 1/omega``
#: and ``De = omega G``, so any two of G, De and the frequency fix the third.
_FREQUENCY = frozenset({"omega", "strain_amplitude"})
#: Readable axis labels; other columns get their name and units.
LABELS = {
    "G": "G",
    "viscosity_ratio": "κ (viscosity ratio)",
    "material": "material",
    "Jm": "J_m (Gent extensibility)",
    "aspect_b": "b/a (initial)",
    "aspect_c": "c/a (initial)",
    "theta0_deg": "θ₀ (deg)",
    "phi0_deg": "φ₀ (deg)",
    "psi0_deg": "ψ₀ (deg)",
    "lam": "λ (flow type)",
    "flow": "flow",
    "regime": "regime",
    "status": "solver status",
    "period": "period (1/rate)",
    "half_period": "half period (1/rate)",
    "settling_time": "settling time (1/rate)",
    "t_stop": "t_stop (1/rate)",
    "mu_int_mean": "intrinsic viscosity μ_int (mean)",
    "N1_mean": "N₁ (mean)",
    "N2_mean": "N₂ (mean)",
    "omega1_mean": "b/a (mean)",
    "omega2_mean": "c/a (mean)",
    "omega1_final": "b/a (final)",
    "omega2_final": "c/a (final)",
    "theta_mean": "θ (mean, rad)",
    "theta_amp": "θ amplitude (rad)",
    "theta_rate": "dθ/dt (mean, rad/time)",
    "aspect_max": "largest a_max/a_min",
    "omega": "ω (rate)",
    "strain_amplitude": "strain amplitude γ₀",
    "De": "De = ω G",
    "t_off": "t_off (1/rate)",
    "eta_prime": "η' (intrinsic)",
    "eta_double_prime": "η'' (intrinsic)",
    "I3_I1": "I₃/I₁",
    "recovery_time": "recovery time (1/rate)",
}
_UNITS = {name: units for name, _, units, _ in (
    *CASE_COLUMNS, *SUMMARY_COLUMNS, *(c for cs in PROTOCOL_CASE_COLUMNS.values() for c in cs),
    *(c for cs in PROTOCOL_SUMMARY_COLUMNS.values() for c in cs))}
AUTO_FACET_MAX = 6  # facet automatically on one leftover parameter with at most this many values
MAX_FACETS = 24
LOG_DECADES = 2.0  # log axis when positive values span more than this many decades
TITLE_CHARS_PER_PANEL = 48  # title wrapping, at the default font size
TITLE_CHARS_PER_INCH = 11
LEGEND_WIDTH_INCHES = 2.3
GRID_FILL = 0.5  # data without a grid spec are drawn as cells if they fill this much of one
GRID_SNAP_RTOL = 1e-9  # values this close to a grid study's axis value lie on it
#: Columns whose sign means something: a diverging colour map centred at 0, whatever the data.
SIGNED_COLUMNS = ("mu_int_mean", "mu_int_final", "N1_mean", "N1_final", "N2_mean", "N2_final",
                  "theta_rate", "log_aspect_rate", "lam")
DIVERGING_CMAP = "RdBu_r"


def label(column: str) -> str:
    """Axis label of a column: a readable name with symbol, or the name with its units."""
    if column in LABELS:
        return LABELS[column]
    units = _UNITS.get(column, "")
    return f"{column} ({units})" if units not in ("", "1") else column


def phase_diagram(df: pd.DataFrame, x: str, y: str, color: str = "regime", logx=None,
                  logy=None, ax=None, facet=None, boundary: bool = False):
    """Draw ``color`` over the ``x``-``y`` plane of a study's results.

    Parameters
    ----------
    df : pandas.DataFrame
        Results, e.g. ``softparticles.load(DIR)`` (possibly filtered with ``df.query``), or
        several studies' results combined with :func:`softparticles.datasets.combine`.
    x, y : str
        Numeric columns for the axes, usually parameters (``"G"``, ``"aspect_b"``, ...).
    color : str
        Column shown as colour: ``"regime"`` (fixed colour per regime), another label column
        (discrete colours), or a numeric one (colour map; NaN in light grey). A numeric
        column of both signs, or one of :data:`SIGNED_COLUMNS`, gets the diverging map
        :data:`DIVERGING_CMAP` with limits symmetric about 0 (white at 0).
    logx, logy : bool, optional
        Log axis; by default when the study sampled the column on a ``log`` range (from
        ``df.attrs["spec"]``) or its values are positive and span more than two decades.
    ax : matplotlib.axes.Axes, optional
        Draw into this axes (one panel, no facets); a new figure by default.
    facet : str, optional
        One panel per value of this column. By default, if exactly one other parameter varies
        and takes at most 6 values, the panels are made over it.
    boundary : bool
        Draw the boundary: a line across every edge between two neighbours whose ``color``
        label differs (for a numeric ``color``: whose ``regime`` differs). Neighbours are
        adjacent grid points (of the study's grid, so any subset of a grid works), or for
        refined data nodes one finest lattice spacing apart, so the line follows the finest
        cells along the boundary. Needs grid data, or refined data over two refined axes.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        Unknown (with the closest names) or non-numeric columns, no rows, other parameters
        varying on a grid (cells would overlap): then filter (``df.query``, CLI ``--where``) or
        facet; ``boundary`` for data without neighbours (random or Sobol' sampling, refined
        data over an axis that was not refined), saying which.
    """
    from matplotlib.figure import Figure

    for name, column in (("x", x), ("y", y), ("color", color)):
        _check_column(df, column, name, numeric=name != "color")
    if facet is not None:
        _check_column(df, facet, "facet", numeric=False)
        if facet in (x, y):
            raise ValueError(f"facet: must differ from x and y, got {facet!r}")
        if ax is not None:
            raise ValueError("ax: cannot draw several facets into one axes; leave out facet")
    if df.empty:
        raise ValueError("df: no rows to plot")
    logx = _auto_log(df, x) if logx is None else _checked_log(df[x], logx, "logx")
    logy = _auto_log(df, y) if logy is None else _checked_log(df[y], logy, "logy")
    if facet is None and ax is None:
        leftover = _varied(df, exclude=(x, y))
        if len(leftover) == 1 and df[leftover[0]].nunique(dropna=False) <= AUTO_FACET_MAX:
            facet = leftover[0]
    panels = _panels(df, facet)
    scale = _ColorScale(df[color], color)
    boundary_column = None
    if boundary:
        boundary_column = color if scale.discrete else "regime"
        _check_column(df, boundary_column, "boundary", numeric=False)
    specs = specs_of(df)

    if ax is None:
        ncols = min(len(panels), 3)
        nrows = math.ceil(len(panels) / ncols)
        fig = Figure(figsize=(2.2 + 4.2 * ncols, 1.0 + 3.6 * nrows), layout="constrained")
        axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
        for unused in axes[len(panels):]:
            unused.set_visible(False)
        axes = axes[:len(panels)]
    else:
        fig, axes = ax.figure, [ax]
    projected = set()
    for axis, (title, part) in zip(axes, panels, strict=True):
        projected |= _draw_panel(axis, part, x, y, scale, (x, y, facet), (logx, logy), specs,
                                 boundary_column)
        axis.set_xscale("log" if logx else "linear")
        axis.set_yscale("log" if logy else "linear")
        if logx:
            _readable_log_ticks(axis.xaxis, *axis.get_xlim())
        if logy:
            _readable_log_ticks(axis.yaxis, *axis.get_ylim())
        if title:
            axis.set_title(title, fontsize="medium")
        axis.set_xlabel(label(x))
        axis.set_ylabel(label(y))
        if ax is None:
            axis.label_outer()
    scale.add_key(fig, list(axes), inside=ax is not None, boundary=boundary_column)
    lines = _title_lines(df, exclude=(x, y, facet), projected=sorted(projected))
    if panels[0][0] is None:  # one panel: over the axes, clear of a legend on the right
        axes[0].set_title(_wrapped(lines, TITLE_CHARS_PER_PANEL), fontsize="medium")
    elif lines:
        width = fig.get_figwidth() - 2 * LEGEND_WIDTH_INCHES
        fig.suptitle(_wrapped(lines, int(TITLE_CHARS_PER_INCH * width)), fontsize="medium")
    return fig


# --- checks ---------------------------------------------------------------------------------

def _check_column(df, column, name: str, numeric: bool) -> None:
    if column not in df.columns:
        names = [str(c) for c in df.columns]
        close = difflib.get_close_matches(str(column), names, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"{name}: unknown column {column!r}{hint}; available: "
                         f"{', '.join(names)}")
    if numeric and not (pd.api.types.is_numeric_dtype(df[column])
                        and not pd.api.types.is_bool_dtype(df[column])):
        raise ValueError(f"{name}: column {column!r} is not numeric")


def _auto_log(df: pd.DataFrame, column: str) -> bool:
    """Log axis for a column a study sampled on a log range, or by :func:`_log_scale`."""
    axes = [spec.get("parameters", {}).get(column) for spec in specs_of(df)]
    if any(isinstance(axis, dict) and "log" in axis for axis in axes):
        v = df[column].to_numpy(dtype=float)
        return bool(np.all(v[np.isfinite(v)] > 0))
    return _log_scale(df[column], column)


def _log_scale(values: pd.Series, name: str) -> bool:
    """Whether the values are positive and span more than LOG_DECADES decades."""
    v = values.to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    return bool(v.size and v.min() > 0 and np.log10(v.max() / v.min()) > LOG_DECADES)


def _checked_log(values: pd.Series, log, name: str) -> bool:
    v = values.to_numpy(dtype=float)
    if log and np.any(v[np.isfinite(v)] <= 0):
        raise ValueError(f"{name}: a log axis needs values > 0")
    return bool(log)


def _varied(df: pd.DataFrame, exclude) -> list[str]:
    """Parameters (other than ``exclude``) that take more than one value in ``df``.

    Parameters that ``exclude`` determines are not counted: omega and strain_amplitude fix each
    other, and two of G, De and the frequency fix the third.
    """
    exclude = set(exclude)
    if exclude & _FREQUENCY:
        exclude |= _FREQUENCY
    if ("G" in exclude) + ("De" in exclude) + bool(exclude & _FREQUENCY) >= 2:
        exclude |= {"G", "De", *_FREQUENCY}
    return [p for p in PARAMETERS
            if p in df.columns and p not in exclude and df[p].nunique(dropna=False) > 1]


def _value_text(value) -> str:
    return f"{value:g}" if isinstance(value, (float, np.floating)) else str(value)


def _panels(df: pd.DataFrame, facet) -> list[tuple[str | None, pd.DataFrame]]:
    if facet is None:
        return [(None, df)]
    groups = [(f"{label(facet)} = {_value_text(value)}", part)
              for value, part in df.groupby(facet, sort=True, observed=True, dropna=False)]
    if len(groups) > MAX_FACETS:
        raise ValueError(f"facet: {facet!r} has {len(groups)} values, more than {MAX_FACETS} "
                         "panels; filter first")
    return groups


# --- colours --------------------------------------------------------------------------------

class _ColorScale:
    """Discrete colours for labels (fixed for regimes) or a colour map for numbers."""

    def __init__(self, values: pd.Series, column: str):
        import matplotlib as mpl
        from matplotlib.colors import LogNorm, Normalize

        self.column = column
        self.discrete = not (pd.api.types.is_numeric_dtype(values)
                             and not pd.api.types.is_bool_dtype(values))
        if self.discrete:
            self.categories = _categories(values)
            palette = mpl.colormaps["tab10"].colors
            self.colors = [REGIME_COLORS.get(c, "#777777") if column == "regime"
                           else palette[i % len(palette)]
                           for i, c in enumerate(self.categories)]
            counts = values.astype(object).value_counts()
            self.counts = {c: int(counts.get(c, 0)) for c in self.categories}
            return
        v = values.to_numpy(dtype=float)
        finite = v[np.isfinite(v)]
        self.has_nan = finite.size < v.size
        lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        self.signed = column in SIGNED_COLUMNS or bool(lo < 0.0 < hi)
        if self.signed:  # white at 0, the same colour strength for +x and -x
            limit = max(abs(lo), abs(hi)) or 1.0
            self.norm = Normalize(-limit, limit)
            cmap = DIVERGING_CMAP
        else:
            log = _log_scale(values, "color")
            self.norm = LogNorm(lo, hi) if log else Normalize(lo, hi if hi > lo else lo + 1.0)
            cmap = "viridis"
        self.cmap = mpl.colormaps[cmap].with_extremes(bad=NAN_COLOR)
        self.mappable = None

    def codes(self, values: pd.Series) -> np.ndarray:
        """Float codes (category index) or values, NaN where undefined."""
        if not self.discrete:
            return values.to_numpy(dtype=float)
        index = {c: i for i, c in enumerate(self.categories)}
        return np.array([index.get(v, np.nan) for v in values.astype(object)], dtype=float)

    def mesh_style(self) -> dict:
        if not self.discrete:
            return {"cmap": self.cmap, "norm": self.norm}
        from matplotlib.colors import BoundaryNorm, ListedColormap

        k = len(self.categories)
        return {"cmap": ListedColormap(self.colors),
                "norm": BoundaryNorm(np.arange(-0.5, k), k)}

    def add_key(self, fig, axes, inside: bool, boundary: str | None = None) -> None:
        """Legend (discrete) or colorbar (numeric) for all panels; a boundary line's entry."""
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        if self.discrete:
            handles = [Patch(color=col, label=f"{cat} ({self.counts[cat]})")
                       for cat, col in zip(self.categories, self.colors, strict=True)
                       if self.counts[cat]]
            title = label(self.column)
        else:
            fig.colorbar(self.mappable, ax=axes, label=label(self.column), shrink=0.9)
            handles = [Patch(color=NAN_COLOR, label="undefined (NaN)")] if self.has_nan else []
            title = None
        if boundary is not None:
            handles.append(Line2D([], [], **BOUNDARY_STYLE, label=f"{label(boundary)} boundary"))
        if not handles:
            return
        where = "upper" if self.discrete else "lower"  # below a colorbar
        if inside:
            axes[0].legend(handles=handles, title=title, loc=f"{where} left",
                           bbox_to_anchor=(1.02, 1.0 if self.discrete else 0.0),
                           fontsize="small")
        else:
            fig.legend(handles=handles, title=title, loc=f"outside right {where}",
                       fontsize="small")


def _categories(values: pd.Series) -> list:
    if values.name == "regime" or values.name == "status":
        labels = REGIME_LABELS if values.name == "regime" else STATUS_LABELS
        extra = sorted(set(values.astype(object)) - set(labels), key=str)
        return [*labels, *extra]
    if isinstance(values.dtype, pd.CategoricalDtype):
        return list(values.cat.categories)
    return sorted(set(values.astype(object)), key=str)


# --- drawing --------------------------------------------------------------------------------

def _draw_panel(ax, part: pd.DataFrame, x: str, y: str, scale: _ColorScale, exclude, logs,
                specs: list, boundary_column) -> set:
    """Cells for grid or refined data, points otherwise; returns the parameters projected over."""
    leftover = _varied(part, exclude)
    xs, ys = part[x].to_numpy(dtype=float), part[y].to_numpy(dtype=float)
    overlapping = pd.DataFrame({"x": xs, "y": ys}).duplicated().any()
    if leftover and overlapping:
        varied = ", ".join(f"{p} ({part[p].nunique(dropna=False)} values)" for p in leftover)
        raise ValueError(
            f"facet: besides x = {x} and y = {y}, other parameters vary: {varied}. Pick a "
            f'slice, e.g. where "{leftover[0]} == {_value_text(part[leftover[0]].iloc[0])}" '
            "(pandas query; CLI --where), or make panels with facet (CLI --facet)")
    codes = scale.codes(part[scale.column])
    refined = _refined_axes(part, specs, x, y)
    if refined is not None:
        lattice, pair = refined
        coords = part[[COORDINATE_COLUMNS[a] for a in pair]].to_numpy(dtype=np.int64)
        _draw_refined(ax, coords, part["refine_level"].to_numpy(), lattice, pair, codes, scale)
        edges = tuple(functools.partial(_lattice_edge, lattice, a) for a in pair)
        labels = part[boundary_column].to_numpy(dtype=object) if boundary_column else None
    else:
        grids = [_grid_values(specs, name, values) for name, values in ((x, xs), (y, ys))]
        on_grid = all(grid is not None for grid in grids)
        if on_grid:
            (ux, xs), (uy, ys) = grids
        else:  # no grid spec: the distinct values, if the points fill their grid
            ux, uy = np.unique(xs), np.unique(ys)
            on_grid = not overlapping and len(part) >= GRID_FILL * ux.size * uy.size
        if leftover or not on_grid:
            if boundary_column is not None:
                raise ValueError(_no_neighbours(specs, x, y, leftover))
            _draw_points(ax, xs, ys, codes, scale)
            return set(leftover)
        # Repeated points (the same case in two combined studies) are drawn once: the last.
        last = ~pd.DataFrame({"x": xs, "y": ys}).duplicated(keep="last").to_numpy()
        xs, ys, codes = xs[last], ys[last], codes[last]
        xe, ye = _draw_cells(ax, xs, ys, (ux, logs[0]), (uy, logs[1]), codes, scale)
        coords = np.stack([np.searchsorted(ux, xs), np.searchsorted(uy, ys)], axis=1)
        edges = tuple(functools.partial(_grid_edge, e) for e in (xe, ye))
        labels = (part[boundary_column].to_numpy(dtype=object)[last] if boundary_column
                  else None)
    if boundary_column is not None:
        _draw_boundary(ax, coords, labels, edges)
    return set(leftover)


def _grid_values(specs: list, column: str, values: np.ndarray):
    """Grid values of ``column`` over the studies' grids, and ``values`` snapped onto them.

    The sorted union of the values the grid studies sampled ``column`` at, so that cells keep
    their grid size and neighbours stay neighbours whatever subset is drawn. None if a study
    is not a grid, does not sample ``column`` on its own axis, or ``values`` are off the grid.
    """
    from .study.sampling import axis_values

    if not specs or any(spec.get("sampling", {}).get("method") != "grid" for spec in specs):
        return None
    grids = []
    for spec in specs:
        axis = spec.get("parameters", {}).get(column)
        if not (isinstance(axis, list) or (isinstance(axis, dict) and "n" in axis)):
            return None
        grids.append(np.asarray(axis_values(axis), dtype=float))
    grid = np.unique(np.concatenate(grids))
    if grid.size == 0 or not np.all(np.isfinite(values)):
        return None
    nearest = np.clip(np.searchsorted(grid, values), 1, max(grid.size - 1, 1))
    below = grid[nearest - 1]
    above = grid[np.minimum(nearest, grid.size - 1)]
    snapped = np.where(np.abs(values - below) <= np.abs(above - values), below, above)
    if not np.allclose(snapped, values, rtol=GRID_SNAP_RTOL, atol=0.0):
        return None  # values the grids do not hold
    return grid, snapped


def _no_neighbours(specs: list, x: str, y: str, leftover) -> str:
    """Why ``boundary`` cannot be drawn: which data have no neighbouring points."""
    methods = {spec.get("sampling", {}).get("method") for spec in specs}
    if leftover:
        why = (f"besides x = {x} and y = {y}, other parameters vary ({', '.join(leftover)}); "
               "select one value of each (pandas query; CLI --where) or facet over it")
    elif methods and methods <= {"random", "sobol"}:
        why = "these points are scattered (random or Sobol' sampling)"
    elif "refine" in methods:
        axes = sorted({a for spec in specs for a in spec.get("sampling", {}).get("axes", [])})
        why = (f"refined data have neighbours over the refined axes only ({', '.join(axes)}, "
               "of one study); plot x and y among them")
    else:
        why = (f"these points do not lie on a grid of their {x} and {y} values (less than "
               f"{GRID_FILL:.0%} of it is filled)")
    return f"boundary: needs grid or refined data (neighbouring points); {why}"


def _refined_axes(part: pd.DataFrame, specs: list, x: str, y: str):
    """``(Lattice, (axis of x, axis of y))`` for refined data over two refined axes, else None.

    Only for the data of one study: the lattices of two refinements need not match.
    """
    if len(specs) != 1 and any(spec != specs[0] for spec in specs):
        return None
    spec = specs[0] if specs else {}
    sampling = spec.get("sampling", {})
    axes = sampling.get("axes", [])
    if sampling.get("method") != "refine" or x not in axes or y not in axes:
        return None
    pair = (axes.index(x), axes.index(y))
    if any(name not in part.columns
           for name in ("refine_level", *(COORDINATE_COLUMNS[a] for a in pair))):
        return None
    return Lattice(spec), pair


def _lattice_edge(lattice, axis: int, index) -> np.ndarray:
    """Parameter value at a fractional index of a refined axis, clipped to the lattice."""
    return lattice.coordinate(axis, np.clip(index, 0, lattice.shape[axis] - 1))


def _grid_edge(edges: np.ndarray, index) -> np.ndarray:
    """Grid cell edge at a half-integer index: ``i - 0.5`` is edges[i], ``i + 0.5`` edges[i+1]."""
    return edges[(np.asarray(index) + 0.5).astype(np.int64)]


def _edges(values: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around sorted sample points: midpoints, and half a step beyond the ends."""
    v = np.log10(values) if log else values
    if v.size == 1:
        half = 0.25 if log else max(0.5 * abs(v[0]), 0.5)
        edges = np.array([v[0] - half, v[0] + half])
    else:
        mid = 0.5 * (v[1:] + v[:-1])
        edges = np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])
    return 10.0**edges if log else edges


def _draw_cells(ax, xs, ys, x_axis, y_axis, codes, scale: _ColorScale):
    """Grid cells; returns the cell edges along x and y."""
    (ux, logx), (uy, logy) = x_axis, y_axis
    # Edges are midpoints in the axis's own scale, so cells look regular on log axes too.
    xe, ye = _edges(ux, logx), _edges(uy, logy)
    present = np.zeros((uy.size, ux.size), dtype=bool)
    grid = np.full((uy.size, ux.size), np.nan)
    ix, iy = np.searchsorted(ux, xs), np.searchsorted(uy, ys)
    present[iy, ix] = True
    grid[iy, ix] = codes
    undefined = present & np.isnan(grid)
    if undefined.any():
        ax.pcolormesh(xe, ye, np.ma.masked_where(~undefined, np.zeros_like(grid)),
                      cmap=_single(NAN_COLOR), shading="flat")
    mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(grid), shading="flat",
                         **scale.mesh_style())
    scale.mappable = mesh
    # The axes span the cells drawn: a filter zooms in, the grid keeps its spacing and gaps.
    cols = np.flatnonzero(present.any(axis=0))
    rows = np.flatnonzero(present.any(axis=1))
    ax.set_xlim(xe[cols[0]], xe[cols[-1] + 1])
    ax.set_ylim(ye[rows[0]], ye[rows[-1] + 1])
    return xe, ye


def _draw_refined(ax, coords: np.ndarray, levels: np.ndarray, lattice, pair, codes,
                  scale: _ColorScale) -> None:
    """One rectangle per node, a cell of its level wide, coarse levels first (finer on top).

    The rectangles are clipped to the lattice, so the picture covers exactly the refined box.
    """
    from matplotlib.collections import PolyCollection

    half = 2.0 ** (lattice.max_depth - levels - 1)  # in finest lattice spacings
    (x0, x1), (y0, y1) = ((_lattice_edge(lattice, a, coords[:, k] - half),
                           _lattice_edge(lattice, a, coords[:, k] + half))
                          for k, a in enumerate(pair))
    order = np.argsort(levels, kind="stable")
    corners = np.stack([np.stack(corner, axis=-1) for corner in
                        ((x0, y0), (x1, y0), (x1, y1), (x0, y1))], axis=1)
    style = scale.mesh_style()
    cells = PolyCollection(corners[order], array=np.ma.masked_invalid(codes[order]),
                           cmap=style["cmap"].with_extremes(bad=NAN_COLOR), norm=style["norm"],
                           linewidths=0, antialiaseds=False)
    ax.add_collection(cells)
    scale.mappable = cells
    ax.set_xlim(x0.min(), x1.max())
    ax.set_ylim(y0.min(), y1.max())


def _draw_boundary(ax, coords: np.ndarray, labels: np.ndarray, edges) -> None:
    """A line across each edge between lattice neighbours of different label.

    ``edges`` maps a half-integer lattice index to the data coordinate, per axis.
    """
    from matplotlib.collections import LineCollection

    first, second = boundary_pairs(coords, labels)
    lower = coords[first].astype(float)
    along = (coords[second] != coords[first]).argmax(axis=1)  # the axis the pair differs on
    segments = np.empty((len(first), 2, 2))
    for axis in (0, 1):
        other = 1 - axis
        mask = along == axis
        segments[mask, :, axis] = edges[axis](lower[mask, axis] + 0.5)[:, None]
        segments[mask, 0, other] = edges[other](lower[mask, other] - 0.5)
        segments[mask, 1, other] = edges[other](lower[mask, other] + 0.5)
    ax.add_collection(LineCollection(segments, **BOUNDARY_STYLE), autolim=False)


def _readable_log_ticks(axis, low: float, high: float) -> None:
    """Plain tick labels (0.2, 0.5, 1) on a log axis spanning less than LOG_DECADES decades.

    Matplotlib labels such an axis with few or no decades and minor labels like
    ``2x10^-1``; there, ticks at 1, 2, 5 per decade (or nice linear steps below one decade)
    with ``%g`` labels read better.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    if not (low > 0 and high > low) or math.log10(high / low) >= LOG_DECADES:
        return
    if math.log10(high / low) >= 1.0:
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    else:
        axis.set_major_locator(MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10]))
    axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    axis.set_minor_formatter(NullFormatter())


def _single(color):
    from matplotlib.colors import ListedColormap

    return ListedColormap([color])


def _draw_points(ax, xs, ys, codes, scale: _ColorScale) -> None:
    size = float(np.clip(6000.0 / max(len(xs), 1), 4.0, 40.0))
    if scale.discrete:
        for i, color in enumerate(scale.colors):
            mask = codes == i
            if mask.any():
                ax.scatter(xs[mask], ys[mask], s=size, color=color, linewidths=0)
        return
    scale.mappable = ax.scatter(xs, ys, c=codes, s=size, cmap=scale.cmap, norm=scale.norm,
                                linewidths=0, plotnonfinite=True)


def _title_lines(df: pd.DataFrame, exclude, projected: list[str]) -> list[list[str]]:
    """Study name, the parameters held fixed, and what points are projected over."""
    specs = specs_of(df)
    names = list(dict.fromkeys(spec.get("study", {}).get("name") for spec in specs))
    name = " + ".join(str(n) for n in names if n)
    if specs and all(spec.get("study", {}).get("dim") == 2 for spec in specs):
        exclude = (*exclude, "phi0_deg", "psi0_deg")  # always 0 in 2-D
    fixed = [f"{label(p)} = {_value_text(df[p].dropna().iloc[0])}" for p in PARAMETERS
             if p in df.columns and p not in exclude and df[p].nunique(dropna=True) == 1
             and not _seed_particle(p, df[p].dropna().iloc[0])]
    lines = [[name]] if name else []
    if fixed:
        lines.append(fixed)
    if projected:
        lines.append(["points projected over " + ", ".join(label(p) for p in projected)])
    return lines


def _seed_particle(parameter: str, value) -> bool:
    """Whether ``parameter`` holds the seed paper's particle (kappa 0, neo-Hookean): no title."""
    from .study.schema import LEGACY_VALUES

    return parameter in LEGACY_VALUES and value == LEGACY_VALUES[parameter]


def _wrapped(lines: list[list[str]], width: int) -> str:
    """Join each line's items with ', ', breaking between items to stay within ``width``."""
    out = []
    for items in lines:
        current = ""
        for item in items:
            joined = f"{current}, {item}" if current else item
            if current and len(joined) > width:
                out.append(current + ",")
                joined = item
            current = joined
        out.append(current)
    return "\n".join(out)


def save_study_plot(out, plot: dict, errors: str = "warn") -> Path | None:
    """Draw the phase diagram of a study's ``[plot]`` section and save it.

    Called once a study has finished: a section that cannot be drawn (say, its ``where``
    matches no case) must not turn the finished study into a failure, so by default it warns.

    Parameters
    ----------
    out : str or os.PathLike
        The study's output directory.
    plot : dict
        The validated ``[plot]`` section (x, y, color, where, facet, file; boundary if set).
    errors : str
        ``"warn"`` (default): a section that cannot be drawn issues a :class:`PlotWarning`
        naming the reason and returns None; ``"raise"``: raise the ValueError.

    Returns
    -------
    pathlib.Path or None
        The image written (:func:`study_plot_path`), or None after a warning.
    """
    from .study import load

    if errors not in ("warn", "raise"):
        raise ValueError(f"errors: expected 'warn' or 'raise', got {errors!r}")
    out = Path(out)
    try:
        df = load(out)
        if plot["where"]:
            df = query_cases(df, plot["where"], "plot.where")
        fig = phase_diagram(df, plot["x"], plot["y"], color=plot["color"],
                            facet=plot["facet"], boundary=plot.get("boundary", False))
    except ValueError as exc:
        if errors == "raise":
            raise
        message = str(exc) if str(exc).startswith("plot.") else f"plot: {exc}"
        warnings.warn(f"{message} (the study is complete; draw it with softparticles plot "
                      f"{out})", PlotWarning, stacklevel=2)
        return None
    path = study_plot_path(out, plot)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return path


def study_plot_path(out, plot: dict) -> Path:
    """Where a ``[plot]`` section's image goes: ``plot["file"]``, relative to ``out``."""
    path = Path(plot["file"])
    return path if path.is_absolute() else Path(out) / path


def query_cases(df: pd.DataFrame, where: str, name: str = "where") -> pd.DataFrame:
    """``df.query(where)``; errors and an empty selection as ValueError naming ``name``.

    A misspelt column gets the closest name ("did you mean ...").
    """
    try:
        selected = df.query(where)
    except Exception as exc:  # pandas raises SyntaxError, NameError, TypeError, ...
        hint = ""
        missing = getattr(exc, "args", [""])[0]
        if isinstance(missing, str) and missing.startswith("name '"):
            close = difflib.get_close_matches(missing.split("'")[1], map(str, df.columns), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"{name}: {type(exc).__name__}: {exc}{hint}") from None
    if selected.empty and not df.empty:
        raise ValueError(f"{name}: no case matches {where!r}")
    return selected


def check_plot_section(spec: dict) -> None:
    """Refuse, before a study runs, a ``[plot]`` section that could not be drawn after it.

    Checks what the spec alone decides: x and y numeric columns, facet other than x and y,
    ``where`` a valid query of the study's columns, ``boundary`` only for data with
    neighbours (grid or refined), and on a grid without ``where`` no other parameter varying
    that would need a facet. What depends on the results (a ``where`` matching no case) is
    left to :func:`save_study_plot`, which then warns.

    Raises
    ------
    ValueError
        Naming the field, e.g. ``plot.y: column 'regime' is not numeric``.
    """
    from .study import sink

    plot = spec.get("plot")
    if plot is None:
        return
    columns = sink.columns_of(spec)
    dtypes = {name: dtype for name, dtype, *_ in columns}
    for key in ("x", "y", "color", "facet"):
        value = plot.get(key)
        if value is not None and value not in dtypes:
            close = difflib.get_close_matches(value, list(dtypes), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"plot.{key}: unknown column {value!r}{hint}")
    for key in ("x", "y"):
        if dtypes[plot[key]] not in ("int64", "float64"):
            raise ValueError(f"plot.{key}: column {plot[key]!r} is not numeric")
    if plot.get("facet") in (plot["x"], plot["y"]):
        raise ValueError(f"plot.facet: must differ from x and y, got {plot['facet']!r}")
    if plot.get("where"):
        empty = sink.schema_of(spec).empty_table().to_pandas()
        query_cases(empty, plot["where"], "plot.where")
    method = spec["sampling"]["method"]
    if plot.get("boundary"):
        if method in ("random", "sobol"):
            raise ValueError(f"plot.boundary: needs grid or refined data (neighbouring "
                             f"points); a {method} study's points are scattered")
        refined = spec["sampling"].get("axes", [])
        if method == "refine" and not {plot["x"], plot["y"]} <= set(refined):
            raise ValueError(f"plot.boundary: refined data have neighbours over the refined "
                             f"axes only ({', '.join(refined)}); choose x and y among them")
    if method == "grid" and not plot.get("where"):
        _check_grid_slice(spec, plot)


def _check_grid_slice(spec: dict, plot: dict) -> None:
    """On a grid, parameters other than x, y, facet must be fixed (or one auto facet)."""
    from .study.sampling import grid_shape
    from .study.spec import grid_axis_names

    lengths = dict(zip(grid_axis_names(spec["parameters"], spec["study"]["dim"]),
                       grid_shape(spec), strict=True))
    used = {plot["x"], plot["y"], plot.get("facet")}
    if used & {"flow", "lam"}:  # the flow axis sets both
        used |= {"flow"}
    leftover = [name for name, n in lengths.items() if n > 1 and name not in used]
    if not leftover or (plot.get("facet") is None and len(leftover) == 1
                        and lengths[leftover[0]] <= AUTO_FACET_MAX):
        return
    varied = ", ".join(f"{name} ({lengths[name]} values)" for name in leftover)
    raise ValueError(f"plot.where: besides x = {plot['x']} and y = {plot['y']}, other "
                     f"parameters vary: {varied}; select one value of each with where (e.g. "
                     f"where = \"{leftover[0]} == ...\") or facet over one")
