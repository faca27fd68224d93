"""Amplitudes of a trembling particle: the extremes of theta, b/a, c/a on the continuous solution.

A study reports ``theta_amp``, ``omega1_amp``, ``omega2_amp`` (half the range over the analysis
window). The extremes lie between steps; they are located on each stepper's dense output where
the signal's rate changes sign. Reference: the same window of a trajectory integrated at rtol
1e-11 and sampled every ~1e-4 periods (sampling error ~1e-8 of the amplitude). Taking the
extremes at the step ends instead was up to 2 % off.
"""

import numpy as np
import pytest

from softparticles import simulate
from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS, evaluate_chunk
from test_batch import make_cases

# (G, b/a, c/a, theta0_deg): trembling in 2-D and 3-D at the default settings.
TREMBLING = [(1.0, 0.3, 0.5, 20.0), (0.5, 0.5, 0.8, 10.0), (0.3, 0.6, 1.0, 0.0)]
SIGNALS = ("theta", "omega1", "omega2")


def reference_amplitudes(row, dim):
    g, ab, ac, th = row.G, row.aspect_b, row.aspect_c, row.theta0_deg
    t_eval = np.linspace(row.window_start, row.t_stop, 100_001)
    ref = simulate(g, axes=(1.0, ab) if dim == 2 else (1.0, ab, ac), dim=dim,
                   orientation_deg=(th,) if dim == 2 else (th, 0.0, 0.0), t_end=row.t_stop,
                   t_eval=t_eval, rtol=1e-11, atol=1e-13, method="dop853")
    return {name: 0.5 * (ref[name].max() - ref[name].min()) for name in SIGNALS}


@pytest.mark.parametrize("method", ["dop853", "dopri5", "rodas4"])
@pytest.mark.parametrize("dim", [2, 3])
def test_amplitudes_are_those_of_the_continuous_solution(dim, method):
    cases = make_cases([(g, ab, ac, th, "shear", None) for g, ab, ac, th in TREMBLING], dim)
    df = evaluate_chunk(cases, dim, {**INTEGRATION_DEFAULTS, "method": method},
                        CLASSIFICATION_DEFAULTS)
    assert list(df.regime) == ["trembling"] * len(TREMBLING)
    for _, row in df.iterrows():
        ref = reference_amplitudes(row, dim)
        for name in SIGNALS[:dim]:
            assert row[f"{name}_amp"] == pytest.approx(ref[name], rel=5e-5), (row.G, name)
