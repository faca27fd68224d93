"""The time-dependent-flow scripts (``--quick``) draw what studies/README.md describes.

Expected values come from docs/linear-viscoelasticity.md (the small-amplitude complex
viscosity, the linear relaxation time), not from earlier runs.
"""

import numpy as np
import pytest

import softparticles as sp
from study_outputs import assert_not_blank, run_study_script

QUICK = ("--quick", "--no-progress")


@pytest.fixture(scope="module")
def pipkin(tmp_path_factory):
    return run_study_script("pipkin_saos_laos", tmp_path_factory.mktemp("pipkin"), *QUICK)


@pytest.fixture(scope="module")
def recovery(tmp_path_factory):
    return run_study_script("cessation_recovery", tmp_path_factory.mktemp("recovery"), *QUICK)


@pytest.mark.slow
def test_pipkin_script_draws_its_figures(pipkin):
    for image in ("pipkin_eta_prime.png", "pipkin_moduli_ratio.png", "pipkin_I3.png",
                  "pipkin_along_G.png", "lissajous_elastic.png", "lissajous_viscous.png",
                  "moduli.png"):
        assert_not_blank(pipkin.out / image)
        assert image in pipkin.figures
    assert (pipkin.out / "summary.md").read_text().startswith("# pipkin_saos_laos\n")


@pytest.mark.slow
def test_pipkin_plane_is_linear_at_small_strain_and_nonlinear_at_large(pipkin):
    plane = sp.load(pipkin.out / "pipkin" / "data")
    assert (plane.regime == "periodic").mean() > 0.9
    small = plane[plane.strain_amplitude == plane.strain_amplitude.min()]  # gamma_0 = 0.01
    eta = -5.0 / 3.0 + (2.5 + 5.0 / 3.0) / (1.0 + 1.5j * small.De.to_numpy())
    np.testing.assert_allclose(small.eta_prime, eta.real, atol=2e-3 * np.abs(eta).max())
    # I3/I1 grows with the strain amplitude at every De.
    for _, line in plane.groupby("De"):
        ordered = line.sort_values("strain_amplitude").I3_I1.to_numpy()
        assert ordered[-1] > 10 * ordered[0]


@pytest.mark.slow
def test_small_amplitude_moduli_follow_the_closed_form(pipkin):
    for dim, (eta_0, eta_inf, lam) in ((2, (2.0, -2.0, 1.0)), (3, (2.5, -5.0 / 3.0, 1.5))):
        df = sp.load(pipkin.out / f"moduli_{dim}d" / "data")
        eta = eta_inf + (eta_0 - eta_inf) / (1.0 + 1j * lam * df.De.to_numpy())
        np.testing.assert_allclose(df.eta_prime + 1j * df.eta_double_prime, eta.conj(),
                                   atol=1e-4 * np.abs(eta).max())


@pytest.mark.slow
def test_recovery_script_draws_its_figures_and_the_linear_limit(recovery):
    for image in ("recovery_D.png", "recovery_time.png"):
        assert_not_blank(recovery.out / image)
    for dim, lam_over_g in ((2, 1.0), (3, 1.5)):
        df = sp.load(recovery.out / f"{dim}d" / "data")
        assert (df.regime == "recovered").all()
        smallest = df[df.G == df.G.min()].iloc[0]
        assert smallest.recovery_time == pytest.approx(lam_over_g * smallest.G, rel=2e-2)
