"""Studies of any size (issue 19): constant work per chunk, implicit remaining chunks, limits.

A chunk's cases come from their indices alone and the chunks left to run are ranges, so a
study of 10^14 or 10^15 cases starts, writes chunks and resumes like a small one; a study too
large to index is refused when the spec is read. All with the fake evaluate.
"""

import re
import tracemalloc

import numpy as np
import pytest

from softparticles.backends.local import run_local
from softparticles.cli import main
from softparticles.study import read_spec, sampling, sink
from softparticles.study.spec import validate
from study_fakes import InterruptOnCall

TWO_D = {"study": {"name": "big", "dim": 2}}
HUGE_GRID = {**TWO_D, "parameters": {"G": {"log": [0.01, 10.0], "n": 10**7},
                                     "aspect_b": {"linear": [0.1, 1.0], "n": 10**7}}}
HUGE_RANDOM = {**TWO_D, "parameters": {"G": {"log": [0.01, 10.0]},
                                       "aspect_b": {"linear": [0.1, 1.0]}},
               "sampling": {"method": "random", "n": 10**15}}


def peak_bytes(function, *args):
    tracemalloc.start()
    try:
        function(*args)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_chunk_of_a_long_axis_costs_what_a_chunk_of_a_short_one_does():
    spec = validate({**TWO_D, "parameters": {"G": {"log": [0.01, 10.0], "n": 2 * 10**8}}})
    lay = sampling.layout(spec)
    peak = peak_bytes(sampling.chunk_cases, spec, lay.n_chunks - 1)
    assert peak < 5e6  # bytes; building the axis took 1.6 GB
    last = sampling.chunk_cases(spec, lay.n_chunks - 1)
    assert last.G.iloc[-1] == 10.0 and last.case_id.iloc[-1] == 2 * 10**8 - 1


@pytest.mark.parametrize("kind", ["linear", "log"])
def test_axis_values_at_indices_are_numpy_s_values(kind):
    """Long axes are evaluated at the indices only, with numpy's arithmetic: same bits."""
    n = 2 * sampling.WHOLE_AXIS_MAX + 7
    low, high = (0.003, 47.0) if kind == "log" else (-0.3, 1.9)
    whole = np.geomspace(low, high, n) if kind == "log" else np.linspace(low, high, n)
    index = np.unique(np.r_[0, 1, n - 2, n - 1,
                            np.random.default_rng(0).integers(0, n, 20_000)])
    values = sampling.axis_values_at({kind: [low, high], "n": n}, index)
    np.testing.assert_array_equal(values, whole[index])


def test_a_lam_axis_of_any_length_is_indexed_too():
    spec = validate({**TWO_D, "parameters": {"G": 0.3, "flow": ["shear", "mixed"],
                                             "lam": {"linear": [-1.0, 1.0], "n": 10**8}}})
    assert sampling.n_cases(spec) == 10**8 + 1
    peak = peak_bytes(sampling.cases, spec, 10**8 - 5, 10**8 + 1)
    assert peak < 5e6
    cases = sampling.cases(spec, 0, 3)
    assert list(cases.flow) == ["shear", "mixed", "mixed"]
    assert cases.lam.iloc[1] == -1.0 and cases.L0_21.iloc[2] == cases.lam.iloc[2]


def test_sobol_points_far_into_the_sequence_are_scipy_s(monkeypatch):
    raw = {**TWO_D, "parameters": {"G": {"log": [0.01, 10.0]}, "aspect_b": [0.5, 1.0]},
           "sampling": {"method": "sobol", "n": 2**24, "seed": 4}}
    spec = validate(raw)
    start = 2**22 + 12_345
    direct = sampling.cases(spec, start, start + 100)
    # scipy's own path: fast_forward through every earlier point.
    monkeypatch.setattr(sampling, "_sobol_engine", _without_direction_numbers)
    stepped = sampling.cases(spec, start, start + 100)
    np.testing.assert_array_equal(direct.G.to_numpy(), stepped.G.to_numpy())
    np.testing.assert_array_equal(direct.aspect_b.to_numpy(), stepped.aspect_b.to_numpy())


def test_a_chunk_at_the_end_of_a_sobol_sequence_is_built_without_stepping_to_it():
    import time

    spec = validate({**TWO_D, "parameters": {"G": {"log": [0.01, 10.0]}},
                     "sampling": {"method": "sobol", "n": 2**30}})
    start = time.perf_counter()
    sampling.chunk_cases(spec, sampling.layout(spec).n_chunks - 1)
    assert time.perf_counter() - start < 1.0  # stepping through 2**30 points takes ~3 s


def _without_direction_numbers(d, seed):
    from scipy.stats import qmc

    class Opaque:
        """A Sobol' engine exposing only its public interface."""

        def __init__(self):
            self.engine = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(seed))
            self.bits = self.engine.bits

        def fast_forward(self, n):
            self.engine.fast_forward(n)

        def random(self, n):
            return self.engine.random(n)

    return Opaque()


@pytest.mark.parametrize("raw", [HUGE_GRID, HUGE_RANDOM], ids=["grid 1e14", "random 1e15"])
def test_a_huge_study_starts_writes_chunks_and_resumes(tmp_path, raw, capsys):
    spec, text = read_spec(raw)
    lay = sampling.layout(spec)
    out = tmp_path / "out"
    # Two calls calibrate the time estimate of a large study, then two chunks are written.
    with pytest.raises(KeyboardInterrupt):
        run_local(spec, out, spec_text=text, evaluate=InterruptOnCall(4), progress=False)
    assert f"{lay.n_cases:,} cases in {lay.n_chunks:,} chunks" in capsys.readouterr().err
    done = sink.part_files(out)
    assert len(done) == 2
    remaining = sink.remaining_chunks(out, spec)
    assert len(remaining) == lay.n_chunks - 2 and len(remaining.ranges) <= 3
    assert remaining.n_cases(lay) == lay.n_cases - 2 * lay.chunk_size
    assert all(chunk not in remaining for chunk in done)
    with pytest.raises(KeyboardInterrupt):  # resumes: two more chunks
        run_local(spec, out, spec_text=text, evaluate=InterruptOnCall(3), progress=False)
    assert len(sink.part_files(out)) == 3


def test_the_calibration_sample_of_a_huge_grid_lies_in_it():
    spec = validate({**TWO_D, "parameters": {"G": {"log": [0.01, 10.0], "n": 2**31 - 1},
                                             "aspect_b": {"linear": [0.1, 1.0], "n": 2**30}}})
    sample = sampling.spread_cases(spec, 8)
    assert sample.case_id.iloc[0] == 0 and sample.case_id.iloc[-1] == sampling.n_cases(spec) - 1
    assert sample.G.iloc[-1] == 10.0 and sample.aspect_b.iloc[-1] == 1.0


@pytest.mark.parametrize(("raw", "message"), [
    ({**TWO_D, "parameters": {"G": {"log": [0.01, 10.0], "n": 2**31},
                              "aspect_b": {"linear": [0.1, 1.0], "n": 2**31}}},
     "parameters: the grid has 4.61e+18 cases (G 2,147,483,648 x aspect_b 2,147,483,648), "
     "more than 2**62 - 1"),
    ({**TWO_D, "parameters": {"G": {"log": [0.01, 10.0], "n": 2**21}, "flow": "mixed",
                              "lam": {"linear": [-1.0, 1.0], "n": 2**21},
                              "theta0_deg": {"linear": [0.0, 90.0], "n": 2**21}}},
     "parameters: the grid has 9.22e+18 cases"),
    ({**HUGE_RANDOM, "sampling": {"method": "random", "n": 2**62}},
     "sampling.n: at most 2**62 - 1 cases"),
    ({**TWO_D, "parameters": {"G": {"log": [0.01, 10.0], "n": 65},
                              "aspect_b": {"linear": [0.1, 1.0], "n": 65},
                              "theta0_deg": {"linear": [0.0, 90.0], "n": 1000}},
      "sampling": {"method": "refine", "axes": ["G", "aspect_b"], "max_depth": 1}},
     "sampling.axes: the coarse grid has 4,225,000 nodes"),
], ids=["grid", "grid with a flow axis", "random", "refine coarse grid"])
def test_a_study_too_large_is_refused_when_the_spec_is_read(raw, message):
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        validate(raw)


def test_the_cli_refuses_a_study_too_large_with_exit_code_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    study = tmp_path / "huge.toml"
    study.write_text('[study]\nname = "huge"\ndim = 2\n\n[parameters]\n'
                     'G = { log = [0.01, 10.0], n = 2147483648 }\n'
                     'aspect_b = { linear = [0.1, 1.0], n = 2147483648 }\n')
    with pytest.raises(SystemExit) as exited:
        main(["run", str(study), "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert exited.value.code == 2
    assert f"{study}: parameters: the grid has 4.61e+18 cases" in err
    assert "--parameters" not in err
    assert not (tmp_path / "out").exists()


def test_remaining_chunks_are_ranges_with_counts():
    lay = sampling.Layout(n_cases=95, chunk_size=10, n_chunks=10)
    left = sink.ChunkSet.missing(10, [0, 1, 4, 7])
    assert left.ranges == ((2, 4), (5, 7), (8, 10)) and list(left) == [2, 3, 5, 6, 8, 9]
    assert len(left) == 6 and 5 in left and 4 not in left and 10 not in left
    assert left.n_cases(lay) == 55  # the last chunk holds 5 cases
    assert not sink.ChunkSet.missing(3, [0, 1, 2])
