"""The phase-diagram scripts (``--quick``) show the regimes that studies/README.md describes.

Expected values come from physics and the project's notes, not from earlier runs: Jeffery's
period ``2 pi (r + 1/r)`` of a rigid ellipse (and its analogue in the mixed flows), the 2-D
steady state (5.1), (5.8), the mirror symmetry of shear about the flow plane, and the
regime boundaries the notes and the seed paper report.
"""

import json
import math

import numpy as np
import pandas as pd
import pytest

import softparticles as sp
from softparticles.plots import REGIME_COLORS
from study_outputs import (
    assert_not_blank,
    colour_at,
    has_colour,
    legend_counts,
    legend_labels,
    load_study,
    run_study_script,
)

QUICK = ("--quick", "--no-progress")
SCRIPTS = {"shear_2d": "phase_shear_2d", "shear_3d": "phase_shear_3d",
           "flow_type": "phase_flow_type"}


def jeffery_period(r):
    """Full tumbling turn of a rigid ellipse (or spheroid) of axis ratio r in unit shear."""
    return 2.0 * math.pi * (r + 1.0 / r)


def results(directory):
    """Every study result under ``directory`` (one per spec the script ran), as one frame."""
    return pd.concat([sp.load(manifest.parent)
                      for manifest in sorted(directory.rglob("_manifest.json"))],
                     ignore_index=True)


def regime_grid(df, index, columns):
    return df.pivot(index=index, columns=columns, values="regime")


@pytest.fixture(scope="module")
def shear_2d(tmp_path_factory):
    return run_study_script(SCRIPTS["shear_2d"], tmp_path_factory.mktemp("shear_2d"), *QUICK)


@pytest.fixture(scope="module")
def shear_3d(tmp_path_factory):
    return run_study_script(SCRIPTS["shear_3d"], tmp_path_factory.mktemp("shear_3d"), *QUICK)


@pytest.fixture(scope="module")
def flow_type(tmp_path_factory):
    return run_study_script(SCRIPTS["flow_type"], tmp_path_factory.mktemp("flow_type"), *QUICK)


@pytest.mark.parametrize(
    ("study", "images"),
    [
        ("shear_2d", ["regime.png", "period.png", "mu_int.png", "N1.png"]),
        ("shear_3d", ["prolate_regime.png", "prolate_out_of_plane.png", "oblate_regime.png",
                      "oblate_out_of_plane.png", "triaxial_regime.png",
                      "triaxial_out_of_plane.png"]),
        ("flow_type", ["regime.png"]),
    ],
)
def test_quick_mode_writes_pictures_and_a_summary(study, images, request):
    run = request.getfixturevalue(study)
    for image in images:
        assert_not_blank(run.out / image)
        assert image in run.figures
    assert (run.out / "summary.md").read_text().startswith(f"# {SCRIPTS[study]}\n")


# --- 2-D shear --------------------------------------------------------------------------------

def test_2d_study_covers_its_design(shear_2d):
    df = results(shear_2d.out)
    # 12 G x 10 b/a x 2 initial angles; no case fails.
    assert len(df) == 240 and df.G.nunique() == 12 and df.aspect_b.nunique() == 10
    assert set(df.theta0_deg) == {0.0, 45.0}
    assert (df.status == "ok").all() and not (df.regime == "failed").any()


def test_stiff_elongated_particles_tumble_with_jefferys_period_at_small_G(shear_2d):
    df = results(shear_2d.out)
    # Nearly rigid (G <= 0.03) and slender enough for two turns within the quick run's window
    # after the transient (Jeffery period < 20 for b/a > 0.36), but not round.
    rigid = df[(df.G <= 0.03) & (df.aspect_b > 0.36) & (df.aspect_b < 1.0)]
    assert len(rigid) >= 40
    assert (rigid.regime == "tumbling").all()
    stiffest = rigid[rigid.G < 0.01]
    assert np.allclose(stiffest.period, jeffery_period(stiffest.aspect_b), rtol=2e-3)


def test_round_particles_reach_the_closed_form_steady_state(shear_2d):
    df = results(shear_2d.out)
    round_ = df[df.aspect_b == 1.0]
    assert not round_.regime.isin(["tumbling", "trembling", "stretching"]).any()
    # The approach is weakly damped at large G: within t_end = 60 it is steady up to G ~ 2.
    steady = round_[round_.G < 2.0]
    assert (steady.regime == "steady").all()
    g = steady.G.to_numpy()
    s = np.sqrt(1.0 + g**2)
    assert np.allclose(steady.omega1_final, (s - g) ** 2, rtol=0, atol=1e-5)  # (5.1)
    assert np.allclose(steady.theta_mean, 0.5 * np.arctan(1.0 / g), rtol=0, atol=1e-5)
    assert np.allclose(steady.mu_int_mean, 2.0 * (1.0 - g**2), rtol=1e-5, atol=1e-5)  # (5.8)
    assert np.allclose(steady.N1_mean, 8.0 * g, rtol=1e-5, atol=1e-5)


def test_tumbling_gives_way_to_trembling_near_G_0_3_to_0_5_for_b_over_a_one_half(shear_2d):
    # The notes: b/a = 0.5 tumbles up to G = 0.3 and trembles from 0.5. The grid rows either
    # side of 0.5 (0.47, 0.58) are close enough for the boundary to move by less than a factor
    # 1.3 in G (it moves by about 2.5 between b/a = 0.5 and 0.25).
    df = results(shear_2d.out)
    near_half = df[(df.aspect_b > 0.4) & (df.aspect_b < 0.6)]
    assert near_half.aspect_b.nunique() == 2
    assert (near_half[near_half.G < 0.3 / 1.3].regime == "tumbling").all()
    softer = near_half[(near_half.G > 0.5 * 1.3) & (near_half.G < 2.0)]
    assert len(softer) and (softer.regime == "trembling").all()


def test_boundary_moves_to_larger_G_for_more_elongated_shapes(shear_2d):
    df = results(shear_2d.out)
    for theta0, panel in df.groupby("theta0_deg"):
        grid = regime_grid(panel, "aspect_b", "G")
        rows = grid[(grid.index > 0.25) & (grid.index < 1.0)]
        first_trembling = [row.index[row.eq("trembling")].min() for _, row in rows.iterrows()]
        assert not any(math.isnan(g) for g in first_trembling), theta0
        assert np.all(np.diff(first_trembling) <= 0), (theta0, first_trembling)
        assert first_trembling[0] > first_trembling[-1]
        # b/a = 0.25 still tumbles at G = 1 (the notes): nothing that slender trembles below.
        slender = panel[(panel.aspect_b < 0.3) & (panel.G < 1.0)]
        assert not slender.regime.isin(["trembling", "steady"]).any(), theta0


def test_initial_angle_hardly_moves_the_boundary(shear_2d):
    df = results(shear_2d.out)
    by_angle = df.pivot_table(index=["G", "aspect_b"], columns="theta0_deg", values="regime",
                              aggfunc="first")
    decided = by_angle[(by_angle != "undetermined").all(axis=1)]
    assert len(decided) > 0.7 * len(by_angle)
    assert (decided[0.0] != decided[45.0]).mean() <= 0.05


def test_2d_regime_map_shows_the_regimes_in_their_corners(shear_2d):
    fig = shear_2d.figures["regime.png"]
    png = shear_2d.out / "regime.png"
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == ["θ₀ (deg) = 0", "θ₀ (deg) = 45"]
    (legend,) = fig.legends
    counts = legend_counts(legend)
    assert sum(counts.values()) == 240
    assert {"tumbling", "trembling", "steady"} <= set(counts)
    for ax in panels:
        assert ax.get_xscale() == "log" and ax.get_yscale() == "linear"
        lo, hi = ax.get_xlim()
        assert lo < 1e-3 and hi > 10.0
        assert ax.get_ylim()[0] < 0.05 and ax.get_ylim()[1] > 1.0
        # Rigid elongated: tumbling; round: steady; soft elongated: trembling.
        for g, b, regime in ((1e-3, 0.683, "tumbling"), (0.03, 1.0, "steady"),
                             (1.87, 0.578, "trembling")):
            rgb = colour_at(png, fig, ax, g, b)
            assert has_colour(rgb, REGIME_COLORS[regime]), (ax.get_title(), g, b, regime, rgb)
    assert {ax.get_xlabel() for ax in panels} == {"G"}
    assert panels[0].get_ylabel() == "b/a (initial)"


def test_2d_number_maps_have_colour_bars_over_the_expected_ranges(shear_2d):
    period = shear_2d.figures["period.png"]
    bar = period.axes[-1]
    assert bar.get_ylabel() == "period (1/rate)"
    low, high = bar.get_ylim()
    # The map spans the Jeffery periods of the tumbling grid rows (b/a 0.37 to 0.89).
    assert low <= jeffery_period(0.894) and high >= jeffery_period(0.367)
    viscosity = shear_2d.figures["mu_int.png"]
    assert viscosity.axes[-1].get_ylabel() == "intrinsic viscosity μ_int (mean)"
    # mu' is mapped for G <= 1.5 only, the other maps over the whole G range.
    assert viscosity.axes[0].get_xlim()[1] < 2.0
    assert period.axes[0].get_xlim()[1] > 10.0


# --- 3-D shear --------------------------------------------------------------------------------

def test_elongated_spheroids_tumble_at_small_G_with_jefferys_period(shear_3d):
    df = results(shear_3d.out)
    rigid = df[(df.G == df.G.min()) & (df.aspect_b < 1.0)]  # prolate and triaxial
    assert len(rigid) == 8 and (rigid.regime == "tumbling").all()
    # Long axis in the flow plane, c along the vorticity: rotation of the a-b section.
    in_plane = rigid[rigid.phi0_deg == 0.0]
    assert np.allclose(in_plane.period, jeffery_period(in_plane.aspect_b), rtol=2e-3)


def test_oblate_particles_do_not_tumble(shear_3d):
    df = results(shear_3d.out)
    oblate = df[df.aspect_b == 1.0]
    assert len(oblate) == 20
    assert not (oblate.regime == "tumbling").any()
    # They tremble or reach a steady state (stretching at the largest G, or undecided).
    assert oblate.regime.isin(["steady", "trembling"]).mean() > 0.5


def test_spheroids_tremble_between_tumbling_and_stretching(shear_3d):
    df = results(shear_3d.out)
    order = {"tumbling": 0, "trembling": 1, "stretching": 2}
    moderate = df[(df.aspect_c == 0.6) & (df.aspect_b < 1.0) & (df.phi0_deg == 0.0)]
    for aspect_b, one in moderate.groupby("aspect_b"):
        seen = [order[r] for r in one.sort_values("G").regime if r in order]
        assert seen == sorted(seen) and set(seen) == {0, 1, 2}, (aspect_b, seen)
    # At the largest G every shape stretches while aligning with the flow.
    assert (df[df.G == df.G.max()].regime == "stretching").all()


def test_a_start_in_the_flow_plane_stays_in_it(shear_3d):
    # Shear is mirror-symmetric about the flow plane, so is a start with phi0 = 0.
    df = results(shear_3d.out)
    in_plane = df[df.phi0_deg == 0.0]
    assert len(in_plane) == len(df) / 2
    assert np.abs(in_plane.phi_final).max() < 1e-9


def test_3d_maps_show_regime_and_orbit_panels(shear_3d):
    png = shear_3d.out / "prolate_regime.png"
    fig = shear_3d.figures[png.name]
    in_plane, tilted = fig.axes[:2]
    assert in_plane.get_title() == "prolate: φ₀ = 0°, θ₀ = 0°"
    assert tilted.get_title() == "prolate: φ₀ = 45°, θ₀ = 0°"
    assert in_plane.get_ylabel() == "r (initial axis ratio)" and in_plane.get_xlabel() == "G"
    assert has_colour(colour_at(png, fig, in_plane, 0.01, 0.6), REGIME_COLORS["tumbling"])
    assert has_colour(colour_at(png, fig, in_plane, 10.0, 0.3), REGIME_COLORS["stretching"])
    orbit = shear_3d.figures["prolate_out_of_plane.png"]
    regime_ax, orbit_ax = orbit.axes[:2]
    assert regime_ax.get_title().endswith("regime") and orbit_ax.get_title().endswith("orbit")
    assert orbit_ax.get_ylabel() == "φ₀ (deg)"
    orbits = legend_counts(orbit_ax.get_legend())
    assert set(orbits) <= {"in-plane", "kayaking", "rolling", "undetermined"}
    assert sum(orbits.values()) == 5 * 2  # the quick run's G x phi0 at r = 0.3


# --- mixed flows ------------------------------------------------------------------------------

def rotation_dominated_period(lam, aspect):
    """Period of a rigid spheroid (axis ratio ``aspect`` < 1) in L0 = [[0, 1], [lam, 0]].

    Jeffery's equation in the flow plane, d(phi)/dt = -w + B e cos(2 phi), with the vorticity
    w = (1 - lam) / 2, the strain rate e = (1 + lam) / 2 and Bretherton's B = (p^2 - 1) /
    (p^2 + 1), p = 1 / aspect, turns once in 2 pi / sqrt(w^2 - (B e)^2) (shear: Jeffery).
    """
    p = 1.0 / aspect
    b = (p**2 - 1.0) / (p**2 + 1.0)
    return 2.0 * math.pi / math.sqrt(((1.0 - lam) / 2.0) ** 2 - (b * (1.0 + lam) / 2.0) ** 2)


def test_nothing_stretches_in_rotation_dominated_flows(flow_type):
    df = results(flow_type.out)
    assert len(df) == 2 * 9 * 6
    assert not (df[df.lam < 0].regime == "stretching").any()
    sphere = df[df.aspect_b == 1.0]
    # Solid rotation leaves a sphere a stress-free sphere.
    assert (sphere[sphere.lam == -1.0].regime == "steady").all()


def test_rigid_prolate_turns_with_jeffery_period_of_the_mixed_flow(flow_type):
    df = results(flow_type.out)
    prolate = df[(df.aspect_b == 0.5) & (df.lam <= 0.0)]
    rigid = prolate[prolate.G == prolate.G.min()]
    assert len(rigid) == 5 and (rigid.regime == "tumbling").all()
    expected = [rotation_dominated_period(lam, 0.5) for lam in rigid.lam]
    assert np.allclose(rigid.period, expected, rtol=2e-3)
    assert rotation_dominated_period(0.0, 0.5) == pytest.approx(jeffery_period(0.5))
    # In solid rotation the particle turns with the fluid, at unit rate, whatever G.
    rotation = prolate[prolate.lam == -1.0]
    assert (rotation.regime == "tumbling").all()
    assert np.allclose(rotation.period, 2.0 * math.pi, rtol=1e-3)


@pytest.mark.parametrize(("lam", "g_c"), [(0.25, 0.54), (0.5, 0.38), (1.0, 0.30)])
def test_sphere_stretches_above_the_critical_G_of_extensional_flows(flow_type, lam, g_c):
    # G_c as studies/README.md gives it from the full grid (60 G over three decades, 12 %
    # apart): no stretching 12 % below it, stretching from it on.
    sphere = results(flow_type.out).query("aspect_b == 1.0")
    one = sphere[np.isclose(sphere.lam, lam)]
    assert (one[one.G < g_c / 1.12].regime == "steady").all()
    above = one[one.G >= g_c]
    assert len(above) and (above.regime == "stretching").all()


def test_critical_G_falls_as_the_flow_becomes_more_extensional(flow_type):
    for shape in ("sphere", "prolate"):
        crit = pd.read_csv(flow_type.out / f"critical_G_{shape}.csv")
        assert crit.lam.is_monotonic_increasing and len(crit) == 9
        assert crit[crit.lam < 0].G_c.isna().all(), shape
        extensional = crit[crit.lam > 0].G_c
        assert extensional.notna().all() and np.all(np.diff(extensional) <= 0), shape
    sphere, prolate = (pd.read_csv(flow_type.out / f"critical_G_{s}.csv").set_index("lam").G_c
                       for s in ("sphere", "prolate"))
    assert (prolate[prolate.index > 0] <= sphere[sphere.index > 0]).all()


def test_flow_type_map_draws_both_shapes_with_the_critical_G_curve(flow_type):
    png = flow_type.out / "regime.png"
    fig = flow_type.figures[png.name]
    sphere_ax, prolate_ax = fig.axes[:2]
    assert sphere_ax.get_title().startswith("sphere") and prolate_ax.get_title().startswith(
        "prolate")
    for ax in (sphere_ax, prolate_ax):
        assert ax.get_xlabel() == "λ (flow type)" and ax.get_yscale() == "log"
        assert "G_c (first stretching)" in legend_labels(ax.get_legend())
        (curve,) = [line for line in ax.lines if line.get_label() == "G_c (first stretching)"]
        lam, g_c = np.asarray(curve.get_xdata()), np.asarray(curve.get_ydata())
        assert np.isnan(g_c[lam < 0]).all() and np.isfinite(g_c[lam > 0]).all()
    assert has_colour(colour_at(png, fig, sphere_ax, -1.0, 0.01), REGIME_COLORS["steady"])
    assert has_colour(colour_at(png, fig, sphere_ax, 1.0, 10.0), REGIME_COLORS["stretching"])
    assert has_colour(colour_at(png, fig, prolate_ax, -1.0, 1.0), REGIME_COLORS["tumbling"])


# --- resuming and the critical-G helper -------------------------------------------------------

def test_overwrite_recomputes_output_of_another_engine_revision(tmp_path):
    module = load_study("phase_flow_type")
    args = ["--quick", "--no-progress", "--out", str(tmp_path)]
    assert module.main(args) == 0
    manifest_path = next(tmp_path.rglob("_manifest.json"))
    manifest = json.loads(manifest_path.read_text())
    manifest["engine_revision"] = manifest["engine_revision"] - 1  # as if written earlier
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="another revision of the engine"):
        module.main(args)
    assert module.main([*args, "--overwrite"]) == 0
    rewritten = json.loads(manifest_path.read_text())
    assert rewritten["engine_revision"] == manifest["engine_revision"] + 1


def test_critical_g_is_the_first_stretching_case():
    module = load_study("phase_flow_type")
    df = pd.DataFrame({"lam": [0.5, 0.5, 0.5, -1.0], "G": [0.1, 1.0, 3.0, 1.0],
                       "regime": ["steady", "stretching", "stretching", "steady"]})
    crit = module.critical_g(df)
    assert crit.set_index("lam")["G_c"].to_dict() == pytest.approx({-1.0: float("nan"), 0.5: 1.0},
                                                                  nan_ok=True)
