"""Kernels compiled by different processes, then loaded from one numba cache by another.

This is the normal life of a cache: a 2-D study today, a 3-D one tomorrow, then a study or a
cluster's workers that load both. numba names a compiled function's symbol after its qualified
name, a per-process counter and its argument types; closures made by one factory (the batch
engine's per-case kernels, one per dimension and stepper) differed only in the counter, so a
process that loaded two of them from the cache could run every case through whichever it had
loaded last. softparticles._jit now names a closure after its constants. Each test starts from
an empty ``NUMBA_CACHE_DIR``, fills it from several processes, one per kernel, and checks
every row bit for bit against what the compiling process computed.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numba
import numpy as np
import pandas as pd
import pytest

import cache_processes as cp

pytestmark = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="needs numba's cache")

TESTS = Path(__file__).resolve().parent
TIMEOUT = 900
#: Summary columns that only exist in 3-D: NaN in every 2-D row.
ONLY_3D = ("omega2_mean", "omega2_amp", "N2_mean", "N2_final", "omega2_final", "phi_final",
           "psi_final", "tau_cc_final", "tau_ac_final", "tau_bc_final")


def run_processes(jobs, cache_dir, tmp_path):
    """Run ``cache_processes.py`` jobs, two at a time, sharing one cache; unpickle their results."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}

    def run(args):
        out = tmp_path / ("-".join(map(str, args)).replace("/", "_") + ".pkl")
        subprocess.run([sys.executable, str(TESTS / "cache_processes.py"), *map(str, args),
                        str(out)], env=env, check=True, timeout=TIMEOUT, capture_output=True)
        return pickle.loads(out.read_bytes())

    with ThreadPoolExecutor(2) as pool:
        return list(pool.map(run, jobs))


@pytest.fixture(scope="module")
def filled_cache(tmp_path_factory):
    """An empty cache filled by six processes, each compiling one (dim, stepper) batch kernel.

    Returns the cache directory and the rows each process computed, by (dim, stepper).
    """
    tmp_path = tmp_path_factory.mktemp("cache")
    cache_dir = tmp_path / "numba-cache"
    combos = [(dim, stepper) for dim in (2, 3) for stepper in cp.STEPPERS]
    results = run_processes([("compile-batch", dim, stepper) for dim, stepper in combos],
                            cache_dir, tmp_path)
    return cache_dir, dict(zip(combos, results, strict=True))


def expected_chunk(reference, method, dim):
    """The rows of a LOAD_ORDER chunk as the compiling processes computed them."""
    if method == "auto":
        parts = [reference[dim, "rodas4"], reference[dim, "dop853"]]
        frame = pd.concat(parts).sort_values("case_id", kind="stable")
        return frame.reset_index(drop=True)
    return reference[dim, method]


@pytest.mark.slow
def test_batch_kernels_compiled_by_different_processes_each_run_their_own_cases(
        filled_cache, tmp_path):
    cache_dir, reference = filled_cache
    (frames, loaded), = run_processes([("load-batch",)], cache_dir, tmp_path)
    # The loading process took every kernel from the cache: it compiled none of them.
    assert all(hits == 1 and misses == 0 for hits, misses in loaded.values()), loaded
    for method, dim, frame in frames:
        expected = expected_chunk(reference, method, dim)
        pd.testing.assert_frame_equal(frame, expected, check_exact=True)
        if method == "auto":
            stiff = frame["G"] < cp.STIFF_BELOW_G
            assert (frame["stepper"][stiff] == "rodas4").all() and stiff.any()
            assert (frame["stepper"][~stiff] == "dop853").all() and (~stiff).any()
        else:
            assert (frame["stepper"] == method).all()
        if dim == 2:
            assert frame[list(ONLY_3D)].isna().all().all()
        else:
            assert frame[["omega2_final", "N2_mean"]].notna().all().all()
        assert (frame["status"] == "ok").all()
    # And the same as this process computes, which loads or compiles them all itself.
    for method, dim, frame in frames[:4]:
        here = cp.run_chunk(dim, method)
        pd.testing.assert_frame_equal(frame, here, check_exact=True)


@pytest.mark.slow
def test_simulate_kernels_compiled_by_different_processes_each_run_their_own_stepper(tmp_path):
    cache_dir = tmp_path / "numba-cache"
    compiled = run_processes([("compile-simulate", s) for s in cp.STEPPERS], cache_dir, tmp_path)
    reference = {key: df for result in compiled for key, df in result.items()}
    (loaded,) = run_processes([("load-simulate",)], cache_dir, tmp_path)
    assert list(loaded) == [(s, d) for s in cp.STEPPERS[::-1] for d in (3, 2)]
    for key, df in loaded.items():
        pd.testing.assert_frame_equal(df, reference[key], check_exact=True)
        assert df.attrs["method"] == key[0] and df.attrs["status"] == "ok"
        assert df["omega2"].isna().all() == (key[1] == 2)


@pytest.mark.slow
def test_local_resumed_and_dask_studies_on_a_cache_filled_by_other_processes_agree(
        filled_cache, tmp_path):
    # A 3-D study with both RODAS4 and DOP853 chunks: run here, interrupted and resumed by a
    # second process, and on a two-worker cluster, every process loading the kernels that the
    # six others compiled.
    pytest.importorskip("distributed")
    cache_dir, reference = filled_cache
    local, resumed, dask = (tmp_path / name for name in ("local", "resumed", "dask"))
    frames = run_processes([("study", local), ("interrupted-study", resumed, 5)], cache_dir,
                           tmp_path)
    assert frames[1] is None and len(list(resumed.glob("part-*.parquet"))) == 5
    frames[1:] = run_processes([("study", resumed), ("dask-study", dask)], cache_dir, tmp_path)
    df = frames[0]
    for out in (resumed, dask):
        assert_same_parts(out, local)
    # And the rows are those the compiling processes computed.
    expected = expected_chunk(reference, "auto", 3)
    keys = ["G", "aspect_b", "theta0_deg"]
    got = df.sort_values(keys).reset_index(drop=True)
    want = expected.sort_values(keys).reset_index(drop=True)
    assert len(got) == len(want) == len(cp.batch_rows(3))
    summary = [c for c in want.columns if c not in ("case_id", "flow")]
    pd.testing.assert_frame_equal(got[summary].astype(want[summary].dtypes), want[summary],
                                  check_exact=True)
    assert set(got["stepper"]) == {"rodas4", "dop853"}


def assert_same_parts(out, ref):
    names = sorted(p.name for p in ref.glob("part-*.parquet"))
    assert names == sorted(p.name for p in out.glob("part-*.parquet")) and names
    for name in names:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


def test_closures_compiled_by_different_processes_keep_their_own_code(tmp_path):
    # The mechanism alone, on a two-line kernel: two closures of one factory, each compiled
    # first in its own process, then both loaded from the cache by a third process and
    # called through function pointers (as the batch engine's prange loop calls its cases).
    (tmp_path / "closure_factory.py").write_text(textwrap.dedent("""
        import functools
        from numba import types
        from softparticles._jit import jit

        SIGNATURE = types.float64(types.float64)

        @functools.cache
        def scaled(factor):
            @jit
            def kernel(x):
                return factor * x
            return kernel

        @functools.cache
        def caller():
            @jit(signature=types.float64(types.FunctionType(SIGNATURE), types.float64))
            def call(f, x):
                return f(x)
            return call

        def through_pointer(factor, x):
            kernel = scaled(factor)
            kernel.compile(SIGNATURE.args)
            return caller()(kernel, x)
    """))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}

    def run(code):
        proc = subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300,
                              capture_output=True, text=True)
        return proc.stdout.split()

    assert run("from closure_factory import through_pointer as f; print(f(2.0, 1.0))") == ["2.0"]
    assert run("from closure_factory import through_pointer as f; print(f(3.0, 1.0))") == ["3.0"]
    # Both from the cache (one hit each), and each its own code, whatever the order.
    both = run("import numba; from closure_factory import through_pointer as f, scaled; "
               "print(f(3.0, 1.0), f(2.0, 1.0), f(3.0, 1.0), f(2.0, 1.0)); "
               "print(*(scaled(k).stats.cache_hits[(numba.float64,)] for k in (2.0, 3.0)))")
    assert both == ["3.0", "2.0", "3.0", "2.0", "1", "1"]


def test_a_closure_is_named_after_its_constants_and_refuses_unnamed_ones():
    from softparticles._jit import jit

    def make(dim, label):
        @jit
        def kernel(x):
            return dim * x if label == "twice" else x
        return kernel

    assert make(2, "twice").py_func.__qualname__.endswith("kernel[dim=2,label='twice']")
    assert make(3, "twice")(1.5) == 4.5

    table = np.arange(3.0)

    def with_array():
        @jit
        def kernel(i):
            return table[i]
        return kernel

    with pytest.raises(TypeError, match="table = ndarray"):
        with_array()
