"""Study files with a flow protocol: the spec's axes and checks, the case table, the schema."""

import math

import numpy as np
import pandas as pd
import pytest

import softparticles as sp
from softparticles.study.sampling import cases
from softparticles.study.schema import columns_of, schema_of
from softparticles.study.spec import spec_hash, validate

STEADY = {"study": {"name": "s", "dim": 2}, "parameters": {"G": [0.1, 1.0]}}


def oscillatory(**parameters):
    return {"study": {"name": "o", "dim": 2},
            "parameters": {"protocol": "oscillatory", **parameters},
            "integration": {"t_end": math.inf}}


def test_a_steady_spec_is_unchanged_by_the_protocols():
    spec = validate(STEADY)
    assert "protocol" not in spec["parameters"]
    assert spec == validate({**STEADY, "parameters": {**STEADY["parameters"],
                                                      "protocol": "steady"}})
    assert spec_hash(spec) == spec_hash(validate(STEADY))
    assert columns_of(spec)[-1][0] == "stepper"  # the steady summary columns


def test_oscillatory_cases_carry_omega_strain_amplitude_and_De():
    spec = validate(oscillatory(strain_amplitude=[0.1, 2.0], De={"log": [0.01, 1.0], "n": 3}))
    table = cases(spec, 0, 6)
    assert list(table.columns[-4:]) == ["protocol", "omega", "strain_amplitude", "De"]
    assert list(table.columns) == [c[0] for c in columns_of(spec)][:len(table.columns)]
    np.testing.assert_allclose(table.omega, 1.0 / table.strain_amplitude, rtol=1e-15)
    np.testing.assert_allclose(table.G, table.De / table.omega, rtol=1e-15)
    assert sorted(set(table.De)) == pytest.approx([0.01, 0.1, 1.0])
    assert (table.protocol == "oscillatory").all()
    by_g = cases(validate(oscillatory(omega=[2.0], G=[0.5])), 0, 1)
    assert (by_g.omega.iloc[0], by_g.strain_amplitude.iloc[0], by_g.De.iloc[0]) == (2.0, 0.5,
                                                                                    1.0)
    units = {f.name: f.metadata[b"units"].decode() for f in schema_of(spec)}
    assert (units["omega"], units["strain_amplitude"], units["De"]) == ("rate", "1", "1")
    assert units["G_prime"] == "1" and units["settling_time"] == "1/rate"
    assert validate(spec) == spec  # a validated spec validates to itself


@pytest.mark.parametrize("parameters, message", [
    ({"G": 1.0}, "parameters.omega: the oscillatory protocol takes omega or strain_amplitude"),
    ({"G": 1.0, "omega": 1.0, "strain_amplitude": 1.0}, "takes omega or strain_amplitude"),
    ({"omega": 1.0}, "parameters.G: required"),
    ({"omega": 1.0, "G": 1.0, "De": 1.0}, "parameters.De: gives G = De / omega"),
    ({"omega": -1.0, "G": 1.0}, "parameters.omega: must be > 0"),
    ({"omega": 1.0, "G": 1.0, "t_off": 3.0}, "parameters.t_off: only the cessation protocol"),
])
def test_oscillatory_specs_are_checked(parameters, message):
    with pytest.raises(ValueError, match=message):
        validate(oscillatory(**parameters))


def test_protocol_keys_and_settings_belong_to_their_protocol():
    with pytest.raises(ValueError, match=r"parameters.omega: only the oscillatory protocol"):
        validate({**STEADY, "parameters": {"G": 1.0, "omega": 2.0}})
    with pytest.raises(ValueError, match=r"parameters.protocol: "):
        validate({**STEADY, "parameters": {"G": 1.0, "protocol": "rest"}})
    with pytest.raises(ValueError, match=r"integration.t_end: must be finite"):
        validate({**STEADY, "integration": {"t_end": math.inf}})
    with pytest.raises(ValueError, match=r"classification.periods"):
        validate({**oscillatory(G=1.0, omega=1.0), "classification": {"periods": 3}})
    cessation = {"study": {"name": "c", "dim": 3},
                 "parameters": {"G": 1.0, "protocol": "cessation", "t_off": [5.0, 50.0]},
                 "integration": {"t_end": 40.0}}
    with pytest.raises(ValueError, match=r"parameters.t_off: must not exceed integration.t_end"):
        validate(cessation)
    with pytest.raises(ValueError, match=r"parameters.t_off: the cessation protocol takes t_off"):
        validate({**cessation, "parameters": {"G": 1.0, "protocol": "cessation"}})
    spec = validate({**cessation, "integration": {"t_end": 60.0},
                     "classification": {"rest_tol": 1e-6}})
    assert spec["classification"] == {"rest_tol": 1e-6, "max_aspect": 1e4, "early_stop": True}
    assert list(cases(spec, 0, 2).columns[-2:]) == ["protocol", "t_off"]


@pytest.mark.slow
def test_studies_of_each_protocol_run_and_load(tmp_path):
    osc = oscillatory(strain_amplitude=1e-3, De=[0.1, 10.0])
    osc["classification"] = {"periodic_tol": 1e-7}
    osc["integration"] = {"t_end": math.inf, "rtol": 1e-9, "atol": 1e-12}
    df = sp.load(sp.run_study(osc, out=tmp_path / "osc", progress=False))
    assert list(df.regime) == ["periodic", "periodic"]
    eta = -2.0 + 4.0 / (1.0 + 1j * df.De.to_numpy())  # docs/linear-viscoelasticity.md, 2-D
    np.testing.assert_allclose(df.eta_prime, eta.real, atol=1e-4)
    np.testing.assert_allclose(df.eta_double_prime, -eta.imag, atol=1e-4)
    assert df.attrs["units"]["De"] == "1"
    stop = {"study": {"name": "c", "dim": 2},
            "parameters": {"G": [0.01, 0.02], "protocol": "cessation", "t_off": 5.0},
            "integration": {"t_end": 50.0, "rtol": 1e-10, "atol": 1e-13},
            "classification": {"rest_tol": 1e-8}}
    df = sp.load(sp.run_study(stop, out=tmp_path / "stop", progress=False))
    assert list(df.regime) == ["recovered", "recovered"]
    np.testing.assert_allclose(df.recovery_time, df.G, rtol=2e-2)  # linear: lambda = G
    assert isinstance(df, pd.DataFrame) and (df.t_off == 5.0).all()
