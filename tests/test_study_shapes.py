"""Shapes users think in (issue 20): tied axes and the aspect ratio a/b >= 1 as an axis."""

import re

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from softparticles.backends.local import run_local
from softparticles.study import load, read_spec, sampling
from softparticles.study.refine import Lattice
from softparticles.study.spec import describe, to_toml, validate
from study_fakes import fake_evaluate

THREE_D = {"study": {"name": "prolate", "dim": 3}}
PROLATE = {**THREE_D, "parameters": {"G": {"log": [0.01, 1.0], "n": 4},
                                     "aspect_b": {"linear": [0.2, 1.0], "n": 5},
                                     "aspect_c": "aspect_b", "theta0_deg": [0.0, 30.0]}}


def all_cases(raw):
    spec = validate(raw)
    return spec, sampling.cases(spec, 0, sampling.n_cases(spec))


def test_a_tied_axis_follows_its_axis_instead_of_multiplying_the_grid():
    spec, cases = all_cases(PROLATE)
    assert len(cases) == 4 * 5 * 2  # not 4 x 5 x 5 x 2
    np.testing.assert_array_equal(cases.aspect_c, cases.aspect_b)
    assert sorted(set(cases.aspect_b)) == list(np.linspace(0.2, 1.0, 5))
    assert dict(describe(spec))["aspect_c"] == "same as aspect_b in every case"


def test_angles_can_be_tied_too():
    raw = {**THREE_D, "parameters": {"G": 0.1, "theta0_deg": [0.0, 20.0, 40.0],
                                     "psi0_deg": "theta0_deg"}}
    _, cases = all_cases(raw)
    assert len(cases) == 3 and list(cases.psi0_deg) == [0.0, 20.0, 40.0]


def test_the_aspect_ratio_a_over_b_is_an_axis_and_both_columns_are_kept(tmp_path):
    raw = {"study": {"name": "ratio", "dim": 2},
           "parameters": {"G": {"log": [0.01, 1.0], "n": 3},
                          "a_over_b": {"linear": [1.0, 5.0], "n": 5}}}
    spec, cases = all_cases(raw)
    assert len(cases) == 15
    assert sorted(set(cases.a_over_b)) == [1.0, 2.0, 3.0, 4.0, 5.0]
    np.testing.assert_array_equal(cases.aspect_b, 1.0 / cases.a_over_b)
    out = run_local(spec, tmp_path / "out", evaluate=fake_evaluate, progress=False)
    df = load(out)
    assert {"a_over_b", "aspect_b"} <= set(df.columns)
    assert df.attrs["units"]["a_over_b"] == "1"
    assert "aspect_b = 1/a_over_b" in df.attrs["descriptions"]["a_over_b"]
    raw_table = pd.read_parquet(out)
    assert list(raw_table.columns).index("a_over_b") == list(raw_table.columns).index("L0_33") + 1
    field = pq.read_schema(next(out.glob("part-*.parquet"))).field("a_over_b")
    assert field.metadata[b"units"] == b"1"


def test_a_prolate_family_from_the_ratio_users_quote():
    raw = {**THREE_D, "parameters": {"G": 0.1, "a_over_b": [2.0, 4.0],
                                     "aspect_c": "aspect_b"}}
    _, cases = all_cases(raw)
    assert list(cases.aspect_b) == [0.5, 0.25] and list(cases.aspect_c) == [0.5, 0.25]
    oblate = {**THREE_D, "parameters": {"G": 0.1, "a_over_c": [2.0, 4.0]}}
    _, cases = all_cases(oblate)
    assert list(cases.aspect_c) == [0.5, 0.25] and list(cases.aspect_b) == [1.0, 1.0]


@pytest.mark.parametrize("method", ["random", "sobol"])
def test_drawn_cases_tie_and_take_ratios_too(method):
    raw = {**THREE_D, "parameters": {"G": {"log": [0.01, 1.0]},
                                     "a_over_b": {"log": [1.0, 10.0]}, "aspect_c": "aspect_b"},
           "sampling": {"method": method, "n": 64, "seed": 3}}
    _, cases = all_cases(raw)
    assert cases.a_over_b.between(1.0, 10.0).all() and cases.a_over_b.nunique() == 64
    np.testing.assert_array_equal(cases.aspect_c, cases.aspect_b)
    np.testing.assert_array_equal(cases.aspect_b, 1.0 / cases.a_over_b)


def test_a_refinement_can_refine_the_ratio():
    raw = {"study": {"name": "r", "dim": 2},
           "parameters": {"G": {"log": [0.01, 1.0], "n": 3},
                          "a_over_b": {"linear": [1.0, 3.0], "n": 3}},
           "sampling": {"method": "refine", "axes": ["G", "a_over_b"], "max_depth": 1}}
    lattice = Lattice(validate(raw))
    cases = lattice.cases(np.arange(lattice.size))
    assert sorted(set(cases.a_over_b)) == [1.0, 1.5, 2.0, 2.5, 3.0]
    np.testing.assert_array_equal(cases.aspect_b, 1.0 / cases.a_over_b)


def test_ties_and_ratios_survive_the_study_file():
    raw = {**PROLATE, "parameters": {**PROLATE["parameters"], "a_over_b": [1.5, 3.0]},
           "plot": {"x": "G", "y": "a_over_b"}}
    del raw["parameters"]["aspect_b"]
    spec = validate(raw)
    text = to_toml(spec)
    assert 'aspect_c = "aspect_b"' in text and "a_over_b = [1.5, 3.0]" in text
    assert read_spec(_write(text))[0] == spec


def _write(text):
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp()) / "study.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("changes", "message"), [
    ({"a_over_b": 0.5, "aspect_b": None}, "parameters.a_over_b: must be >= 1 (a is the "
     "longer axis; give aspect_b for a shorter one), got 0.5"),
    ({"a_over_b": {"log": [0.5, 2.0], "n": 3}, "aspect_b": None}, "parameters.a_over_b.log: "
     "must be >= 1 (a is the longer axis; give aspect_b for a shorter one), got 0.5"),
    ({"a_over_b": 2.0}, "parameters.a_over_b: gives aspect_b as its reciprocal; set aspect_b "
     "or a_over_b, not both"),
    ({"aspect_c": "aspect_d"}, "parameters.aspect_c: a string ties the axis to another one, "
     "which must be one of aspect_b; got 'aspect_d' (did you mean 'aspect_b'?)"),
    ({"aspect_c": "theta0_deg"}, "parameters.aspect_c: a string ties the axis to another "
     "one, which must be one of aspect_b"),
    ({"aspect_c": "1.5"}, "parameters.aspect_c: a string ties the axis to another one, which "
     "must be one of aspect_b; got '1.5' (a number must be written without quotes)"),
    ({"aspect_c": "aspect_c"}, "parameters.aspect_c: a string ties the axis to another one"),
    ({"phi0_deg": "psi0_deg", "psi0_deg": "theta0_deg"}, "parameters.phi0_deg: tied to "
     "'psi0_deg', which is itself tied to 'theta0_deg'; tie both to 'theta0_deg'"),
    ({"G": "aspect_b"}, "parameters.G: expected a number, got 'aspect_b'"),
])
def test_bad_ties_and_ratios_are_refused_naming_the_field(changes, message):
    parameters = {**PROLATE["parameters"], **changes}
    raw = {**PROLATE, "parameters": {k: v for k, v in parameters.items() if v is not None}}
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        validate(raw)


@pytest.mark.parametrize(("parameters", "message"), [
    ({"G": 0.1, "aspect_c": "aspect_b"}, "parameters.aspect_c: a 2-D study has no c axis"),
    ({"G": 0.1, "a_over_c": 2.0}, "parameters.a_over_c: a 2-D study has no c axis"),
])
def test_a_two_dimensional_study_has_no_c_axis_to_tie_or_give_as_a_ratio(parameters, message):
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        validate({"study": {"name": "flat", "dim": 2}, "parameters": parameters})


@pytest.mark.parametrize(("axes", "message"), [
    (["G", "aspect_b"], "sampling.axes: 'aspect_b' is not an axis of this study's parameters; "
     "refine 'a_over_b', the axis given for it"),
    (["G", "aspect_c"], "sampling.axes: 'aspect_c' is not an axis of this study's parameters; "
     "refine 'aspect_b', the axis given for it"),
])
def test_only_axes_of_their_own_can_be_refined(axes, message):
    raw = {**THREE_D, "parameters": {"G": {"log": [0.01, 1.0], "n": 3},
                                     "a_over_b": {"linear": [1.0, 3.0], "n": 3},
                                     "aspect_c": "aspect_b"},
           "sampling": {"method": "refine", "axes": axes, "max_depth": 1}}
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        validate(raw)


def test_the_plot_section_knows_the_ratio_column_only_when_the_study_has_it():
    raw = {"study": {"name": "p", "dim": 2}, "parameters": {"G": 0.1, "a_over_b": [2.0]},
           "plot": {"x": "G", "y": "a_over_b"}}
    assert validate(raw)["plot"]["y"] == "a_over_b"
    plain = {**raw, "parameters": {"G": 0.1}}
    with pytest.raises(ValueError, match=r"^plot\.y: unknown column 'a_over_b'"):
        validate(plain)
