"""simulate(): inputs, outputs and errors; the command line."""

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from softparticles import simulate
from softparticles.api import IntegrationWarning
from softparticles.cli import main

BASE_COLUMNS = ["t", "a", "b", "c", "omega1", "omega2", "theta", "phi", "psi", "D", "mu_int",
                "N1", "N2", "A_11", "A_22", "A_33", "A_12", "A_13", "A_23", "tau_11", "tau_12",
                "tau_aa", "tau_bb", "tau_ab", "Xi_12"]


def test_columns_and_attrs():
    df = simulate(0.2, t_end=2.0, n_out=5)
    assert list(df.columns[:10]) == BASE_COLUMNS[:10]
    assert set(BASE_COLUMNS) <= set(df.columns)
    assert len(df) == 5 and df.t.iloc[-1] == 2.0
    assert df.attrs["status"] == "ok" and df.attrs["n_rhs"] > 0
    # A sphere has no orientation at t = 0.
    assert math.isnan(df.theta.iloc[0]) and not math.isnan(df.theta.iloc[-1])
    two = simulate(0.2, dim=2, t_end=2.0, n_out=5)
    assert two.c.isna().all() and two.N2.isna().all() and not two.N1.isna().any()


def test_t_eval_and_flows():
    df = simulate(0.5, flow="planar_extension", dim=2, t_eval=[0.0, 0.5, 1.0], t_end=1.0)
    assert df.t.tolist() == [0.0, 0.5, 1.0]
    assert df.mu_int.isna().all()  # no shear rate
    df = simulate(0.5, flow="mixed", lam=0.0, t_end=3.0, n_out=3)
    ref = simulate(0.5, flow="shear", t_end=3.0, n_out=3)
    np.testing.assert_allclose(df.mu_int, ref.mu_int, rtol=1e-12)
    assert simulate(0.5, flow="mixed", lam=-1.0, t_end=1.0, n_out=2).mu_int.isna().all()
    df = simulate(0.5, t_eval=[0.0, 1.0], t_end=2.0)
    assert df.t.tolist() == [0.0, 1.0]


def test_labels_follow_the_particle_not_the_length_order():
    # A prolate spheroid with its long axis a along the vorticity x3: shear keeps x3 a
    # principal direction, and at G = 2 the in-plane axis b outgrows a. The lengths cross
    # exactly (by symmetry), so a must stay the x3 axis rather than be re-sorted.
    frame = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # a=x3, b=x1, c=x2
    df = simulate(2.0, axes=(1.5, 1.0, 1.0), orientation=frame, t_end=20.0, n_out=201)
    assert (df.b > df.a).any()
    np.testing.assert_allclose(df.a**2, df.A_33, rtol=1e-12)
    # Sphere in shear: the vorticity axis c grows slightly while b shrinks a lot, so c > b
    # (sorting by length would call it b).
    sphere = simulate(0.4, t_end=10.0, n_out=11).iloc[-1]
    assert sphere.c > sphere.b and sphere.c**2 == pytest.approx(sphere.A_33, rel=1e-12)


def test_orientation_by_angles_equals_matrix():
    from softparticles.checks import rotation_from_angles

    q = rotation_from_angles(0.4, 0.3, -0.2)
    a = simulate(0.3, axes=(2, 1, 0.5), orientation=(0.4, 0.3, -0.2), t_end=1.0, n_out=3)
    b = simulate(0.3, axes=(2, 1, 0.5), orientation=q, t_end=1.0, n_out=3)
    pd.testing.assert_frame_equal(a, b)
    assert a.theta.iloc[0] == pytest.approx(0.4) and a.phi.iloc[0] == pytest.approx(0.3)
    assert a.psi.iloc[0] == pytest.approx(-0.2)


def test_orientation_deg_is_orientation_in_degrees():
    a = simulate(0.3, axes=(2, 1, 0.5), orientation_deg=(30.0, 10.0, -5.0), t_end=1.0, n_out=3)
    b = simulate(0.3, axes=(2, 1, 0.5), orientation=np.radians([30.0, 10.0, -5.0]), t_end=1.0,
                 n_out=3)
    pd.testing.assert_frame_equal(a, b)
    assert a.theta.iloc[0] == pytest.approx(math.radians(30.0))
    two = simulate(0.3, dim=2, axes=(2, 1), orientation_deg=45.0, t_end=1.0, n_out=2)
    assert two.theta.iloc[0] == pytest.approx(math.pi / 4)


def test_radian_angles_beyond_two_pi_warn_that_they_look_like_degrees():
    from softparticles import AngleUnitWarning

    assert issubclass(AngleUnitWarning, UserWarning)
    with pytest.warns(AngleUnitWarning, match=r"orientation_deg=\[30\.0, 10\.0, 0\.0\]"):
        simulate(0.3, axes=(2, 1, 0.5), orientation=(30, 10, 0), t_end=0.1, n_out=2)
    with pytest.warns(AngleUnitWarning):
        simulate(0.3, dim=2, axes=(2, 1), orientation=-7.0, t_end=0.1, n_out=2)
    # within one turn, and rotation matrices, are taken as given (warnings are errors here)
    simulate(0.3, axes=(2, 1, 0.5), orientation=(6.0, -1.0, 3.0), t_end=0.1, n_out=2)
    simulate(0.3, axes=(2, 1, 0.5), orientation_deg=(300.0, 0.0, 0.0), t_end=0.1, n_out=2)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"G": -1.0}, "G"),
        ({"G": 0.0}, "G"),
        ({"G": float("nan")}, "G"),
        ({"G": "soft"}, "G"),
        ({"axes": (1.0, 0.0, 1.0)}, "axes"),
        ({"axes": (1.0, -2.0, 1.0)}, "axes"),
        ({"axes": (1.0, 2.0)}, "axes"),
        ({"velocity_gradient": np.eye(3)}, "velocity_gradient"),
        ({"velocity_gradient": np.zeros((3, 2))}, "velocity_gradient"),
        ({"velocity_gradient": [[0, 1, 0], [0, 0, 0], [0, 0, np.nan]]}, "velocity_gradient"),
        ({"orientation": np.array([[1, 0, 0], [0, 1, 0], [0, 0.1, 1]])}, "orientation"),
        ({"orientation": -np.eye(3)}, "orientation"),
        ({"flow": "couette"}, "flow"),
        ({"flow": "mixed"}, "lam"),
        ({"flow": "mixed", "lam": 2.0}, "lam"),
        ({"flow": "shear", "lam": 0.5}, "lam"),
        ({"t_end": 0.0}, "t_end"),
        ({"t_end": -5.0}, "t_end"),
        ({"dim": 4}, "dim"),
        ({"dim": 2, "flow": "uniaxial_extension"}, "flow"),
        ({"rtol": 0.0}, "rtol"),
        ({"t_eval": [0.0, 2.0, 1.0], "t_end": 3.0}, "t_eval"),
        ({"t_eval": [0.0, 5.0], "t_end": 3.0}, "t_eval"),
        ({"shape_tensors": "exact"}, "shape_tensors"),
        ({"tau0": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}, "tau0"),
        ({"max_steps": 0}, "max_steps"),
        ({"orientation": 0.1, "orientation_deg": 10.0}, "orientation_deg"),
        ({"orientation_deg": "north"}, "orientation_deg"),
        ({"orientation_deg": np.eye(3)}, "orientation_deg"),
        ({"orientation_deg": (10.0, 20.0, 30.0, 40.0)}, "orientation_deg"),
        ({"orientation_deg": (10.0, 20.0), "dim": 2}, "orientation_deg"),
    ],
)
def test_bad_input_names_the_argument(kwargs, name):
    kwargs = {"G": 0.2, **kwargs}
    with pytest.raises(ValueError, match=rf"^{name}:"):
        simulate(**kwargs)


def test_truncated_run_warns_and_reports_status():
    from softparticles.api import IntegrationWarning

    with pytest.warns(IntegrationWarning, match="max_steps"):
        df = simulate(0.01, t_end=100.0, max_steps=50)
    assert df.attrs["status"] == "max_steps"
    assert df.t.iloc[-1] < 100.0


def test_a_particle_stretching_without_bound_stops_at_max_aspect():
    """Uniaxial extension at G = 1, beyond the fold of the sphere's steady branch."""
    with pytest.warns(IntegrationWarning, match=r"status 'max_aspect': the aspect ratio "
                      r"exceeded max_aspect = 100 \(the particle stretches"):
        df = simulate(1.0, "uniaxial_extension", t_end=200.0, n_out=2001, max_aspect=100.0)
    assert df.attrs["status"] == "max_aspect"
    aspect = df.a / np.minimum(df.b, df.c)
    # It stops at the end of the step that crossed 100: only that step's rows lie beyond.
    assert df.t.iloc[-1] < 20.0 and 1 <= (aspect > 100.0).sum() <= 10
    assert df.attrs["n_steps"] < 1000
    # Below the critical G the same particle settles, and max_aspect does not stop it.
    steady = simulate(0.1, "uniaxial_extension", t_end=50.0, n_out=11, max_aspect=100.0)
    assert steady.attrs["status"] == "ok" and len(steady) == 11


def test_a_spent_cpu_budget_truncates_the_trajectory_with_status_budget():
    with pytest.warns(IntegrationWarning, match=r"status 'budget': the CPU-time budget"):
        df = simulate(0.4, axes=(2.0, 1.0, 0.5), t_end=100.0, max_cpu_seconds=1e-9)
    assert df.attrs["status"] == "budget"
    assert df.attrs["n_steps"] + df.attrs["n_rejected"] == 64
    assert df.t.iloc[-1] < 100.0


def test_quadrature_shape_tensors_give_the_same_trajectory():
    a = simulate(0.3, axes=(2, 1, 0.7), t_end=2.0, n_out=3)
    b = simulate(0.3, axes=(2, 1, 0.7), t_end=2.0, n_out=3, shape_tensors="quadrature")
    np.testing.assert_allclose(a.drop(columns="t"), b.drop(columns="t"), atol=1e-9)


def test_cli_csv_to_stdout(capsys):
    assert main(["simulate", "--G", "0.2", "--dim", "2", "--t-end", "5", "--n-out", "6"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("t,a,b,c,")
    assert len(out) == 7


def test_cli_parquet(tmp_path):
    path = tmp_path / "traj.parquet"
    assert main(["simulate", "--G", "0.2", "--dim", "2", "--t-end", "5", "--out", str(path)]) == 0
    df = pd.read_parquet(path)
    assert len(df) == 501 and df.omega1.iloc[-1] < 1.0


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--G", "-0.2"], "--G"),
        (["--G", "nan"], "--G"),
        (["--G", "0.2", "--axes", "1,0,1"], "--axes"),
        (["--G", "0.2", "--flow", "couette"], "--flow"),
        (["--G", "0.2", "--t-end", "0"], "--t-end"),
        (["--G", "0.2", "--velocity-gradient", "1,0,0,0,1,0,0,0,1"], "--velocity-gradient"),
        (["--G", "0.2", "--out", "x.txt"], "--out"),
    ],
)
def test_cli_bad_input_exits_2_naming_the_flag(argv, flag, capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", *argv])
    assert info.value.code == 2
    assert flag in capsys.readouterr().err


def test_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "softparticles.cli", "simulate", "--G", "0.3",
                           "--dim", "2", "--t-end", "1", "--n-out", "2"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 3


def test_dir_lists_the_public_names_for_tab_completion():
    import softparticles

    names = dir(softparticles)
    assert {"simulate", "run_study", "load", "steady_state_curve", "ContinuationError",
            "combine", "__version__"} <= set(names)
    assert set(softparticles.__all__) <= set(names)
    for name in softparticles.__all__:
        assert getattr(softparticles, name) is not None, name


def test_continuation_error_is_exported_at_top_level():
    import softparticles
    from softparticles.steady import ContinuationError

    assert softparticles.ContinuationError is ContinuationError
    with pytest.raises(softparticles.ContinuationError):
        softparticles.steady_state(0.3, flow="planar_extension")
