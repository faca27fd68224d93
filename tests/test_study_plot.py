"""The optional [plot] section: validated with the spec, drawn after the run, outside the hash."""

import pandas as pd
import pytest

from softparticles import run_study
from softparticles.plots import NAN_COLOR, REGIME_COLORS
from softparticles.study import evaluate as evaluation
from softparticles.study.spec import spec_hash, validate
from study_fakes import fake_evaluate
from study_outputs import (
    assert_not_blank,
    colour_at,
    has_colour,
    legend_counts,
    legend_labels,
    recorded_figures,
)

BASE = {
    "study": {"name": "p", "dim": 2},
    "parameters": {"G": {"log": [0.01, 10.0], "n": 4}, "aspect_b": {"linear": [0.2, 1.0], "n": 3}},
}


def test_plot_section_is_optional_and_outside_the_hash():
    plain = validate(BASE)
    with_plot = validate({**BASE, "plot": {"x": "G", "y": "aspect_b"}})
    assert plain["plot"] is None
    assert with_plot["plot"] == {"x": "G", "y": "aspect_b", "color": "regime", "where": None,
                                 "facet": None, "file": "_phase.png"}
    assert spec_hash(plain) == spec_hash(with_plot)


@pytest.mark.parametrize(
    ("plot", "message"),
    [
        ({"y": "aspect_b"}, "plot.x: required"),
        ({"x": "G", "y": "aspct_b"}, "plot.y: unknown column 'aspct_b'; did you mean 'aspect_b'"),
        ({"x": "G", "y": "aspect_b", "color": 3}, "plot.color: expected a non-empty string"),
        ({"x": "G", "y": "aspect_b", "file": "phase.png"}, "plot.file: 'phase.png' would sit"),
        ({"x": "G", "y": "aspect_b", "file": "_phase.jpg"}, "plot.file: expected a .png"),
        ({"x": "G", "y": "aspect_b", "size": 3}, "plot.size"),
    ],
)
def test_bad_plot_section_names_the_field(plot, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(".", r"\.")):
        validate({**BASE, "plot": plot})


def run_with_plot(plot, out, monkeypatch):
    """Run BASE on the fake engine with a [plot] section; the saved image and its Figure."""
    monkeypatch.setattr(evaluation, "evaluate_chunk", fake_evaluate)
    with recorded_figures() as figures:
        run_study({**BASE, "plot": plot}, out=out, progress=False)
    ((name, fig),) = figures.items()
    return out / name, fig


def test_run_study_draws_the_phase_diagram(tmp_path, monkeypatch):
    out = tmp_path / "res"
    image, fig = run_with_plot({"x": "G", "y": "aspect_b"}, out, monkeypatch)
    assert image == out / "_phase.png"
    assert_not_blank(image)
    assert len(pd.read_parquet(out)) == 12  # the image does not disturb pandas
    (ax,) = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("G", "b/a (initial)")
    assert ax.get_xscale() == "log"  # G is sampled on a log range
    # The fake engine's rule on the 4 x 3 grid G = 0.01, 0.1, 1, 10 and b/a = 0.2, 0.6, 1:
    # tumbling below G = 0.1 for b/a < 0.5, trembling there otherwise, stretching above G = 3,
    # steady in between.
    expected = {(0.01, 0.2): "tumbling", (0.01, 0.6): "trembling", (0.01, 1.0): "trembling",
                (10.0, 0.2): "stretching", (10.0, 0.6): "stretching", (10.0, 1.0): "stretching"}
    expected |= {(g, b): "steady" for g in (0.1, 1.0) for b in (0.2, 0.6, 1.0)}
    for (g, b), regime in expected.items():
        assert has_colour(colour_at(image, fig, ax, g, b), REGIME_COLORS[regime]), (g, b)
    (legend,) = fig.legends
    assert legend_counts(legend) == {"steady": 6, "trembling": 2, "tumbling": 1,
                                     "stretching": 3}


def test_plot_section_chooses_the_colour_column_and_the_cases(tmp_path, monkeypatch):
    plot = {"x": "G", "y": "aspect_b", "color": "period", "where": "G < 1",
            "file": "_period.png"}
    image, fig = run_with_plot(plot, tmp_path / "res", monkeypatch)
    assert image.name == "_period.png"
    ax, bar = fig.axes
    assert bar.get_ylabel() == "period (1/rate)"
    # Only G = 0.01 and 0.1 are drawn; the fake period 2 pi (1 + G) is defined where the case
    # tumbles (G = 0.01, b/a = 0.2) and NaN, light grey, elsewhere.
    assert ax.get_xlim()[1] < 1.0
    assert legend_labels(fig.legends[0]) == ["undefined (NaN)"]
    assert not has_colour(colour_at(image, fig, ax, 0.01, 0.2), NAN_COLOR)
    for g, b in ((0.01, 0.6), (0.1, 0.2), (0.1, 1.0)):
        assert has_colour(colour_at(image, fig, ax, g, b), NAN_COLOR), (g, b)
