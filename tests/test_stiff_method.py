"""The stiff stepper as the engine and simulate use it: choice, agreement, cost, validation."""

import numpy as np
import pandas as pd
import pytest

from softparticles import simulate
from softparticles.engine import STIFF_BELOW_G
from test_batch import run

ROWS_2D = [
    (0.002, 0.5, 1.0, 0.0, "shear", None),   # stiff, tumbling
    (0.02, 0.3, 1.0, 45.0, "shear", None),
    (0.3, 1.0, 1.0, 0.0, "shear", None),     # steady
    (1.0, 0.5, 1.0, 0.0, "shear", None),
]


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("method", ["rodas4", "dop853"])
def test_steppers_classify_alike(dim, method):
    rows = ROWS_2D if dim == 2 else [(g, ab, 0.7, th, flow, lam)
                                     for g, ab, _, th, flow, lam in ROWS_2D[:3]]
    t_end = 120.0 if dim == 2 else 60.0
    reference = run(rows, dim, method="dopri5", t_end=t_end)
    other = run(rows, dim, method=method, t_end=t_end)
    assert (reference.stepper == "dopri5").all() and (other.stepper == method).all()
    assert (reference.status == "ok").all() and (other.status == "ok").all()
    assert list(reference.regime) == list(other.regime)
    # Independent integrators agree on what the study reports, within the tolerance.
    np.testing.assert_allclose(other.period, reference.period, rtol=1e-5)
    # Window means are Simpson integrals over each stepper's own steps, O(h^4).
    np.testing.assert_allclose(other.mu_int_mean, reference.mu_int_mean, rtol=3e-4)
    np.testing.assert_allclose(other.omega1_mean, reference.omega1_mean, rtol=3e-4)


@pytest.mark.parametrize("method", ["rodas4", "dop853"])
def test_window_means_converge_with_the_step(method):
    # The quadrature error of the window means shrinks with the step whatever the stepper:
    # with h_max = 0.02 the steppers agree to ~1e-9.
    rows = [ROWS_2D[3]]
    reference = run(rows, 2, method="dopri5", t_end=120.0, h_max=0.02)
    other = run(rows, 2, method=method, t_end=120.0, h_max=0.02)
    assert reference.regime[0] == other.regime[0] == "trembling"
    assert other.mu_int_mean[0] == pytest.approx(reference.mu_int_mean[0], rel=1e-7)
    assert other.N1_mean[0] == pytest.approx(reference.N1_mean[0], rel=1e-7)


def test_auto_takes_the_stiff_stepper_below_the_threshold():
    df = run(ROWS_2D, 2, t_end=40.0, stiff_below_G=0.05)
    assert list(df.stepper) == ["rodas4", "rodas4", "dop853", "dop853"]
    default = run(ROWS_2D, 2, t_end=40.0)
    threshold = STIFF_BELOW_G[2]
    assert list(default.stepper) == ["rodas4" if g < threshold else "dop853"
                                     for g, *_ in ROWS_2D]
    # The explicit stepper of "auto" is DOP853; "dopri5" asks for the other one.
    assert list(run(ROWS_2D, 2, t_end=40.0, method="dopri5").stepper) == ["dopri5"] * 4


def test_a_mixed_chunk_gives_each_case_its_own_steppers_result():
    # "auto" sends the cases below the threshold to RODAS4 and the rest to DOP853, through two
    # kernels; every row must be what that case gives alone with its stepper asked for.
    mixed = run(ROWS_2D, 2, t_end=40.0, stiff_below_G=0.05)
    for i, row in enumerate(ROWS_2D):
        alone = run([row], 2, t_end=40.0, method=mixed.stepper[i])
        alone["case_id"] = i
        pd.testing.assert_frame_equal(mixed.iloc[[i]].reset_index(drop=True), alone,
                                      check_exact=True)


def test_stiff_stepper_is_cheaper_where_the_explicit_one_is_stability_bound():
    # G = 1e-3: DOPRI5's step is limited to ~1.5 G by stability, RODAS4's only by accuracy.
    rows = [(1e-3, 0.5, 1.0, 0.0, "shear", None)]
    explicit = run(rows, 2, method="dopri5", t_end=60.0, early_stop=False)
    stiff = run(rows, 2, method="rodas4", t_end=60.0, early_stop=False)
    assert stiff.n_rhs[0] < 0.5 * explicit.n_rhs[0], (stiff.n_rhs[0], explicit.n_rhs[0])
    assert stiff.period[0] == pytest.approx(explicit.period[0], rel=1e-5)


@pytest.mark.parametrize("dim", [2, 3])
def test_simulate_trajectories_agree(dim):
    axes = (2.0, 1.0) if dim == 2 else (2.0, 1.0, 0.5)
    kw = dict(dim=dim, axes=axes, orientation=(0.3,) if dim == 2 else (0.3, 0.2, 0.1),
              t_end=15.0, n_out=31, rtol=1e-9, atol=1e-11)
    explicit = simulate(0.05, method="dopri5", **kw)
    stiff = simulate(0.05, method="rodas4", **kw)
    assert explicit.attrs["method"] == "dopri5" and stiff.attrs["method"] == "rodas4"
    for col in ("a", "b", "theta", "tau_11", "mu_int"):
        np.testing.assert_allclose(stiff[col], explicit[col], rtol=1e-6, atol=1e-7)
    # The continuous extension of RODAS4 gives the output rows: volume stays conserved.
    prod = stiff.a * stiff.b * (stiff.c if dim == 3 else 1.0)
    np.testing.assert_allclose(prod, prod[0], rtol=1e-12)


def test_simulate_auto_and_bad_input():
    for dim in (2, 3):
        below, above = 0.9 * STIFF_BELOW_G[dim], 1.1 * STIFF_BELOW_G[dim]
        assert simulate(below, t_end=1.0, n_out=2, dim=dim).attrs["method"] == "rodas4"
        assert simulate(above, t_end=1.0, n_out=2, dim=dim).attrs["method"] == "dop853"
    assert simulate(0.1, t_end=1.0, n_out=2, stiff_below_G=1.0).attrs["method"] == "rodas4"
    with pytest.raises(ValueError, match=r"^method: expected one of dopri5, rodas4, dop853, auto"):
        simulate(0.1, method="rk4")
    with pytest.raises(ValueError, match=r"^stiff_below_G: must be >= 0"):
        simulate(0.1, stiff_below_G=-1.0)


def test_long_steps_through_a_near_round_passage_keep_every_oscillation():
    # A trembling ellipse whose long axis swings through ~85 degrees while it is nearly round
    # (t ~ 14, 24.8, 35.4, ...). DOP853's natural steps (~0.45) take the swing and the next
    # maximum of theta in one step; located from the start frame, that maximum belonged to
    # the other axis and every second oscillation was lost (period 31.8 instead of 10.6).
    # The batch kernel retries such steps at half size; the tight DOPRI5 run is the reference.
    rows = [(0.637838, 0.363681, 1.0, 0.0, "shear", None)]
    reference = run(rows, 2, method="dopri5", rtol=1e-9, atol=1e-12)
    eighth = run(rows, 2, method="dop853")
    assert reference.regime[0] == eighth.regime[0] == "trembling"
    assert eighth.period[0] == pytest.approx(reference.period[0], rel=1e-5)
    assert eighth.theta_amp[0] == pytest.approx(reference.theta_amp[0], rel=1e-3)
