"""The paper-reproduction scripts (``--quick``) show what the paper's figures 2-9 show.

Expected values are the paper's closed forms and statements (Gao, Hu & Ponte Castañeda 2011,
sections 5 and 6), written out here independently of the scripts' own closed-form helpers.
"""

import math

import matplotlib
import numpy as np
import pandas as pd
import pytest

from study_outputs import assert_not_blank, legend_labels, run_study_script

PAPER_2D_FIGURES = (2, 3, 4, 5)
PAPER_3D_FIGURES = (6, 7, 8, 9)
ENGINE_SOURCES = ("newton", "simulate")


@pytest.fixture(scope="module")
def paper_2d(tmp_path_factory):
    return run_study_script("paper_2d", tmp_path_factory.mktemp("paper_2d"), "--quick")


@pytest.fixture(scope="module")
def paper_3d(tmp_path_factory):
    return run_study_script("paper_3d", tmp_path_factory.mktemp("paper_3d"), "--quick")


def engine_points(data):
    """Rows computed by the engine (Newton steady states, ends of long integrations)."""
    return data[data.source.isin(ENGINE_SOURCES)].sort_values("G")


def steady_2d(g):
    """The 2-D steady state (5.1), (5.5), (5.8) of an initially circular particle."""
    s = np.sqrt(1.0 + g**2)
    return {"omega": (s - g) ** 2, "theta": 0.5 * np.arctan(1.0 / g), "D": g / s,
            "mu_int": 2.0 * (1.0 - g**2), "N1": 8.0 * g}


@pytest.mark.parametrize(("study", "figures"), [("paper_2d", PAPER_2D_FIGURES),
                                                ("paper_3d", PAPER_3D_FIGURES)])
def test_every_figure_is_a_titled_picture_with_its_data(study, figures, request):
    run = request.getfixturevalue(study)
    assert matplotlib.get_backend().lower() == "agg"
    for k in figures:
        png = run.out / f"fig{k}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert_not_blank(png)
        fig = run.figures[png.name]
        assert fig.get_suptitle().startswith(f"Figure {k}") or any(
            ax.get_title().startswith(f"Figure {k}") for ax in fig.axes), png
        for ax in fig.axes:
            assert ax.get_xlabel() and ax.get_ylabel() and ax.lines, (png, ax.get_title())
        assert len(pd.read_parquet(run.out / f"fig{k}.parquet")) > 0


# --- 2-D, section 5 --------------------------------------------------------------------------

def test_2d_time_course_starts_round_and_stress_free_and_settles_on_the_steady_state(paper_2d):
    course = pd.read_parquet(paper_2d.out / "fig2.parquet")
    start, end = course.iloc[0], course.iloc[-1]
    assert start.t == 0.0 and start.omega == 1.0
    assert start.tau_aa == start.tau_bb == start.tau_ab == 0.0
    # In the particle's principal axes the shear stress stays zero throughout (figure 2b).
    assert np.abs(course.tau_ab).max() < 1e-9
    ref = steady_2d(end.G)
    assert end.omega == pytest.approx(ref["omega"], abs=1e-3)
    assert end.theta == pytest.approx(ref["theta"], abs=1e-3)


def test_2d_steady_states_lie_on_the_closed_forms(paper_2d):
    shape = engine_points(pd.read_parquet(paper_2d.out / "fig3.parquet"))
    assert set(shape.source) == set(ENGINE_SOURCES)
    ref = steady_2d(shape.G.to_numpy())
    assert np.allclose(shape.omega, ref["omega"], rtol=0, atol=1e-8)
    assert np.allclose(shape.theta, ref["theta"], rtol=0, atol=1e-8)
    # (5.2) rotated into the laboratory frame: tau_11 = 4G, tau_22 = 0, tau_12 = 2.
    assert np.allclose(shape.tau_11, 4.0 * shape.G, rtol=0, atol=1e-8)
    assert np.allclose(shape.tau_22, 0.0, rtol=0, atol=1e-8)
    assert np.allclose(shape.tau_12, 2.0, rtol=0, atol=1e-8)
    deformation = engine_points(pd.read_parquet(paper_2d.out / "fig4.parquet"))
    assert np.allclose(deformation.D, steady_2d(deformation.G.to_numpy())["D"], atol=1e-8)
    rheology = engine_points(pd.read_parquet(paper_2d.out / "fig5.parquet"))
    ref = steady_2d(rheology.G.to_numpy())
    assert np.allclose(rheology.mu_int, ref["mu_int"], rtol=0, atol=1e-8)
    assert np.allclose(rheology.N1, ref["N1"], rtol=0, atol=1e-8)


def test_2d_particle_deforms_more_and_aligns_with_the_flow_as_G_grows(paper_2d):
    newton = pd.read_parquet(paper_2d.out / "fig3.parquet").query("source == 'newton'")
    newton = newton.sort_values("G")
    assert np.all(np.diff(newton.omega) < 0)
    assert np.all(np.diff(newton.theta) < 0) and newton.theta.max() < math.pi / 4
    deformation = pd.read_parquet(paper_2d.out / "fig4.parquet").query("source == 'newton'")
    assert np.all(np.diff(deformation.sort_values("G").D) > 0)


def test_2d_deformation_figure_draws_the_closed_form_over_the_linear_theory(paper_2d):
    fig = paper_2d.figures["fig4.png"]
    (ax,) = fig.axes
    assert ax.get_xlabel() == "$G$" and "D" in ax.get_ylabel()
    assert ax.get_xlim() == (0.0, 2.0) and ax.get_ylim() == (0.0, 1.0)
    labels = legend_labels(ax.get_legend())
    assert len(labels) == 4 and any("linear theory" in text for text in labels)
    closed, linear = ax.lines[:2]
    g = np.asarray(closed.get_xdata())
    assert np.allclose(closed.get_ydata(), g / np.sqrt(1.0 + g**2))
    assert np.allclose(linear.get_ydata(), linear.get_xdata())


def test_2d_rheology_figure_marks_the_neutral_G_where_the_viscosity_vanishes(paper_2d):
    viscosity, normal = paper_2d.figures["fig5.png"].axes
    curve = viscosity.lines[0]
    g = np.asarray(curve.get_xdata())
    assert np.allclose(curve.get_ydata(), 2.0 * (1.0 - g**2))
    # mu' = 2 (1 - G^2) changes sign at G = 1: the dashed vertical marker.
    verticals = [line for line in viscosity.lines
                 if len(set(line.get_xdata())) == 1 and line.get_linestyle() == "--"]
    assert [line.get_xdata()[0] for line in verticals] == [1.0]
    g = np.asarray(normal.lines[0].get_xdata())
    assert np.allclose(normal.lines[0].get_ydata(), 8.0 * g)


# --- 3-D, section 6 --------------------------------------------------------------------------

def test_3d_time_course_keeps_the_volume_and_c_grows_slightly_above_the_radius(paper_3d):
    course = pd.read_parquet(paper_3d.out / "fig6.parquet")
    assert np.allclose(course.a * course.b * course.c, 1.0, atol=1e-8)  # incompressible
    assert (course.a.iloc[0], course.b.iloc[0], course.c.iloc[0]) == (1.0, 1.0, 1.0)
    assert 1.0 < course.c.max() < 1.05
    assert np.abs(course.tau_ab).max() < 1e-9
    # The end of the course approaches the steady state of figure 7's Newton line.
    newton = pd.read_parquet(paper_3d.out / "fig7.parquet").query("source == 'newton'")
    end = course.iloc[-1]
    for column in ("omega1", "omega2", "theta"):
        assert end[column] == pytest.approx(np.interp(end.G, newton.G, newton[column]),
                                            abs=5e-3), column


def test_3d_small_deformation_slope_and_growth_with_G(paper_3d):
    steady = pd.read_parquet(paper_3d.out / "fig7.parquet")
    newton = steady.query("source == 'newton'").sort_values("G")
    # Figure 7(c): D = 1.25 G at small G (the paper reads 1.24 off its figure).
    first = newton.iloc[0]
    assert first.G < 0.01 and first.D / first.G == pytest.approx(1.24, abs=0.015)
    assert np.all(np.diff(newton.D) > 0) and np.all(np.diff(newton.omega1) < 0)
    assert newton.theta.iloc[0] == pytest.approx(math.pi / 4, abs=0.01)
    assert np.all(np.diff(newton.theta) < 0)


def test_3d_roscoe_and_long_integration_give_the_same_steady_state(paper_3d):
    steady = pd.read_parquet(paper_3d.out / "fig7.parquet")
    assert set(steady.source) == {"newton", "roscoe", "simulate"}
    both = steady[steady.source.isin(["roscoe", "simulate"])]
    shared = both.groupby(both.G.round(9)).filter(lambda rows: len(rows) == 2)
    assert len(shared) == 2  # quick mode: G = 1.5 in both
    roscoe, simulated = (shared[shared.source == s].iloc[0] for s in ("roscoe", "simulate"))
    for column in ("omega1", "omega2", "theta", "a", "b", "c", "tau_aa", "tau_bb", "tau_cc"):
        assert simulated[column] == pytest.approx(roscoe[column], abs=1e-8), column


def test_3d_viscosity_starts_at_einsteins_and_changes_sign_near_0_88(paper_3d):
    rheology = pd.read_parquet(paper_3d.out / "fig8.parquet")
    newton = rheology.query("source == 'newton'").sort_values("G")
    assert newton.mu_int.iloc[0] == pytest.approx(2.5, abs=1e-3)  # Einstein, G -> 0
    assert np.all(np.diff(newton.mu_int) < 0)
    sign_change = np.flatnonzero(np.diff(np.sign(newton.mu_int)))
    assert len(sign_change) == 1
    k = sign_change[0]
    assert newton.G.iloc[k] < 0.88 < newton.G.iloc[k + 1]
    (g0,) = rheology.query("source == 'neutral_G'").G
    assert g0 == pytest.approx(0.88, abs=0.005)  # the paper: "approximately 0.88"
    markers = [line for line in paper_3d.figures["fig8.png"].axes[0].lines
               if len(set(line.get_xdata())) == 1 and line.get_linestyle() == "--"]
    assert [line.get_xdata()[0] for line in markers] == [pytest.approx(g0)]


def test_3d_normal_stress_differences_have_opposite_signs(paper_3d):
    rheology = pd.read_parquet(paper_3d.out / "fig8.parquet")
    engine = rheology[rheology.source != "neutral_G"]
    assert np.all(engine.N1 > 0) and np.all(engine.N2 < 0)
    assert np.all(np.abs(engine.N2) < engine.N1)


def test_3d_viscosity_in_time_starts_at_minus_five_thirds_and_overshoots(paper_3d):
    course = pd.read_parquet(paper_3d.out / "fig9.parquet")
    assert sorted(course.G.unique()) == [0.2, 0.88, 1.5]
    for g, one in course.groupby("G"):
        one = one.sort_values("t")
        assert one.mu_int.iloc[0] == pytest.approx(-5.0 / 3.0, abs=1e-9)
        assert one.N1.iloc[0] == 0.0
        final = one.mu_int.iloc[-1]
        # Either side of the neutral G ~ 0.88 the viscosity settles above or below zero.
        if g < 0.8:
            assert final > 0
        elif g > 1.0:
            assert final < 0
        else:
            assert abs(final) < 0.1
        if g > 0.8:
            assert one.mu_int.max() > final + 0.5  # the overshoot before it settles
