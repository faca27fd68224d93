"""Bit-identical results across processes: compiled afresh or loaded from numba's cache.

Resume and cluster runs mix chunks computed by different processes, some of which compiled the
kernels and some of which loaded them from the cache; with value-changing fastmath flags those
differed in the last bit (see softparticles._jit). This runs the same chunk in a process with
an empty cache (cold compile), in one reusing that cache, and in this process, and compares the
three bit for bit. The cold process also shows that a 2-D DOP853 chunk compiled only its own
dimension's and stepper's code: the per-case kernels take the model variant and the stepper as
closure constants, which must reach the step loop as literals.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from softparticles.engine import CLASSIFICATION_DEFAULTS, INTEGRATION_DEFAULTS, evaluate_chunk
from test_batch import make_cases

TESTS = Path(__file__).resolve().parent


def chunk_result() -> pd.DataFrame:
    """A chunk of 2-D shear cases across the tumbling/trembling/steady regimes."""
    rng = np.random.default_rng(40)
    rows = [(10 ** rng.uniform(-1.5, 0.5), rng.uniform(0.2, 1.0), 1.0, rng.uniform(0, 90),
             "shear", None) for _ in range(16)]
    return evaluate_chunk(make_cases(rows, 2), 2, {**INTEGRATION_DEFAULTS, "t_end": 60.0},
                          CLASSIFICATION_DEFAULTS, 2)


def compiled_callees() -> list[int]:
    """How many signatures the one-dimension and one-stepper callees have compiled."""
    from softparticles.kernels.math.linalg import lu_factor_small
    from softparticles.kernels.model.rhs import rhs_2d, rhs_3d
    from softparticles.kernels.ode.dop853 import dop853_dense
    from softparticles.kernels.ode.dopri5 import dopri5_dense

    return [len(f.signatures) for f in
            (rhs_2d, dop853_dense, rhs_3d, lu_factor_small, dopri5_dense)]


@pytest.mark.slow
def test_cold_compiled_and_cached_kernels_agree_bit_for_bit(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    code = ("import sys; sys.path.insert(0, sys.argv[1]); "
            "from test_reproducibility import chunk_result, compiled_callees; "
            "chunk_result().to_pickle(sys.argv[2]); print(*compiled_callees())")
    frames = []
    for label in ("cold", "cached"):
        out = tmp_path / f"{label}.pkl"
        proc = subprocess.run([sys.executable, "-c", code, str(TESTS), str(out)], env=env,
                              check=True, timeout=900, capture_output=True, text=True)
        frames.append(pd.read_pickle(out))
        # Cold: only 2-D DOP853 code compiled. Cached: nothing compiled, the per-case closure
        # and the prange loop came from the cache.
        expected = ["1", "1", "0", "0", "0"] if label == "cold" else ["0"] * 5
        assert proc.stdout.split() == expected
    frames.append(chunk_result())
    for other in frames[1:]:
        pd.testing.assert_frame_equal(frames[0], other, check_exact=True)
