"""``simulate`` refuses bad arguments with the study spec's rules and messages, before any work.

Each input below used to be accepted, or to fail deep inside with a message naming no
argument (issue 19). None of these tests compiles a kernel: the checks come first.
"""

import re

import pytest

from softparticles import simulate
from softparticles.study.spec import validate

BAD_INPUTS = [
    ({"G": "0.4"}, "G: expected a number, got '0.4'"),
    ({"rtol": 2.0}, "rtol: must lie in [1e-14, 1), got 2.0"),
    ({"dim": 2, "shape_tensors": "quadrature"}, "shape_tensors: 'quadrature' integrates over "
     "the sphere and is 3-D only"),
    ({"t_eval": ["a", "b"]}, "t_eval: expected an array of times, got ['a', 'b']"),
    ({"tau0": "x"}, "tau0: expected a 3x3 symmetric matrix of numbers, got 'x'"),
    ({"h_max": "x"}, "h_max: expected a number > 0 (inf for no limit), got 'x'"),
    ({"h_max": None}, "h_max: expected a number > 0 (inf for no limit), got None"),
    ({"shape_tensors": ["x"]}, "shape_tensors: expected one of closed_form, quadrature, got "
     "['x']"),
    ({"n_out": 10**10}, "n_out: at most 1,000,000 output times"),
]


@pytest.mark.parametrize(("changes", "message"), BAD_INPUTS,
                         ids=[next(iter(c)) + "=" + repr(next(iter(c.values())))[:12]
                              for c, _ in BAD_INPUTS])
def test_a_bad_argument_is_refused_naming_it(changes, message):
    kwargs = {"G": 0.4, "t_end": 1.0, **changes}
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        simulate(**kwargs)


@pytest.mark.parametrize(("value", "field"), [
    ("0.4", "t_end"), (2.0, "rtol"), (0.0, "rtol"), ("x", "h_max"), (None, "h_max"),
    (-1.0, "h_max"), ("dopri", "method"), (1.5, "max_steps"), (True, "atol"),
    (0.0, "max_cpu_seconds"), ("10", "max_cpu_seconds"), (-1.0, "max_cpu_seconds"),
])
def test_simulate_and_a_study_spec_word_the_same_error_alike(value, field):
    """One rule per setting: the spec's message is simulate's, prefixed by the section."""
    with pytest.raises(ValueError) as from_simulate:
        simulate(0.4, **{field: value})
    raw = {"study": {"name": "s", "dim": 3}, "parameters": {"G": 0.4},
           "integration": {field: value}}
    with pytest.raises(ValueError) as from_spec:
        validate(raw)
    assert str(from_spec.value) == f"integration.{from_simulate.value!s}"


def test_strings_that_look_like_numbers_are_refused_in_arrays_too():
    with pytest.raises(ValueError, match=r"^axes: expected 3 positive numbers"):
        simulate(0.4, axes=["1", "1", "1"])
    with pytest.raises(ValueError, match=r"^orientation: expected a rotation matrix or angles"):
        simulate(0.4, orientation="0.5")
    with pytest.raises(ValueError, match=r"^velocity_gradient: expected a matrix of numbers"):
        simulate(0.4, velocity_gradient=[["0", "1", "0"], ["0", "0", "0"], ["0", "0", "0"]])
    with pytest.raises(ValueError, match=r"^t_eval: at most 1,000,000 output times"):
        simulate(0.4, t_eval=range(2_000_000))


@pytest.mark.parametrize(("value", "message"), [
    (1.0, "max_aspect: must be > 1 (inf for no limit), got 1.0"),
    ("big", "max_aspect: expected a number > 0 (inf for no limit), got 'big'"),
    (None, "max_aspect: expected a number > 0 (inf for no limit), got None"),
])
def test_max_aspect_is_checked_with_the_classification_rule(value, message):
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        simulate(0.4, max_aspect=value)
    raw = {"study": {"name": "s", "dim": 3}, "parameters": {"G": 0.4},
           "classification": {"max_aspect": value}}
    with pytest.raises(ValueError, match="^" + re.escape("classification." + message)):
        validate(raw)


def test_numpy_numbers_are_still_numbers():
    """The checks refuse strings, not numpy scalars or 0-d arrays (checked without running)."""
    import numpy as np

    from softparticles import checks

    assert checks.positive_float(np.float32(0.5), "G") == 0.5
    assert checks.positive_float(np.array(2), "G") == 2.0
    assert checks.relative_tolerance(np.float64(1e-6)) == 1e-6
    assert checks.step_limit("inf") == float("inf")
