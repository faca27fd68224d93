"""The optional [plot] section: validated with the spec, drawn after the run, outside the hash."""

import pandas as pd
import pytest

from softparticles import run_study
from softparticles.study import evaluate as evaluation
from softparticles.study.spec import spec_hash, validate
from study_fakes import fake_evaluate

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


def test_run_study_draws_the_phase_diagram(tmp_path, monkeypatch):
    monkeypatch.setattr(evaluation, "evaluate_chunk", fake_evaluate)
    out = run_study({**BASE, "plot": {"x": "G", "y": "aspect_b"}}, out=tmp_path / "res",
                    progress=False)
    image = out / "_phase.png"
    assert image.stat().st_size > 1000
    assert len(pd.read_parquet(out)) == 12  # the image does not disturb pandas
