"""Feedback while a study runs (issue 20): what compiles, progress lines and bars, run order."""

import io
import logging
import time

import numpy as np
import pandas as pd
import pytest

from softparticles import compilation
from softparticles.backends import local
from softparticles.backends.local import run_local
from softparticles.study import load, progress, read_spec, sampling, sink
from softparticles.study.progress import Progress
from study_fakes import TINY_STUDY, fake_evaluate


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_plain_lines_every_ten_seconds_with_rate_from_the_first_chunk_on():
    clock, log = Clock(), io.StringIO()
    report = Progress(1000, 0, "demo", stream=log, clock=clock)
    assert report.mode == "lines"
    clock.now = 30.0  # the first chunk, compiling included
    report.update(100)
    for _ in range(5):  # then a chunk every 2 s
        clock.now += 2.0
        report.update(100)
    lines = log.getvalue().splitlines()
    assert lines == ["demo: 100 of 1,000 cases (10 %)",
                     "demo: 600 of 1,000 cases (60 %), 50 cases/s, about 8 s left"]
    clock.now += 2.0
    report.update(100)  # 2 s after the last line: no line
    assert len(log.getvalue().splitlines()) == 2
    report.close()
    assert log.getvalue().splitlines()[-1] == ("demo: 700 of 1,000 cases (70 %), 50 cases/s, "
                                               "about 6 s left")


def test_the_bar_starts_its_rate_after_the_first_chunk():
    terminal = Terminal()
    report = Progress(1000, 200, "demo", stream=terminal)
    assert report.mode == "bar"
    time.sleep(0.3)  # the first chunk compiles
    report.update(100)
    state = report._bar.format_dict
    assert state["n"] == 300 and state["initial"] == 300 and state["elapsed"] < 0.2
    report.update(100)
    assert report._bar.format_dict["n"] == 400
    report.close()
    assert "400/1000" in terminal.getvalue()


def test_a_notebook_gets_the_notebook_bar_and_no_progress_gets_nothing(monkeypatch):
    import types

    monkeypatch.setitem(__import__("sys").modules, "ipykernel", types.ModuleType("ipykernel"))
    report = Progress(10, 0, "demo", stream=io.StringIO())
    assert report.mode == "notebook"
    report.close()
    silent = Progress(10, 0, "demo", enabled=False, stream=Terminal())
    silent.note("compiling")
    silent.update(10)
    silent.close()
    assert silent.mode == "off" and silent.stream.getvalue() == ""


def test_a_run_logged_to_a_file_prints_plain_lines(tmp_path, capsys):
    spec, text = read_spec(TINY_STUDY)
    run_local(spec, tmp_path / "out", spec_text=text, evaluate=fake_evaluate, progress=True)
    err = capsys.readouterr().err
    assert "\r" not in err
    assert err.splitlines()[0] == "tiny: 10 of 48 cases (21 %)"
    assert err.splitlines()[-1].startswith("tiny: 48 of 48 cases (100 %)")


def test_the_first_chunk_says_what_compiles(tmp_path, capsys, monkeypatch):
    raw = {**TINY_STUDY, "parameters": {**TINY_STUDY["parameters"],
                                        "G": {"log": [0.001, 10.0], "n": 3}}}
    spec, text = read_spec(raw)
    monkeypatch.setattr(local.evaluation, "runs_kernels", lambda evaluate: True)
    monkeypatch.setattr(compilation, "batch_kernel_state", lambda dim, stepper: "compile")
    run_local(spec, tmp_path / "out", spec_text=text, evaluate=fake_evaluate, progress=True)
    first = capsys.readouterr().err.splitlines()[0]
    # chunk 0 holds G = 0.001 (rodas4, below stiff_below_G = 0.01) and 0.1 (dop853)
    assert first == ("tiny: compiling the 2-D study kernel (dop853, rodas4; first run only, "
                     "about 20 s each)")


def test_nothing_is_said_when_the_kernels_are_compiled_or_cached(monkeypatch):
    spec, _ = read_spec(TINY_STUDY)
    cases = sampling.chunk_cases(spec, 0)
    for state in ("memory", "cache", "unknown"):
        monkeypatch.setattr(compilation, "batch_kernel_state", lambda dim, stepper, s=state: s)
        assert progress.compile_notice(spec, cases) is None


def test_the_notice_asks_about_the_kernel_of_the_studys_protocol(monkeypatch):
    # An oscillatory study runs another model variant than a steady one: a cached steady
    # kernel must not hide the oscillatory kernel's compilation.
    from softparticles.codes import PROTOCOL_LABELS, model_code

    raw = {**TINY_STUDY, "parameters": {**TINY_STUDY["parameters"], "protocol": "oscillatory",
                                        "omega": 2.0}}
    spec, _ = read_spec(raw)
    cases = sampling.chunk_cases(spec, 0)
    oscillatory = model_code(spec["study"]["dim"],
                             protocol=PROTOCOL_LABELS.index("oscillatory"))
    asked = []

    def state(model, stepper):
        asked.append(model)
        return "compile" if model == oscillatory else "cache"

    monkeypatch.setattr(compilation, "batch_kernel_state", state)
    assert "compiling the 2-D study kernel" in progress.compile_notice(spec, cases)
    assert set(asked) == {oscillatory}


def test_announce_says_it_once_and_only_to_someone_watching(monkeypatch, capsys, caplog):
    monkeypatch.setattr(compilation, "_announced", set())
    monkeypatch.setattr(compilation, "interactive", lambda: False)
    with caplog.at_level(logging.INFO, logger="softparticles"):
        assert compilation.announce("k", "compiling the thing")
    assert capsys.readouterr().err == ""  # a test run, a batch job: the log only
    assert caplog.records[-1].getMessage() == "compiling the thing"
    monkeypatch.setattr(compilation, "interactive", lambda: True)
    assert compilation.announce("other", "compiling the other")
    assert not compilation.announce("other", "compiling the other")
    assert capsys.readouterr().err == "softparticles: compiling the other\n"


def test_the_first_simulate_of_a_kernel_announces_its_compilation(monkeypatch):
    import softparticles.api as api
    from softparticles.kernels.drivers import trajectory

    said = []
    monkeypatch.setattr(api, "trajectory_kernel_state", lambda model, stepper: "compile")
    monkeypatch.setattr(api, "announce", lambda key, message: said.append((key, message)))
    monkeypatch.setattr(trajectory, "integrate_trajectory", lambda *args: 0)  # no kernel
    api.simulate(0.4, dim=2, t_end=1.0, n_out=2)
    assert said == [(("trajectory", 2, 2), "compiling the 2-D trajectory kernel (dop853; "
                                            "first run only, about 20 s)")]


def test_the_kernel_state_is_read_without_compiling(monkeypatch):
    assert compilation.batch_kernel_state(2, 2) in compilation.STATES
    assert compilation.trajectory_kernel_state(2, 2) in compilation.STATES


# --- run order ----------------------------------------------------------------------------

def test_the_run_order_is_bit_reversed():
    assert list(sink.run_order(range(8), 8)) == [0, 4, 2, 6, 1, 5, 3, 7]
    assert list(sink.run_order(range(5), 5)) == [0, 4, 2, 1, 3]
    assert list(sink.run_order(sink.ChunkSet([(2, 5)]), 5)) == [4, 2, 3]
    assert list(sink.run_order(range(1), 1)) == [0]


def test_few_chunks_left_keep_their_place_in_the_order():
    full = list(sink.run_order(range(1000), 1000))
    left = sink.ChunkSet.missing(1000, set(range(1000)) - {3, 500, 77, 999, 256})
    assert list(sink.run_order(left, 1000)) == [c for c in full if c in left]


def test_every_prefix_of_the_run_order_spans_the_study():
    order = list(sink.run_order(range(1000), 1000))
    for k in (8, 32, 128):
        gaps = np.diff([*sorted(order[:k]), 1000])
        assert gaps.max() <= 2 * 1000 / k


def test_the_time_left_is_not_skewed_by_one_end_of_an_axis():
    """Small G costs 100 times more: the run order's first quarter predicts the whole.

    Measured on the first quarter of the chunks in run order, the cost per chunk predicts
    the total within 10 %; in index order it is off by a factor of several.
    """
    n = 256
    cost = 1.0 + 99.0 * (np.arange(n) < n // 8)  # G slowest in case order: the first chunks
    truth = cost.sum()
    for order, tolerance in ((list(sink.run_order(range(n), n)), 0.1), (list(range(n)), None)):
        first = order[:n // 4]
        estimate = cost[first].sum() / len(first) * n
        error = abs(estimate - truth) / truth
        if tolerance:
            assert error < tolerance
        else:
            assert error > 1.0


def test_part_files_do_not_depend_on_the_order_chunks_run_in(tmp_path):
    spec, text = read_spec(TINY_STUDY)
    in_order = tmp_path / "in_order"
    sink.prepare(in_order, spec, text)
    for chunk in range(sampling.layout(spec).n_chunks):
        cases = sampling.chunk_cases(spec, chunk)
        sink.write_chunk(in_order, spec, chunk, fake_evaluate(cases, 2, spec["integration"],
                                                               spec["classification"]))
    reordered = run_local(spec, tmp_path / "run", spec_text=text, evaluate=fake_evaluate,
                          progress=False)
    for name in (p.name for p in in_order.glob("part-*.parquet")):
        assert (in_order / name).read_bytes() == (reordered / name).read_bytes()
    pd.testing.assert_frame_equal(load(in_order), load(reordered))


@pytest.mark.parametrize("interrupt_on", [1, 2, 3])
def test_an_interrupted_study_already_spans_the_first_axis(tmp_path, interrupt_on):
    from study_fakes import InterruptOnCall

    raw = {**TINY_STUDY, "output": {"chunk_size": 4}}  # 12 chunks, G slowest
    spec, text = read_spec(raw)
    with pytest.raises(KeyboardInterrupt):
        run_local(spec, tmp_path / "out", spec_text=text,
                  evaluate=InterruptOnCall(interrupt_on + 1), progress=False)
    g = load(tmp_path / "out").G
    assert g.min() == 0.01 and g.max() >= 1.0  # both ends of G, not a strip of small G
