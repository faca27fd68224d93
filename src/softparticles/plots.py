"""Phase diagrams of study results with matplotlib (no pyplot, no display needed).

:func:`phase_diagram` draws one result column over two parameters: the regime (or any other
label column) as fixed discrete colours with a legend, a numeric column (``mu_int_mean``,
``period``, ...) as a colour map with a colorbar. Grid data are drawn as cells, one rectangle
per case centred on the sampled point; scattered (random, Sobol') data as points.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from .engine import CASE_COLUMNS, REGIME_LABELS, STATUS_LABELS, SUMMARY_COLUMNS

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
#: Case parameters: the columns that can vary across a study.
PARAMETERS = ("G", "aspect_b", "aspect_c", "theta0_deg", "phi0_deg", "psi0_deg", "flow", "lam")
#: Readable axis labels; other columns get their name and units.
LABELS = {
    "G": "G",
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
}
_UNITS = {name: units for name, _, units, _ in (*CASE_COLUMNS, *SUMMARY_COLUMNS)}
AUTO_FACET_MAX = 6  # facet automatically on one leftover parameter with at most this many values
MAX_FACETS = 24
LOG_DECADES = 2.0  # log axis when positive values span more than this many decades
TITLE_CHARS_PER_PANEL = 48  # title wrapping, at the default font size
TITLE_CHARS_PER_INCH = 11
LEGEND_WIDTH_INCHES = 2.3


def label(column: str) -> str:
    """Axis label of a column: a readable name with symbol, or the name with its units."""
    if column in LABELS:
        return LABELS[column]
    units = _UNITS.get(column, "")
    return f"{column} ({units})" if units not in ("", "1") else column


def phase_diagram(df: pd.DataFrame, x: str, y: str, color: str = "regime", logx=None,
                  logy=None, ax=None, facet=None):
    """Draw ``color`` over the ``x``-``y`` plane of a study's results.

    Parameters
    ----------
    df : pandas.DataFrame
        Results, e.g. ``softparticles.load(DIR)`` (possibly filtered with ``df.query``).
    x, y : str
        Numeric columns for the axes, usually parameters (``"G"``, ``"aspect_b"``, ...).
    color : str
        Column shown as colour: ``"regime"`` (fixed colour per regime), another label column
        (discrete colours), or a numeric one (colour map; NaN in light grey).
    logx, logy : bool, optional
        Log axis; by default when the study sampled the column on a ``log`` range (from
        ``df.attrs["spec"]``) or its values are positive and span more than two decades.
    ax : matplotlib.axes.Axes, optional
        Draw into this axes (one panel, no facets); a new figure by default.
    facet : str, optional
        One panel per value of this column. By default, if exactly one other parameter varies
        and takes at most 6 values, the panels are made over it.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        Unknown or non-numeric columns, no rows, or other parameters varying on a grid (cells
        would overlap): then filter (``df.query``, CLI ``--where``) or facet.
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
        projected |= _draw_panel(axis, part, x, y, scale, (x, y, facet), logx, logy)
        axis.set_xscale("log" if logx else "linear")
        axis.set_yscale("log" if logy else "linear")
        if title:
            axis.set_title(title, fontsize="medium")
        axis.set_xlabel(label(x))
        axis.set_ylabel(label(y))
        if ax is None:
            axis.label_outer()
    scale.add_key(fig, list(axes), inside=ax is not None)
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
        raise ValueError(f"{name}: unknown column {column!r}; available: "
                         f"{', '.join(map(str, df.columns))}")
    if numeric and not (pd.api.types.is_numeric_dtype(df[column])
                        and not pd.api.types.is_bool_dtype(df[column])):
        raise ValueError(f"{name}: column {column!r} is not numeric")


def _auto_log(df: pd.DataFrame, column: str) -> bool:
    """Log axis for a column the study sampled on a log range, or by :func:`_log_scale`."""
    axis = (df.attrs.get("spec") or {}).get("parameters", {}).get(column)
    return (isinstance(axis, dict) and "log" in axis) or _log_scale(df[column], column)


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
    """Parameters (other than ``exclude``) that take more than one value in ``df``."""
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
        log = _log_scale(values, "color")
        self.norm = LogNorm(lo, hi) if log else Normalize(lo, hi if hi > lo else lo + 1.0)
        self.cmap = mpl.colormaps["viridis"].with_extremes(bad=NAN_COLOR)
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

    def add_key(self, fig, axes, inside: bool) -> None:
        """Legend (discrete) or colorbar (numeric) for all panels."""
        from matplotlib.patches import Patch

        if self.discrete:
            handles = [Patch(color=col, label=f"{cat} ({self.counts[cat]})")
                       for cat, col in zip(self.categories, self.colors, strict=True)
                       if self.counts[cat]]
            title = label(self.column)
        else:
            fig.colorbar(self.mappable, ax=axes, label=label(self.column), shrink=0.9)
            if not self.has_nan:
                return
            handles, title = [Patch(color=NAN_COLOR, label="undefined (NaN)")], None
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

def _draw_panel(ax, part: pd.DataFrame, x: str, y: str, scale: _ColorScale, exclude, logx,
                logy) -> set:
    """Cells for grid data, points otherwise; returns the parameters projected over."""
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
    ux, uy = np.unique(xs), np.unique(ys)
    is_grid = not leftover and not overlapping and len(part) >= 0.5 * ux.size * uy.size
    if is_grid:
        _draw_cells(ax, xs, ys, (ux, logx), (uy, logy), codes, scale)
    else:
        _draw_points(ax, xs, ys, codes, scale)
    return set(leftover)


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


def _draw_cells(ax, xs, ys, x_axis, y_axis, codes, scale: _ColorScale) -> None:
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
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])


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
    spec = df.attrs.get("spec") or {}
    name = spec.get("study", {}).get("name")
    if spec.get("study", {}).get("dim") == 2:
        exclude = (*exclude, "phi0_deg", "psi0_deg")  # always 0 in 2-D
    fixed = [f"{label(p)} = {_value_text(df[p].dropna().iloc[0])}" for p in PARAMETERS
             if p in df.columns and p not in exclude and df[p].nunique(dropna=True) == 1]
    lines = [[name]] if name else []
    if fixed:
        lines.append(fixed)
    if projected:
        lines.append(["points projected over " + ", ".join(label(p) for p in projected)])
    return lines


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


def save_study_plot(out, plot: dict) -> Path:
    """Draw the phase diagram of a study's ``[plot]`` section and save it.

    Parameters
    ----------
    out : str or os.PathLike
        The study's output directory.
    plot : dict
        The validated ``[plot]`` section (x, y, color, where, facet, file).

    Returns
    -------
    pathlib.Path
        The image written: ``plot["file"]``, relative to ``out`` unless absolute.
    """
    from .study import load

    out = Path(out)
    df = load(out)
    if plot["where"]:
        df = df.query(plot["where"])
        if df.empty:
            raise ValueError(f"plot.where: no case matches {plot['where']!r}")
    fig = phase_diagram(df, plot["x"], plot["y"], color=plot["color"], facet=plot["facet"])
    path = Path(plot["file"])
    path = path if path.is_absolute() else out / path
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return path
