"""Bit-identical results across processes: compiled afresh or loaded from numba's cache.

Resume and cluster runs mix chunks computed by different processes, some of which compiled the
kernels and some of which loaded them from the cache; with value-changing fastmath flags those
differed in the last bit (see softparticles._jit). This runs the same chunk in a process with
an empty cache (cold compile), in one reusing that cache, and in this process, and compares the
three bit for bit.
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


@pytest.mark.slow
def test_cold_compiled_and_cached_kernels_agree_bit_for_bit(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    code = ("import sys; sys.path.insert(0, sys.argv[1]); "
            "from test_reproducibility import chunk_result; "
            "chunk_result().to_pickle(sys.argv[2])")
    frames = []
    for label in ("cold", "cached"):
        out = tmp_path / f"{label}.pkl"
        subprocess.run([sys.executable, "-c", code, str(TESTS), str(out)], env=env, check=True,
                       timeout=900)
        frames.append(pd.read_pickle(out))
    frames.append(chunk_result())
    for other in frames[1:]:
        pd.testing.assert_frame_equal(frames[0], other, check_exact=True)
