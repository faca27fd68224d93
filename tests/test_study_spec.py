"""Study files: validation, defaults, canonical hash, case generation (no kernels run)."""

import tracemalloc

import numpy as np
import pandas as pd
import pytest

import study_fakes
from softparticles.settings import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS, STIFF_BELOW_G
from softparticles.study import sampling
from softparticles.study import spec as spec_module
from softparticles.study.schema import CASE_COLUMNS
from softparticles.study.spec import (
    canonical_json,
    read_spec,
    spec_from_json,
    spec_hash,
    to_toml,
    tomllib,
    validate,
)

BASE = {
    "study": {"name": "t", "dim": 2},
    "parameters": {"G": {"log": [0.01, 10.0], "n": 4}, "aspect_b": [0.5, 1.0]},
}


def with_changes(changes, base=BASE):
    """Copy of ``base`` with ``{"section.key": value}`` set (value None deletes the key)."""
    return study_fakes.with_changes(changes, base)


def test_defaults_are_filled_in():
    spec = validate(BASE)
    # stiff_below_G: the dimension's default, stored explicitly (it selects the stepper).
    assert spec["integration"] == {**INTEGRATION_DEFAULTS, "stiff_below_G": STIFF_BELOW_G[2]}
    assert spec["classification"] == CLASSIFICATION_DEFAULTS
    assert spec["sampling"] == {"method": "grid"}
    assert spec["output"] == {"chunk_size": 0}
    params = spec["parameters"]
    assert params["theta0_deg"] == [0.0] and params["flow"] == ["shear"]
    assert "aspect_c" not in params and "lam" not in params  # 2-D, no mixed flow
    spec3 = validate(with_changes({"study.dim": 3}))
    assert spec3["parameters"]["aspect_c"] == [1.0] and spec3["parameters"]["psi0_deg"] == [0.0]
    assert spec3["integration"]["stiff_below_G"] == STIFF_BELOW_G[3]


def test_every_setting_has_a_rule():
    assert set(spec_module.INTEGRATION_RULES) == set(INTEGRATION_DEFAULTS)
    # One rule per classification setting of any flow protocol (steady: CLASSIFICATION_DEFAULTS).
    from softparticles.settings import PROTOCOL_CLASSIFICATION_DEFAULTS

    assert PROTOCOL_CLASSIFICATION_DEFAULTS["steady"] == CLASSIFICATION_DEFAULTS
    every = set().union(*map(set, PROTOCOL_CLASSIFICATION_DEFAULTS.values()))
    assert set(spec_module.CLASSIFICATION_RULES) == every


@pytest.mark.parametrize(("changes", "message"), [
    ({"study.dim": 4}, "study.dim: must be 2 or 3"),
    ({"study.dim": 2.0}, "study.dim: must be 2 or 3"),
    ({"study.name": None}, "study.name:"),
    ({"study.name": ""}, "study.name:"),
    ({"parameters.G": -1.0}, "parameters.G: must be > 0"),
    ({"parameters.G": float("nan")}, "parameters.G: must be finite"),
    ({"parameters.G": "1.0"}, "parameters.G: expected a number"),
    ({"parameters.G": None}, "parameters.G: required"),
    ({"parameters.G": [1.0, 2.0, 1.0]}, "parameters.G: repeated value"),
    ({"parameters.G": []}, "parameters.G: empty list"),
    ({"parameters.G": {"log": [0.1, 1.0]}}, "parameters.G.n: required"),
    ({"parameters.G": {"log": [0.1, 1.0], "n": 0}}, "parameters.G.n:"),
    ({"parameters.G": {"log": [0.1, 1.0], "n": 1}}, "parameters.G.n:"),
    ({"parameters.G": {"log": [0.1, 1.0], "n": 2.5}}, "parameters.G.n:"),
    ({"parameters.G": {"log": [1.0, 0.1], "n": 3}}, "parameters.G.log: expected low < high"),
    ({"parameters.G": {"log": [0.1, 1.0], "linear": [0.1, 1], "n": 3}}, "parameters.G: a range"),
    ({"parameters.G": {"lin": [0.1, 1.0], "n": 3}}, "parameters.G.lin: unknown key"),
    ({"parameters.G": {"log": [0.1], "n": 3}}, "parameters.G.log: expected [low, high]"),
    ({"parameters.aspect_b": 0.0}, "parameters.aspect_b: must be > 0"),
    ({"parameters.theta0_deg": {"log": [0.0, 90.0], "n": 3}}, "parameters.theta0_deg.log:"),
    ({"parameters.aspect_c": 2.0}, "parameters.aspect_c: a 2-D study has no c axis"),
    ({"parameters.phi0_deg": 10.0}, "parameters.phi0_deg: a 2-D study"),
    ({"parameters.Gee": 1.0}, "parameters.Gee: unknown key (did you mean 'G'?)"),
    ({"parameters.flow": "poiseuille"}, "parameters.flow: unknown flow 'poiseuille'"),
    ({"parameters.flow": "uniaxial_extension"},
     "parameters.flow: 'uniaxial_extension' has no plane (2-D) version"),
    ({"parameters.flow": ["shear", "shear"]}, "parameters.flow: 'shear' is repeated"),
    ({"parameters.flow": []}, "parameters.flow: no flow"),
    ({"parameters.flow": 3}, "parameters.flow: expected a flow name"),
    ({"parameters.lam": 0.5}, "parameters.lam: only used by flow 'mixed'"),
    ({"parameters.flow": "mixed"}, "parameters.lam: required by flow 'mixed'"),
    ({"parameters.flow": "mixed", "parameters.lam": [0.0, 1.5]},
     "parameters.lam: must lie in [-1, 1]"),
    ({"parameters.velocity_gradient": [[1.0, 0.0], [0.0, 1.0]]},
     "parameters.velocity_gradient[0]: its x1-x2 block must be traceless"),
    ({"parameters.velocity_gradient": [[0, 1, 0], [0, 0, 0], [0, 0, 0.0]],
      "parameters.flow": []}, None),
    ({"parameters.velocity_gradient": [[0, 1, 1], [0, 0, 0], [0, 0, 0]]},
     "parameters.velocity_gradient[0]: a 2-D (plane) flow"),
    ({"parameters.velocity_gradient": [[[0, 1], [0, 0]], [[0, 1], [0, 0]]]},
     "parameters.velocity_gradient[1]: repeats"),
    ({"parameters.velocity_gradient": "shear"}, "parameters.velocity_gradient:"),
    ({"sampling.method": "halton"}, "sampling.method: unknown method 'halton'"),
    ({"sampling.n": 10}, "sampling.n: not used by method 'grid'"),
    ({"sampling.seed": 1}, "sampling.seed: not used by method 'grid'"),
    ({"sampling.method": "random"}, "sampling.n: required"),
    ({"sampling.method": "random", "sampling.n": 0}, "sampling.n: must be >= 1"),
    ({"sampling.method": "random", "sampling.n": 10, "sampling.seed": 1.5}, "sampling.seed:"),
    ({"sampling.method": "random", "sampling.n": 10, "sampling.seed": -1}, "sampling.seed:"),
    ({"sampling.method": "sobol", "sampling.n": 2**31}, "sampling.n: a Sobol' sequence"),
    ({"sampling.method": "random", "sampling.n": 10}, "parameters.G.n: not used"),
    ({"integration.t_end": 0.0}, "integration.t_end: must be > 0"),
    ({"integration.t_end": "long"}, "integration.t_end: expected a number"),
    ({"integration.rtol": 1e-20}, "integration.rtol: must lie in [1e-14, 1)"),
    ({"integration.max_steps": 1e5}, "integration.max_steps: expected an integer"),
    ({"integration.h_max": 0.0}, "integration.h_max: must be > 0"),
    ({"integration.tend": 5.0}, "integration.tend: unknown key (did you mean 't_end'?)"),
    ({"integration.method": "rodas"}, "integration.method: expected one of dopri5, rodas4, "
                                      "dop853, auto, got 'rodas' (did you mean 'rodas4'?)"),
    ({"integration.method": 4}, "integration.method: expected one of"),
    ({"integration.stiff_below_G": -0.1}, "integration.stiff_below_G: must be >= 0"),
    ({"integration.stiff_below_G": float("nan")}, "integration.stiff_below_G:"),
    ({"classification.early_stop": "yes"}, "classification.early_stop: expected true or false"),
    ({"classification.periods": 0}, "classification.periods: must be >= 1"),
    ({"classification.max_aspect": 1.0}, "classification.max_aspect: must be > 1"),
    ({"classification.transient": 300.0}, "classification.transient: must be < integration"),
    ({"output.chunk_size": -1}, "output.chunk_size:"),
    ({"output.chunks": 5}, "output.chunks: unknown key"),
    ({"sampleing": {"method": "grid"}}, "sampleing: unknown section (did you mean 'sampling'?)"),
    ({"study": 3}, "study: expected a table"),
    ({"parameters": None}, "parameters: missing section"),
])
def test_every_error_names_its_field(changes, message):
    raw = with_changes(changes)
    if message is None:  # a valid variant, next to the invalid ones for contrast
        validate(raw)
        return
    with pytest.raises(ValueError) as info:
        validate(raw)
    assert str(info.value).startswith(message), str(info.value)


def test_malformed_toml_reports_file_and_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('[study]\nname = "x"\ndim = = 2\n')
    with pytest.raises(ValueError, match=r"broken\.toml: invalid TOML: .*line 3"):
        read_spec(path)


def test_toml_file_and_dict_give_the_same_spec(tmp_path):
    spec, text = read_spec(BASE)
    path = tmp_path / "study.toml"
    path.write_text(text)
    from_file, file_text = read_spec(path)
    assert from_file == spec and file_text == text
    assert spec_hash(validate(tomllib.loads(to_toml(spec)))) == spec_hash(spec)


def test_a_cpu_budget_left_at_its_default_keeps_the_hash_and_a_set_one_changes_it():
    spec = validate({"study": {"name": "s", "dim": 2}, "parameters": {"G": 0.5}})
    explicit = validate({"study": {"name": "s", "dim": 2}, "parameters": {"G": 0.5},
                         "integration": {"max_cpu_seconds": "inf"}})
    budget = validate({"study": {"name": "s", "dim": 2}, "parameters": {"G": 0.5},
                       "integration": {"max_cpu_seconds": 30.0}})
    assert spec["integration"]["max_cpu_seconds"] == float("inf")
    assert "max_cpu_seconds" not in spec_module.canonical(spec)["integration"]
    assert spec_hash(explicit) == spec_hash(spec)
    assert spec_hash(budget) != spec_hash(spec)
    assert spec_module.spec_from_json(spec_module.canonical_json(budget)) == budget


def test_canonical_hash_is_stable():
    # A literal: the hash identifies the dataset on disk, so it must not change by accident.
    # (Settings explicit, so that tuning the engine's defaults does not change it.)
    explicit = with_changes({"integration": dict(t_end=100.0, rtol=1e-6, atol=1e-9,
                                                 max_steps=1000, h_max=float("inf"),
                                                 method="auto", stiff_below_G=0.003),
                             "classification": dict(transient=10.0, periods=3, steady_tol=1e-6,
                                                    steady_hold=5.0, max_aspect=100.0,
                                                    min_amplitude=1e-5, early_stop=True)})
    assert spec_hash(validate(explicit)) == "88895217d4c79b66"  # since integration.method
    spec = validate(BASE)
    reordered = {"parameters": {"aspect_b": [0.5, 1], "G": {"n": 4, "log": [0.01, 10]}},
                 "study": {"dim": 2, "name": "t", "output": "elsewhere"}}
    assert spec_hash(validate(reordered)) == spec_hash(spec)  # order, int/float, output
    assert spec_hash(validate(with_changes({"parameters.aspect_b": [0.5, 0.9]}))) != spec_hash(
        spec)
    assert spec_from_json(canonical_json(spec)) == spec  # h_max = inf survives the JSON
    assert '"h_max":"inf"' in canonical_json(spec)


def test_grid_order_is_row_major_with_the_flow_axis_last():
    raw = with_changes({"parameters.G": [1.0, 2.0], "parameters.theta0_deg": [0.0, 45.0],
                        "parameters.flow": ["shear", "planar_extension"]})
    spec = validate(raw)
    df = sampling.cases(spec, 0, sampling.n_cases(spec))
    assert list(df.columns) == [name for name, *_ in CASE_COLUMNS]
    assert len(df) == 2 * 2 * 2 * 2 and df.case_id.tolist() == list(range(16))
    expected = [(g, b, t, f) for g in (1.0, 2.0) for b in (0.5, 1.0) for t in (0.0, 45.0)
                for f in ("shear", "planar_extension")]
    assert list(df[["G", "aspect_b", "theta0_deg", "flow"]].itertuples(index=False,
                                                                      name=None)) == expected
    assert df.aspect_c.isna().all() and (df.phi0_deg == 0).all() and (df.psi0_deg == 0).all()
    assert df.loc[df.flow == "planar_extension", "L0_22"].eq(-1.0).all()
    assert sampling.cases(spec, 5, 9).equals(df.iloc[5:9].reset_index(drop=True))


def test_mixed_flow_and_lam_make_no_duplicate_cases():
    raw = with_changes({"parameters.flow": ["shear", "mixed", "planar_extension"],
                        "parameters.lam": {"linear": [-1.0, 1.0], "n": 5},
                        "parameters.velocity_gradient": [[[0.0, 2.0], [0.0, 0.0]]]})
    spec = validate(raw)
    df = sampling.cases(spec, 0, sampling.n_cases(spec))
    # 4 G x 2 b/a x (shear + 5 mixed + planar + 1 matrix)
    assert sampling.n_cases(spec) == len(df) == 4 * 2 * 8
    assert not df.drop(columns="case_id").duplicated().any()
    mixed = df[df.flow == "mixed"]
    assert sorted(mixed.lam.unique()) == [-1.0, -0.5, 0.0, 0.5, 1.0]
    np.testing.assert_array_equal(mixed.L0_21, mixed.lam)
    assert df.loc[df.flow != "mixed", "lam"].isna().all()
    matrix = df[df.flow == "matrix"]
    assert len(matrix) == 8 and (matrix.L0_12 == 2.0).all() and (matrix.L0_33 == 0.0).all()


def test_three_d_axes():
    raw = with_changes({"study.dim": 3, "parameters.aspect_c": [0.5, 1.0],
                        "parameters.phi0_deg": 30.0, "parameters.flow": "uniaxial_extension"})
    df = sampling.cases(validate(raw), 0, 16)
    assert df.aspect_c.tolist() == [0.5, 1.0] * 8 and (df.phi0_deg == 30.0).all()
    assert (df.L0_33 == -0.5).all()


@pytest.mark.parametrize("method", ["random", "sobol"])
def test_draws_are_reproducible_and_independent_of_chunk_size(method):
    raw = {"study": {"name": "r", "dim": 2},
           "parameters": {"G": {"log": [0.01, 10.0]}, "aspect_b": {"linear": [0.2, 1.0]},
                          "theta0_deg": [0.0, 45.0, 90.0], "flow": ["shear", "mixed"],
                          "lam": {"linear": [-1.0, 1.0]}},
           "sampling": {"method": method, "n": 300, "seed": 7}}

    def all_chunks(chunk_size):
        spec = validate(with_changes({"output.chunk_size": chunk_size}, raw))
        chunks = [sampling.chunk_cases(spec, k) for k in range(sampling.layout(spec).n_chunks)]
        return pd.concat(chunks, ignore_index=True)

    a, b = all_chunks(64), all_chunks(100)
    pd.testing.assert_frame_equal(a, b)
    pd.testing.assert_frame_equal(a, sampling.cases(validate(raw), 0, 300))
    assert a.G.between(0.01, 10.0).all() and a.aspect_b.between(0.2, 1.0).all()
    assert set(a.theta0_deg) == {0.0, 45.0, 90.0} and set(a.flow) == {"shear", "mixed"}
    mixed = a.flow == "mixed"
    assert a.lam[mixed].between(-1, 1).all() and a.lam[~mixed].isna().all()
    np.testing.assert_array_equal(a.L0_21[mixed], a.lam[mixed])
    assert (np.log10(a.G) < -1).mean() > 0.2  # log-uniform, not uniform
    other = sampling.cases(validate(with_changes({"sampling.seed": 8}, raw)), 0, 300)
    assert not np.allclose(other.G, a.G)


def test_random_blocks_join_seamlessly():
    raw = {"study": {"name": "r", "dim": 2}, "parameters": {"G": {"linear": [1.0, 2.0]}},
           "sampling": {"method": "random", "n": 70_000, "seed": 3}}
    spec = validate(raw)
    block = sampling.RANDOM_BLOCK
    wide = sampling.cases(spec, block - 50, block + 50)
    pd.testing.assert_frame_equal(sampling.cases(spec, block - 3, block + 4),
                                  wide.iloc[47:54].reset_index(drop=True))
    rng = np.random.default_rng(np.random.SeedSequence([3, 1]))
    assert wide.G.iloc[50] == 1.0 + rng.random((block, 1))[0, 0]


def test_sobol_points_are_scipys():
    from scipy.stats import qmc

    raw = {"study": {"name": "s", "dim": 2}, "parameters": {"G": {"linear": [0.0001, 1.0001]},
                                                           "aspect_b": {"linear": [1.0, 2.0]}},
           "sampling": {"method": "sobol", "n": 64, "seed": 11}}
    points = qmc.Sobol(2, scramble=True, rng=np.random.default_rng(11)).random(64)
    df = sampling.cases(validate(raw), 0, 64)
    np.testing.assert_allclose(df.G, 0.0001 + points[:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(df.aspect_b, 1.0 + points[:, 1], rtol=0, atol=1e-15)


def test_ten_million_case_grid_is_never_materialised():
    raw = {"study": {"name": "big", "dim": 2},
           "parameters": {"G": {"log": [1e-3, 1e2], "n": 1000},
                          "aspect_b": {"linear": [0.1, 1.0], "n": 100},
                          "theta0_deg": {"linear": [0.0, 90.0], "n": 100}}}
    tracemalloc.start()
    try:
        spec = validate(raw)
        lay = sampling.layout(spec)
        last = sampling.chunk_cases(spec, lay.n_chunks - 1)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert lay.n_cases == 10_000_000 and lay.chunk_size == 2048
    assert lay.n_chunks == -(-10_000_000 // 2048)
    assert last.case_id.iloc[-1] == 9_999_999 and last.G.iloc[-1] == pytest.approx(100.0)
    assert peak < 5e6  # bytes: a few chunks' worth, not 10M rows


def test_automatic_chunk_size():
    small = validate(with_changes({"parameters.G": {"log": [0.01, 10.0], "n": 24},
                                   "parameters.aspect_b": {"linear": [0.2, 1.0], "n": 16}}))
    assert sampling.layout(small) == (384, 64, 6)
    three = validate(with_changes({"study.dim": 3, "parameters.G": {"log": [0.01, 1], "n": 3000}}))
    assert sampling.layout(three).chunk_size == 256
    fixed = validate(with_changes({"output.chunk_size": 5}))
    assert sampling.layout(fixed) == (8, 5, 2) and sampling.layout(fixed).bounds(1) == (5, 8)


def test_spread_cases_cover_the_grid():
    spec = validate(with_changes({"parameters.G": {"log": [0.01, 10.0], "n": 40}}))
    sample = sampling.spread_cases(spec, 8)
    assert sample.case_id.iloc[0] == 0 and sample.case_id.iloc[-1] == 79 and len(sample) == 8
