"""The flop counter of ``research/flop_count.py`` counts what its docstring says it counts.

* A counting float counts each ``+ - * /`` it takes part in once, and nothing for negation,
  ``abs``, comparisons or operations between plain constants; ``sqrt`` through the ``math``
  stand-in counts one flop, ``exp`` one call.
* Run as the benchmark suite runs it (its own process), the interpreted right-hand side gives
  the compiled kernel's derivatives bit for bit, so the count follows the compiled code path;
  every flop is attributed to a part of ``rhs_2d``/``rhs_3d``.
"""

import json
import math
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import flop_count
import pytest

SCRIPT = Path(flop_count.__file__)


@pytest.fixture
def counts():
    flop_count.COUNTS.clear()
    yield flop_count.COUNTS
    flop_count.COUNTS.clear()


def test_counting_float_counts_each_arithmetic_operation_once(counts):
    x = flop_count.CountingFloat(2.0)
    y = (x * 3.0 + 1.0) / x - 0.5
    assert float(y) == 3.0
    assert counts == Counter({"mul": 1, "add": 1, "div": 1, "sub": 1})


def test_sign_changes_comparisons_and_constants_are_free(counts):
    x = flop_count.CountingFloat(-2.0)
    assert -x > 0.0 and abs(x) == 2.0 and min(x, 1.0) == x
    assert 2.0 * 3.0 + 1.0 == 7.0  # plain floats: folded by the compiler, not counted
    assert counts == Counter()


def test_math_stand_in_counts_sqrt_as_a_flop_and_exp_as_a_call(counts):
    shim = flop_count._MathShim("math")
    assert float(shim.sqrt(flop_count.CountingFloat(4.0))) == 2.0
    assert float(shim.exp(flop_count.CountingFloat(0.0))) == 1.0
    assert counts == Counter({"sqrt": 1, "call:exp": 1})


def test_interpreted_right_hand_side_is_the_compiled_one_and_every_flop_has_a_part():
    # A process of its own: the counter rewires the kernel modules irreversibly.
    proc = subprocess.run([sys.executable, str(SCRIPT), "--states", "3"], capture_output=True,
                          text=True, check=True, env=os.environ.copy())
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(result) == {"2", "3"}
    for summary in result.values():
        assert summary["n_states"] == 3
        assert summary["max_diff_vs_compiled"] == 0.0
        assert summary["flops_min"] > 0
        assert math.isclose(sum(summary["parts_flops_mean"].values()), summary["flops_mean"])
    # Three-dimensional: twice the state components, an eigen-solver and elliptic integrals.
    assert result["3"]["flops_mean"] > 2 * result["2"]["flops_mean"]
