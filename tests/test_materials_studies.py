"""Viscous and Gent particles in parameter studies: axes, setting, columns, schema 2 (issue 21)."""

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import softparticles as sp
from softparticles.steady import steady_state
from softparticles.study import evaluate as evaluation
from softparticles.study import sampling, sink
from softparticles.study.schema import CASE_COLUMNS, SCHEMA_VERSION
from softparticles.study.spec import canonical_json, spec_hash, validate
from softparticles.study.verify import verify
from study_fakes import fake_evaluate

#: A dataset written by the engine before issue 21 (main at d056d4c, schema version 1): a 2-D
#: study of 2 x 2 cases in shear, G in {0.1, 0.3}, b/a in {1, 0.5}, t_end 30, transient 5.
SCHEMA1 = Path(__file__).parent / "data" / "schema1_demo"


def base(**parameters):
    return {"study": {"name": "particles", "dim": 2},
            "parameters": {"G": [0.3], **parameters}}


def test_axes_and_the_material_setting_make_the_case_table():
    spec = validate({"study": {"name": "p", "dim": 3, "material": "gent"},
                     "parameters": {"G": [0.1, 1.0],
                                    "viscosity_ratio": {"log": [1e-2, 1e2], "n": 5},
                                    "Jm": [5.0, math.inf], "aspect_b": [1.0, 0.5]}})
    assert spec["study"]["material"] == "gent"
    assert sampling.n_cases(spec) == 2 * 5 * 2 * 2
    df = sampling.cases(spec, 0, sampling.n_cases(spec))
    assert list(df.columns) == [name for name, *_ in CASE_COLUMNS]
    # Grid order: G slowest, then viscosity_ratio, then Jm, then the shape.
    kappa = np.geomspace(1e-2, 1e2, 5)
    np.testing.assert_array_equal(df.viscosity_ratio.iloc[:20:4], kappa)
    assert df.Jm.iloc[:4].tolist() == [5.0, 5.0, math.inf, math.inf]
    assert df.aspect_b.iloc[:2].tolist() == [1.0, 0.5]
    assert (df.material == "gent").all() and df.G.iloc[20] == 1.0
    # Random sampling draws kappa log-uniformly.
    drawn = sampling.cases(validate({**base(viscosity_ratio={"log": [1e-2, 1e2]}),
                                     "sampling": {"method": "random", "n": 400}}), 0, 400)
    logs = np.log10(drawn.viscosity_ratio)
    assert logs.min() > -2.0 and logs.max() < 2.0 and abs(logs.mean()) < 0.3


@pytest.mark.parametrize(("study", "parameters", "message"), [
    ({}, {"viscosity_ratio": -1.0}, "parameters.viscosity_ratio: must be >= 0"),
    ({}, {"viscosity_ratio": [0.5, math.nan]}, "parameters.viscosity_ratio: must be a number"),
    ({}, {"viscosity_ratio": {"log": [0.0, 10.0], "n": 3}},
     "parameters.viscosity_ratio.log: log spacing needs bounds > 0"),
    ({}, {"Jm": 10.0}, "parameters.Jm: only study.material = 'gent'"),
    ({"material": "gent"}, {}, "parameters.Jm: required by study.material = 'gent'"),
    ({"material": "gent"}, {"Jm": 0.0}, "parameters.Jm: must be > 0"),
    ({"material": "gent"}, {"Jm": [5.0, -1.0]}, "parameters.Jm: must be > 0"),
    ({"material": "gent"}, {"Jm": {"log": [5.0, math.inf], "n": 3}},
     "parameters.Jm.log: range bounds must be finite"),
    ({"material": "mooney"}, {}, "study.material: expected one of neo_hookean, gent"),
])
def test_bad_particle_fields_are_refused(study, parameters, message):
    raw = base(**parameters)
    raw["study"].update(study)
    with pytest.raises(ValueError, match=re.escape(message)):
        validate(raw)


def test_a_study_without_particles_keeps_its_hash_and_cases():
    # Hashes of these specs computed by the engine before issue 21 (main at d056d4c).
    before = {
        "schema1_demo": ({"study": {"name": "schema1_demo", "dim": 2},
                          "parameters": {"G": [0.1, 0.3], "aspect_b": [1.0, 0.5],
                                         "flow": "shear"},
                          "integration": {"t_end": 30.0}, "classification": {"transient": 5.0},
                          "output": {"chunk_size": 2}}, "f9accd313ff196ff"),
        "h": ({"study": {"name": "h", "dim": 3},
               "parameters": {"G": {"log": [0.01, 1.0], "n": 5}, "aspect_b": [0.5, 1.0],
                              "aspect_c": "aspect_b", "flow": ["shear", "mixed"],
                              "lam": [0.0, 0.5]}}, "b0c2b16d9779d5e3"),
        "r": ({"study": {"name": "r", "dim": 2},
               "parameters": {"G": {"log": [0.01, 1.0]}, "aspect_b": {"linear": [0.2, 1.0]}},
               "sampling": {"method": "sobol", "n": 100, "seed": 3}}, "7620adeab8bd9237"),
    }
    for raw, expected in before.values():
        assert spec_hash(validate(raw)) == expected
        explicit = {**raw, "parameters": {**raw["parameters"], "viscosity_ratio": 0.0},
                    "study": {**raw["study"], "material": "neo_hookean"}}
        assert spec_hash(validate(explicit)) == expected
    assert "viscosity_ratio" not in canonical_json(validate(before["h"][0]))
    # ... and not the same study once the particle is another.
    viscous = before["h"][0]
    viscous = {**viscous, "parameters": {**viscous["parameters"], "viscosity_ratio": 1.0}}
    assert spec_hash(validate(viscous)) != before["h"][1]
    # A validated spec validates to itself (Jm = inf stands for the neo-Hookean solid).
    spec = validate(before["h"][0])
    assert validate(spec) == spec and spec["parameters"]["Jm"] == [math.inf]


def test_a_schema_1_dataset_loads_verifies_and_is_not_resumed(tmp_path, monkeypatch):
    df = sp.load(SCHEMA1)
    assert len(df) == 4 and df.attrs["schema_version"] == 1
    assert (df.viscosity_ratio == 0.0).all() and np.isinf(df.Jm).all()
    assert (df.material == "neo_hookean").all()
    assert df.attrs["units"]["Jm"] == "1" and "Gent" in df.attrs["descriptions"]["Jm"]
    assert list(sp.load(SCHEMA1, columns=["G", "Jm"]).columns) == ["case_id", "G", "Jm"]
    report = verify(SCHEMA1)
    assert report.ok and report.complete, report.problems
    assert sink.info(SCHEMA1)["cases_done"] == 4
    copy = tmp_path / "old"
    shutil.copytree(SCHEMA1, copy)
    spec = df.attrs["spec"]
    monkeypatch.setattr(evaluation, "evaluate_chunk", fake_evaluate)
    with pytest.raises(ValueError, match=r"schema version 1 \(this version writes 2"):
        sp.run_study(spec, out=copy, progress=False)
    sp.run_study(spec, out=copy, progress=False, overwrite=True)
    assert sp.load(copy).attrs["schema_version"] == SCHEMA_VERSION
    # Old and new datasets combine.
    both = sp.combine([sp.load(SCHEMA1), sp.load(copy)])
    assert len(both) == 8 and (both.viscosity_ratio == 0.0).all()


def test_a_study_of_the_seed_particle_reproduces_the_old_dataset_bit_for_bit(tmp_path):
    # The dataset of schema version 1 was computed by the engine before issue 21 (engine
    # revision 4); the same study now (viscosity_ratio = 0, neo-Hookean) gives the same
    # numbers, exactly, except where revision 5 located the amplitudes' extremes on the dense
    # output (and spent the right-hand sides of DOP853's dense extension on them).
    old = sp.load(SCHEMA1)
    new = sp.load(sp.run_study(old.attrs["spec"], out=tmp_path / "new", progress=False))
    assert new.attrs["spec_hash"] == old.attrs["spec_hash"]
    revised = ["theta_amp", "omega1_amp", "omega2_amp", "amp_ratio", "n_rhs"]
    pd.testing.assert_frame_equal(new.drop(columns=revised), old.drop(columns=revised),
                                  check_exact=True)
    for name in revised[:4]:
        np.testing.assert_allclose(new[name], old[name], rtol=0.03, atol=1e-12)
    assert (new.n_rhs >= old.n_rhs).all()


def test_a_viscous_study_lands_on_the_steady_states(tmp_path):
    spec = {"study": {"name": "viscous", "dim": 2},
            "parameters": {"G": [0.3], "viscosity_ratio": [0.0, 1.0, 4.0], "flow": "shear"},
            "integration": {"t_end": 120.0, "rtol": 1e-9, "atol": 1e-12},
            "classification": {"transient": 10.0, "steady_tol": 1e-8}}
    df = sp.load(sp.run_study(spec, out=tmp_path / "v", progress=False))
    assert (df.regime == "steady").all()
    for row in df.itertuples():
        s = steady_state(0.3, dim=2, viscosity_ratio=row.viscosity_ratio)
        assert row.mu_int_final == pytest.approx(s.mu_int, abs=1e-6)
        assert row.omega1_final == pytest.approx(s.omega1, abs=1e-6)
    assert df.mu_int_final.nunique() == 3


def test_a_gent_study_in_extension_reports_the_elastic_stress(tmp_path):
    # Above the neo-Hookean critical G = 1/2 of 2-D planar extension: Jm = 4 is steady, with
    # tau_aa_final the Gent stress of steady_state; Jm = inf (the neo-Hookean solid)
    # stretches without bound.
    spec = {"study": {"name": "gent", "dim": 2, "material": "gent"},
            "parameters": {"G": [1.0], "Jm": [4.0, math.inf], "flow": "planar_extension"},
            "integration": {"t_end": 80.0, "rtol": 1e-9, "atol": 1e-12},
            "classification": {"transient": 10.0, "steady_tol": 1e-8}}
    df = sp.load(sp.run_study(spec, out=tmp_path / "g", progress=False))
    gent, neo = df.iloc[0], df.iloc[1]
    s = steady_state(1.0, dim=2, flow="planar_extension", material="gent", Jm=4.0)
    assert gent.regime == "steady" and neo.regime == "stretching"
    assert gent.omega1_final == pytest.approx(s.omega1, rel=1e-6)
    assert gent.tau_aa_final == pytest.approx(s.tau_aa, rel=1e-6)
    assert gent.tau_bb_final == pytest.approx(s.tau_bb, rel=1e-6)
    assert gent.N1_final == pytest.approx(s.N1, rel=1e-6)


# --------------------------------------------------------------------------------------------
# The study scripts (--quick)
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def viscosity_run(tmp_path_factory):
    from study_outputs import run_study_script

    return run_study_script("phase_viscosity", tmp_path_factory.mktemp("phase_viscosity"),
                            "--quick", "--no-progress")


@pytest.fixture(scope="module")
def gent_run(tmp_path_factory):
    from study_outputs import run_study_script

    return run_study_script("gent_extension", tmp_path_factory.mktemp("gent_extension"),
                            "--quick", "--no-progress")


@pytest.mark.slow
def test_phase_viscosity_quick_shows_steady_spheres_and_jeffery_tumbling(viscosity_run):
    from study_outputs import assert_not_blank

    for image in ("regime.png", "mu_int.png"):
        assert_not_blank(viscosity_run.out / image)
    df = sp.load(viscosity_run.out / "data")
    sphere = df[df.a_over_b == 1.0]
    # Small G: the sphere tank-treads steadily at every kappa, on Roscoe's solution.
    small = sphere[sphere.G < 0.1]
    assert (small.regime == "steady").all()
    for row in small.itertuples():
        ref = sp.roscoe_steady_state(row.G, viscosity_ratio=row.viscosity_ratio)
        assert row.mu_int_mean == pytest.approx(ref.mu_int, abs=1e-5)
    # The most viscous prolate spheroids tumble at every G, near Jeffery's period: kappa = 100
    # is not rigid (at small G the shape oscillates about the initial one by about G), so at
    # G < 0.1 the period is a few per cent above Jeffery's and approaches it as G falls
    # (simulate gives the same 15.886 for a/b = 2, G = 0.01; Jeffery's period to 1e-4 at
    # kappa = 1e6: tests/test_materials.py).
    for r in (2.0, 4.0):
        rigid = df[(df.a_over_b == r) & (df.viscosity_ratio == df.viscosity_ratio.max())]
        assert (rigid.regime == "tumbling").all()
        jeffery = 2.0 * math.pi * (r + 1.0 / r)
        periods = rigid[rigid.G < 0.1].sort_values("G").period.to_numpy() / jeffery - 1.0
        assert len(periods) == 2 and np.all(periods > 0.0) and np.all(periods < 0.04)
        assert periods[0] < periods[1]
    # The least viscous ones tremble at G = 1 (a/b = 2), as the elastic particle does.
    soft = df[(df.a_over_b == 2.0) & (df.viscosity_ratio == df.viscosity_ratio.min())]
    assert "trembling" in set(soft[(soft.G > 0.5) & (soft.G < 2.0)].regime)
    summary = (viscosity_run.out / "summary.md").read_text()
    assert summary.startswith("# phase_viscosity\n") and "Roscoe" in summary


@pytest.mark.slow
def test_gent_extension_quick_has_steady_states_above_the_fold(gent_run):
    from study_outputs import assert_not_blank

    assert_not_blank(gent_run.out / "stretch.png")
    df = sp.load(gent_run.out / "data")
    fold = 0.3334  # the neo-Hookean fold of uniaxial extension (steady_state_curve)
    finite = df[np.isfinite(df.Jm)]
    assert (finite.regime == "steady").all()
    neo = df[np.isinf(df.Jm)]
    assert (neo[neo.G > fold].regime == "stretching").all()
    assert (neo[neo.G < fold].regime == "steady").all()
    # A smaller Jm holds the particle shorter: the stretch at the largest G falls with Jm.
    top = finite[finite.G == finite.G.max()].sort_values("Jm")
    assert np.all(np.diff(top.omega1_mean.to_numpy() ** (-2.0 / 3.0)) > 0.0)
    summary = (gent_run.out / "summary.md").read_text()
    assert "neo-Hookean fold" in summary
