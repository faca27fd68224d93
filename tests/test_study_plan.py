"""``run --dry-run`` (issue 20): cases, chunks, time and disk estimates, nothing written."""

import pytest

from softparticles.backends.local import run_local
from softparticles.study import dry_run, plan, read_spec, sink
from study_fakes import TINY_STUDY, InterruptOnCall, fake_evaluate


class Ticking:
    """A clock that advances by ``step`` seconds at every reading."""

    def __init__(self, step):
        self.step, self.now = step, 0.0

    def __call__(self):
        self.now += self.step
        return self.now


def snapshot(path):
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())} if path.exists() else None


def test_a_dry_run_counts_estimates_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(plan, "clock", Ticking(0.5))  # the timed call takes 0.5 s
    out = tmp_path / "out"
    result = dry_run(TINY_STUDY, out, threads=1, evaluate=fake_evaluate)
    assert not out.exists()
    assert (result.mode, result.n_cases, result.n_chunks, result.chunk_size) == ("new", 48, 5, 10)
    assert (result.cases_to_run, result.chunks_to_run) == (48, 5)
    calibration = result.calibration
    assert calibration.cases == 4 and calibration.threads == 1  # 4 cases per thread
    assert calibration.seconds_per_case == pytest.approx(0.5 / 4)
    assert result.estimated_seconds == pytest.approx(48 * 0.5 / 4)
    spec, text = read_spec(TINY_STUDY)
    run_local(spec, out, spec_text=text, evaluate=fake_evaluate, progress=False)
    actual = sum(p.stat().st_size for p in out.glob("part-*.parquet"))
    assert result.estimated_bytes == pytest.approx(actual, rel=0.25)
    text = "\n".join(f"{name}: {value}" for name, value in result.summary())
    assert "48 in 5 chunks of 10" in text and "about 6 s on 1 thread(s)" in text
    assert "written: nothing (dry run)" in text


def test_a_dry_run_of_a_started_study_counts_what_is_left(tmp_path):
    spec, text = read_spec(TINY_STUDY)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_local(spec, out, spec_text=text, evaluate=InterruptOnCall(2), progress=False)
    before = snapshot(out)
    result = dry_run(spec, out, estimate=False)
    assert result.mode == "resume" and result.calibration is None
    assert (result.cases_to_run, result.chunks_to_run) == (48 - 10 - 8, 3)  # chunks 0, 4 done
    assert snapshot(out) == before
    assert dry_run(spec, out, overwrite=True, estimate=False).cases_to_run == 48


def test_a_dry_run_refuses_what_a_run_refuses(tmp_path):
    spec, text = read_spec(TINY_STUDY)
    out = run_local(spec, tmp_path / "out", spec_text=text, evaluate=fake_evaluate,
                    progress=False)
    other = {**TINY_STUDY, "parameters": {**TINY_STUDY["parameters"], "G": 0.5}}
    with pytest.raises(ValueError, match="holds a different study"):
        dry_run(other, out, estimate=False)
    with pytest.raises(ValueError, match=r"^threads: must be an integer"):
        dry_run(TINY_STUDY, tmp_path / "new", threads=0)
    with pytest.raises(ValueError, match=r"^parameters\.G: must be > 0"):
        dry_run({**TINY_STUDY, "parameters": {"G": -1.0}}, tmp_path / "new")


def test_a_dry_run_of_a_huge_study_is_instant_without_the_estimate(tmp_path):
    import time

    raw = {"study": {"name": "big", "dim": 2},
           "parameters": {"G": {"log": [0.01, 10.0], "n": 10**7},
                          "aspect_b": {"linear": [0.1, 1.0], "n": 10**7}}}
    start = time.perf_counter()
    result = dry_run(raw, tmp_path / "out", estimate=False)
    assert time.perf_counter() - start < 2.0
    assert result.n_cases == 10**14 and result.chunks_to_run == result.n_chunks
    assert not (tmp_path / "out").exists()


def test_a_dry_run_of_a_refinement_gives_its_coarse_grid_and_its_bound(tmp_path, monkeypatch):
    monkeypatch.setattr(plan, "clock", Ticking(0.1))
    raw = {"study": {"name": "r", "dim": 2},
           "parameters": {"G": {"log": [0.01, 10.0], "n": 5},
                          "aspect_b": {"linear": [0.1, 1.0], "n": 3}, "theta0_deg": [0.0, 45.0]},
           "sampling": {"method": "refine", "axes": ["G", "aspect_b"], "max_depth": 2}}
    result = dry_run(raw, tmp_path / "out", threads=1, evaluate=fake_evaluate)
    assert result.n_cases == 5 * 3 * 2 and result.cases_to_run == 30
    assert result.max_cases == (4 * 4 + 1) * (2 * 4 + 1) * 2
    assert result.estimated_bytes > 0 and not (tmp_path / "out").exists()
    assert "at most 306 cases over all levels" in dict(result.summary())["refinement"]
    assert sink.level_part_files(tmp_path) == {}
