"""Batch kernel: known regimes, periods, determinism, early termination."""

import numpy as np
import pandas as pd
import pytest

import naive
from softparticles.engine import (
    CASE_COLUMNS,
    CLASSIFICATION_DEFAULTS,
    INTEGRATION_DEFAULTS,
    evaluate_chunk,
)
from softparticles.flows import named_velocity_gradient


def make_cases(rows, dim):
    """rows: (G, aspect_b, aspect_c, theta0_deg, flow, lam)."""
    out = []
    for i, (g, ab, ac, th, flow, lam) in enumerate(rows):
        l0 = named_velocity_gradient(flow, lam)
        row = {"case_id": i, "G": g, "viscosity_ratio": 0.0, "material": "neo_hookean",
               "Jm": np.inf, "aspect_b": ab, "aspect_c": ac if dim == 3 else np.nan,
               "theta0_deg": th, "phi0_deg": 0.0, "psi0_deg": 0.0, "flow": flow,
               "lam": np.nan if lam is None else lam}
        row.update({f"L0_{a + 1}{b + 1}": l0[a, b] for a in range(3) for b in range(3)})
        out.append(row)
    df = pd.DataFrame(out)
    assert list(df.columns) == [c[0] for c in CASE_COLUMNS]
    return df


def run(rows, dim, threads=None, **settings):
    integration = {**INTEGRATION_DEFAULTS, **{k: v for k, v in settings.items()
                                              if k in INTEGRATION_DEFAULTS}}
    classification = {**CLASSIFICATION_DEFAULTS, **{k: v for k, v in settings.items()
                                                    if k in CLASSIFICATION_DEFAULTS}}
    return evaluate_chunk(make_cases(rows, dim), dim, integration, classification, threads)


SHEAR_2D = [
    (0.2, 1.0, 1.0, 0.0, "shear", None),
    (0.01, 0.5, 1.0, 0.0, "shear", None),
    (1.0, 0.5, 1.0, 0.0, "shear", None),
    (0.5, 0.5, 1.0, 45.0, "shear", None),
    (0.05, 0.25, 1.0, 0.0, "shear", None),
    (3.0, 1.0, 1.0, 0.0, "planar_extension", None),
]


def test_known_2d_cases():
    df = run(SHEAR_2D[:3], 2, rtol=1e-9, atol=1e-12)
    assert (df.status == "ok").all()
    circle, ellipse_rigid, ellipse_soft = df.iloc[0], df.iloc[1], df.iloc[2]
    ref = naive.steady_2d_shear(0.2)
    assert circle.regime == "steady"
    assert circle.omega1_final == pytest.approx(ref["omega"], abs=1e-6)
    assert circle.theta_final == pytest.approx(ref["theta"], abs=1e-6)
    assert circle.mu_int_mean == pytest.approx(ref["mu_int"], abs=1e-6)
    assert circle.N1_mean == pytest.approx(ref["N1"], abs=1e-6)
    assert ellipse_rigid.regime == "tumbling"
    assert ellipse_rigid.period == pytest.approx(naive.jeffery_period(2.0), rel=1e-2)
    assert ellipse_rigid.theta_rate < 0
    assert ellipse_soft.regime == "trembling"
    assert ellipse_soft.theta_amp > 0.05 and np.isfinite(ellipse_soft.period)


def test_sphere_stretches_in_strong_planar_extension():
    df = run([(5.0, 1.0, 1.0, 0.0, "planar_extension", None),
              (0.1, 1.0, 1.0, 0.0, "planar_extension", None)], 3)
    assert df.regime.tolist() == ["stretching", "steady"]
    assert df.aspect_max.iloc[0] > CLASSIFICATION_DEFAULTS["max_aspect"]
    assert df.early_stop.iloc[0]


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("method", ["auto", "dopri5"])
def test_results_do_not_depend_on_threads_or_chunks(dim, method):
    # "auto" with stiff_below_G = 0.1 gives a chunk both RODAS4 and DOP853 cases.
    rng = np.random.default_rng(30)
    n = 24 if dim == 2 else 12
    rows = [(10 ** rng.uniform(-1.5, 0.5), rng.uniform(0.2, 1.0), rng.uniform(0.3, 1.0),
             rng.uniform(0, 90), "shear", None) for _ in range(n)]
    settings = {"t_end": 60.0 if dim == 2 else 30.0, "method": method, "stiff_below_G": 0.1}
    one = run(rows, dim, threads=1, **settings)
    two = run(rows, dim, threads=2, **settings)
    split = pd.concat([run(rows[:7], dim, threads=2, **settings),
                       run(rows[7:], dim, threads=2, **settings)], ignore_index=True)
    split["case_id"] = one["case_id"]
    pd.testing.assert_frame_equal(one, two, check_exact=True)
    pd.testing.assert_frame_equal(one, split, check_exact=True)
    expected = {"auto": {"rodas4", "dop853"}, "dopri5": {"dopri5"}}[method]
    assert set(one["stepper"]) == expected


def test_early_termination_changes_neither_regime_nor_period():
    rows = [*SHEAR_2D[:5], (0.3, 0.5, 1.0, 0.0, "shear", None), (0.8, 1.0, 1.0, 0.0, "shear", None)]
    early = run(rows, 2, t_end=300.0)
    full = run(rows, 2, t_end=300.0, early_stop=False)
    assert early.early_stop.all() and not full.early_stop.any()
    assert early.t_stop.max() < 300.0 and (full.t_stop == 300.0).all()
    assert early.regime.tolist() == full.regime.tolist()
    periodic = early.regime.isin(["tumbling", "trembling"])
    assert periodic.sum() >= 3
    np.testing.assert_allclose(early.period[periodic], full.period[periodic], rtol=1e-2)
    np.testing.assert_allclose(early.mu_int_mean, full.mu_int_mean, rtol=2e-2, atol=1e-3)


def test_3d_prolate_tumbles_near_the_jeffery_period_and_sphere_is_steady():
    r = 3.0
    rows = [(1e-2, 1.0 / r, 1.0 / r, 0.0, "shear", None), (0.4, 1.0, 1.0, 0.0, "shear", None)]
    df = run(rows, 3)
    assert df.regime.tolist() == ["tumbling", "steady"]
    assert df.period.iloc[0] == pytest.approx(naive.jeffery_period(r), rel=2e-2)
    assert df.omega2_final.iloc[1] > df.omega1_final.iloc[1]  # c stays near 1, b shrinks


def test_failed_case_is_reported_not_raised():
    df = run([(0.01, 0.5, 1.0, 0.0, "shear", None)], 2, max_steps=20)
    assert df.status.iloc[0] == "max_steps" and df.regime.iloc[0] == "failed"


BUDGET_CASES = [(0.2, 0.3, 0.6, 45.0, "shear", None), (0.005, 0.5, 1.0, 30.0, "shear", None),
                (1.0, 0.3, 0.5, 20.0, "shear", None)]


@pytest.mark.parametrize("dim", [2, 3])
def test_a_spent_cpu_budget_ends_a_case_with_status_budget_at_a_check(dim):
    """A budget of 1 ns is spent at the first check after the start: attempt 64."""
    df = run(BUDGET_CASES, dim, max_cpu_seconds=1e-9)
    assert list(df.status) == ["budget"] * 3
    assert list(df.regime) == ["failed"] * 3
    assert list(df.n_steps + df.n_rejected) == [64] * 3


@pytest.mark.parametrize("dim", [2, 3])
def test_a_budget_that_is_not_spent_changes_nothing(dim):
    unlimited = run(BUDGET_CASES, dim)
    ample = run(BUDGET_CASES, dim, max_cpu_seconds=1e6)
    assert (unlimited.status == "ok").all()
    pd.testing.assert_frame_equal(ample, unlimited, check_exact=True)
