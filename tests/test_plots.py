"""Phase diagrams across datasets, on grid subsets, with signed colours and narrow log axes."""

import warnings

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import LineCollection, QuadMesh

from softparticles import load, run_study
from softparticles.datasets import combine
from softparticles.plots import PlotWarning, check_plot_section, phase_diagram, save_study_plot
from softparticles.study import evaluate as evaluation
from softparticles.study.spec import validate
from study_fakes import fake_evaluate


def study(name, G=None, aspect_b=None, **extra):
    return {"study": {"name": name, "dim": 2},
            "parameters": {"G": G or {"log": [0.01, 10.0], "n": 6},
                           "aspect_b": aspect_b or {"linear": [0.2, 1.0], "n": 4}},
            **extra}


@pytest.fixture
def run(tmp_path, monkeypatch):
    """Run a study dict with the fake evaluate; returns its results."""
    monkeypatch.setattr(evaluation, "evaluate_chunk", fake_evaluate)

    def run_(raw):
        return load(run_study(raw, out=tmp_path / raw["study"]["name"], progress=False))

    return run_


def panel(fig):
    return fig.axes[0]


def boundary_segments(ax):
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(lines) == 1
    return lines[0].get_segments()


# --- combining datasets ---------------------------------------------------------------------

def test_combined_studies_keep_units_specs_and_log_axes(run):
    # Together the two G ranges span 1.3 decades: a log axis only because both sampled log.
    low = run(study("low", G={"log": [0.1, 0.4], "n": 3}))
    high = run(study("high", G={"log": [0.5, 2.0], "n": 3}))
    both = combine([low, high])
    assert len(both) == len(low) + len(high) == both.attrs["n_cases"] == 24
    assert both.attrs["units"] == low.attrs["units"]
    assert both.attrs["specs"] == [low.attrs["spec"], high.attrs["spec"]]
    assert both.attrs["paths"] == [low.attrs["path"], high.attrs["path"]]
    assert both.attrs["spec"] is None  # two different studies
    assert both.regime.dtype == low.regime.dtype  # still the ordered regime labels
    assert panel(phase_diagram(both, "G", "aspect_b")).get_xscale() == "log"
    assert panel(phase_diagram(pd.concat([low, high]), "G", "aspect_b")).get_xscale() == "linear"


def test_boundary_runs_across_combined_studies(run):
    low = run(study("low", G={"log": [0.01, 0.05], "n": 3}))
    high = run(study("high", G={"log": [0.2, 5.0], "n": 3}))
    fig = phase_diagram(combine([low, high]), "G", "aspect_b", boundary=True)
    x = np.array([segment[:, 0] for segment in boundary_segments(panel(fig))])
    vertical = x[np.isclose(x[:, 0], x[:, 1])][:, 0]
    g_low, g_high = np.geomspace(0.01, 0.05, 3), np.geomspace(0.2, 5.0, 3)
    # trembling (G < 0.1) | steady, between the two studies; steady | stretching (G > 3)
    expected = [np.sqrt(g_low[-1] * g_high[0]), np.sqrt(g_high[1] * g_high[2])]
    assert sorted(set(np.round(vertical, 12))) == pytest.approx(expected)


def test_combine_refuses_frames_without_a_study_and_mixed_dimensions(run):
    frame = run(study("one"))
    with pytest.raises(ValueError, match=r"^frames\[1\]: no study spec"):
        combine([frame, pd.DataFrame({"G": [1.0]})])
    three_d = frame.copy()
    three_d.attrs = {**frame.attrs, "spec": {**frame.attrs["spec"],
                                             "study": {"name": "x", "dim": 3}}}
    with pytest.raises(ValueError, match="cannot combine 2-D and 3-D"):
        combine([frame, three_d])


# --- boundaries on subsets, and when there are no neighbours --------------------------------

def test_boundary_on_a_filtered_grid_subset_follows_the_grid(run):
    df = run(study("grid"))
    # An L-shape: the column G = 0.01 and the row b/a = 1, 9 of the 24 grid points.
    part = df.query("G < 0.02 or aspect_b > 0.9")
    fig = phase_diagram(part, "G", "aspect_b", boundary=True)
    ax = panel(fig)
    cells = [c for c in ax.collections if isinstance(c, QuadMesh)][-1]
    assert cells.get_array().count() == 9  # one cell per case, the rest of the grid empty
    g, b = np.geomspace(0.01, 10.0, 6), np.linspace(0.2, 1.0, 4)
    segments = boundary_segments(ax)
    vertical = sorted({round(s[0, 0], 12) for s in segments if np.isclose(s[0, 0], s[1, 0])})
    horizontal = sorted({round(s[0, 1], 12) for s in segments if np.isclose(s[0, 1], s[1, 1])})
    # fake regimes: tumbling (G < 0.1, b/a < 0.5), trembling (G < 0.1), steady, stretching
    assert vertical == pytest.approx([np.sqrt(g[1] * g[2]), np.sqrt(g[4] * g[5])])
    assert horizontal == pytest.approx([0.5 * (b[1] + b[2])])


def test_scattered_data_say_why_there_is_no_boundary(run):
    scattered = run(study("scattered", G={"log": [0.01, 10.0]}, aspect_b={"linear": [0.2, 1.0]},
                          sampling={"method": "random", "n": 30}))
    with pytest.raises(ValueError, match=r"scattered \(random or Sobol' sampling\)"):
        phase_diagram(scattered, "G", "aspect_b", boundary=True)
    no_spec = scattered.copy()
    no_spec.attrs = {}
    with pytest.raises(ValueError, match="do not lie on a grid of their G and aspect_b values"):
        phase_diagram(no_spec, "G", "aspect_b", boundary=True)


# --- colours and ticks ----------------------------------------------------------------------

def mappable(fig):
    return [c for c in panel(fig).collections if isinstance(c, QuadMesh)][-1]


def test_a_signed_quantity_gets_a_diverging_map_centred_at_zero(run):
    df = run(study("signed"))
    df["mu_int_mean"] = df.G - 1.0  # of both signs
    mesh = mappable(phase_diagram(df, "G", "aspect_b", color="mu_int_mean"))
    assert mesh.norm(0.0) == pytest.approx(0.5) and mesh.norm.vmin == -mesh.norm.vmax
    assert mesh.norm.vmax == pytest.approx(9.0)
    assert mesh.cmap.name.startswith("RdBu")
    df["mu_int_mean"] = df.G  # positive here, but a signed quantity: 0 stays the centre
    assert mappable(phase_diagram(df, "G", "aspect_b", color="mu_int_mean")).norm(0.0) == 0.5
    mesh = mappable(phase_diagram(df, "G", "aspect_b", color="t_stop"))  # positive, unsigned
    assert mesh.cmap.name.startswith("viridis") and mesh.norm.vmin == df.t_stop.min()


@pytest.mark.parametrize("G", [{"log": [0.2, 0.8], "n": 4}, {"log": [0.05, 1.0], "n": 5}])
def test_a_narrow_log_axis_gets_plain_tick_labels(run, G):
    fig = phase_diagram(run(study("narrow", G=G)), "G", "aspect_b")
    fig.draw_without_rendering()
    ax = panel(fig)
    low, high = ax.get_xlim()
    assert ax.get_xscale() == "log"
    labels = [t.get_text() for t in ax.get_xticklabels()
              if t.get_text() and low <= t.get_position()[0] <= high]
    assert len(labels) >= 3, labels
    for text in labels:
        assert float(text) > 0, labels  # "0.2", "0.5", "1": no 2x10^-1 in mathtext


def test_a_mistyped_column_gets_the_closest_name(run):
    with pytest.raises(ValueError, match=r"^y: unknown column 'aspct_b' \(did you mean "
                                         r"'aspect_b'\?\)"):
        phase_diagram(run(study("typo")), "G", "aspct_b")


# --- the [plot] section ---------------------------------------------------------------------

def test_a_plot_section_that_cannot_be_drawn_warns_after_the_run(run, tmp_path):
    run(study("done"))
    plot = {"x": "G", "y": "aspect_b", "color": "regime", "where": "G > 100", "facet": None,
            "file": "_phase.png"}
    with pytest.warns(PlotWarning, match=r"plot\.where: no case matches 'G > 100'"):
        assert save_study_plot(tmp_path / "done", plot) is None
    assert not (tmp_path / "done" / "_phase.png").exists()
    with pytest.raises(ValueError, match=r"^plot\.where: no case matches"):
        save_study_plot(tmp_path / "done", plot, errors="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert save_study_plot(tmp_path / "done", {**plot, "where": None}).stat().st_size > 1000


@pytest.mark.parametrize(("changes", "message"), [
    ({"plot": {"x": "G", "y": "status"}}, "plot.y: column 'status' is not numeric"),
    ({"plot": {"x": "G", "y": "aspect_b", "facet": "G"}}, "plot.facet: must differ"),
    ({"plot": {"x": "G", "y": "aspect_b", "where": "G >"}}, "plot.where: SyntaxError"),
    ({"plot": {"x": "G", "y": "aspect_b", "boundary": True}, "parameters": {
        "G": {"log": [0.01, 1.0]}, "aspect_b": 1.0}, "sampling": {"method": "sobol", "n": 8}},
     "plot.boundary: needs grid or refined data"),
    ({"plot": {"x": "G", "y": "aspect_b"}, "parameters": {
        "G": {"log": [0.01, 1.0], "n": 3}, "aspect_b": [0.5, 1.0],
        "theta0_deg": [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]}},
     "plot.where: besides x = G and y = aspect_b, other parameters vary: theta0_deg (7 "
     "values)"),
])
def test_check_plot_section_refuses_what_could_not_be_drawn(changes, message):
    spec = validate({**study("check"), **changes})
    with pytest.raises(ValueError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        check_plot_section(spec)


def test_check_plot_section_accepts_a_slice_or_an_automatic_facet():
    few_angles = {"G": {"log": [0.01, 1.0], "n": 3}, "aspect_b": [0.5, 1.0],
                  "theta0_deg": [0.0, 45.0]}
    for plot in ({"x": "G", "y": "aspect_b"},  # one facet per angle, automatically
                 {"x": "G", "y": "aspect_b", "where": "theta0_deg == 0", "boundary": True}):
        check_plot_section(validate({**study("ok"), "parameters": few_angles, "plot": plot}))
