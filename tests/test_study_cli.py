"""``softparticles run / info / plot`` with the fake evaluate: outputs and exit codes."""

import pandas as pd
import pytest

from softparticles.cli import main
from softparticles.study import evaluate as evaluation
from study_fakes import InterruptOnCall, fake_evaluate

STUDY = """
[study]
name = "cli_demo"
dim = 2
output = "results"

[parameters]
G = { log = [0.01, 10.0], n = 6 }
aspect_b = { linear = [0.2, 1.0], n = 4 }
theta0_deg = [0.0, 45.0]

[output]
chunk_size = 16
"""


def no_kernel(*args, **kwargs):
    raise AssertionError("bad input must be refused before any case is evaluated")


@pytest.fixture
def study(tmp_path, monkeypatch):
    """A study file in a fresh working directory, with the fake evaluate injected."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(evaluation, "evaluate_chunk", fake_evaluate)
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    return path


def exit_code(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    return info.value.code, capsys.readouterr().err


def test_run_info_plot(study, tmp_path, capsys):
    assert main(["run", str(study), "--no-progress"]) == 0
    out = tmp_path / "results"
    assert "48 cases in" in capsys.readouterr().out
    assert len(pd.read_parquet(out)) == 48
    assert main(["run", str(study), "--no-progress"]) == 0  # nothing left: resumes, no work

    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "48 of 48 cases, 3 of 3 chunks of 16: complete" in text
    assert "regimes" in text and "status          ok 48" in text and "cli_demo (2-D)" in text

    png = tmp_path / "phase.png"
    assert main(["plot", str(out), "--x", "G", "--y", "aspect_b", "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(out), "--x", "G", "--y", "aspect_b", "--color", "mu_int_mean",
                 "--where", "theta0_deg == 45", "--no-logx", "-o", str(png)]) == 0
    assert main(["plot", str(out), "--x", "G", "--y", "aspect_b", "-o",
                 str(out / "inside.png")]) == 0
    assert "inside the dataset directory" in capsys.readouterr().err


def test_run_with_out_and_threads(study, tmp_path, capsys):
    assert main(["run", str(study), "--out", str(tmp_path / "elsewhere"), "--threads", "1",
                 "--no-progress"]) == 0
    assert len(pd.read_parquet(tmp_path / "elsewhere")) == 48


def test_ctrl_c_exits_130_and_the_rerun_resumes(study, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(evaluation, "evaluate_chunk", InterruptOnCall(1))
    assert main(["run", str(study), "--no-progress"]) == 130
    assert "Run the same command again to resume" in capsys.readouterr().err
    calls = InterruptOnCall(-1)
    monkeypatch.setattr(evaluation, "evaluate_chunk", calls)
    assert main(["run", str(study), "--no-progress"]) == 0
    assert calls.calls == 2 and len(pd.read_parquet(tmp_path / "results")) == 48


@pytest.mark.parametrize(("edit", "message"), [
    (("G = { log", "G = { lag"), "parameters.G.lag: unknown key"),
    (("G = {", "Gee = 1.0\nG = {"), "parameters.Gee: unknown key"),
    (("n = 6", "n = 0"), "parameters.G.n: expected an integer >= 2"),
    (("[output]", "[outputs]"), "outputs: unknown section"),
    (("dim = 2", "dim = 4"), "study.dim: must be 2 or 3"),
    (("dim = 2", "dim = = 2"), "invalid TOML"),
])
def test_bad_study_files_exit_2_naming_the_field(study, capsys, monkeypatch, edit, message):
    monkeypatch.setattr(evaluation, "evaluate_chunk", no_kernel)
    study.write_text(STUDY.replace(*edit))
    code, err = exit_code(["run", str(study)], capsys)
    assert code == 2 and message in err and str(study) in err


def test_bad_run_arguments_exit_2(study, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(evaluation, "evaluate_chunk", no_kernel)
    code, err = exit_code(["run", "missing.toml"], capsys)
    assert code == 2 and "no such file" in err
    code, err = exit_code(["run", str(study), "--threads", "0"], capsys)
    assert code == 2 and "--threads: must be an integer from 1" in err
    code, err = exit_code(["run", str(study), "--threads", "two"], capsys)
    assert code == 2 and "--threads" in err
    study.write_text(STUDY.replace('output = "results"\n', ""))
    code, err = exit_code(["run", str(study)], capsys)
    assert code == 2 and "study.output: no output directory" in err and "--out" in err


def test_different_study_in_the_same_directory_needs_overwrite(study, tmp_path, capsys):
    assert main(["run", str(study), "--no-progress"]) == 0
    study.write_text(STUDY.replace("n = 6", "n = 7"))
    code, err = exit_code(["run", str(study), "--no-progress"], capsys)
    assert code == 2 and "holds a different study" in err and "--overwrite" in err
    assert main(["run", str(study), "--no-progress", "--overwrite"]) == 0
    assert len(pd.read_parquet(tmp_path / "results")) == 56


def test_bad_info_and_plot_arguments_exit_2(study, tmp_path, capsys):
    assert main(["run", str(study), "--no-progress"]) == 0
    out = str(tmp_path / "results")
    png = str(tmp_path / "p.png")
    code, err = exit_code(["info", str(tmp_path)], capsys)
    assert code == 2 and "not a softparticles study directory" in err
    cases = [
        (["--x", "Gx", "--y", "aspect_b", "-o", png], "--x: unknown column 'Gx'"),
        (["--x", "G", "--y", "regime", "-o", png], "--y: column 'regime' is not numeric"),
        (["--x", "G", "--y", "aspect_b", "--color", "nope", "-o", png], "--color: unknown"),
        (["--x", "G", "--y", "aspect_b", "--where", "theta0_deg ==", "-o", png], "--where:"),
        (["--x", "G", "--y", "aspect_b", "--where", "G > 100", "-o", png], "no case matches"),
        (["--x", "G", "--y", "aspect_b", "-o", str(tmp_path / "p.xyz")], "--output:"),
        (["--x", "G", "--y", "theta0_deg", "--facet", "G", "-o", png], "--facet: must differ"),
    ]
    for args, message in cases:
        code, err = exit_code(["plot", out, *args], capsys)
        assert code == 2 and message in err, (args, err)


def test_plot_with_leftover_parameters_asks_for_a_slice(study, tmp_path, capsys):
    study.write_text(STUDY.replace("theta0_deg = [0.0, 45.0]",
                                   "theta0_deg = [0.0, 45.0]\nflow = ['shear', "
                                   "'planar_extension']"))
    assert main(["run", str(study), "--no-progress"]) == 0
    code, err = exit_code(["plot", str(tmp_path / "results"), "--x", "G", "--y", "aspect_b",
                           "-o", str(tmp_path / "p.png")], capsys)
    assert code == 2 and "other parameters vary: theta0_deg (2 values), flow (2 values)" in err
    assert main(["plot", str(tmp_path / "results"), "--x", "G", "--y", "aspect_b",
                 "--where", "flow == 'shear'", "-o", str(tmp_path / "p.png")]) == 0
    assert main(["plot", str(tmp_path / "results"), "--x", "G", "--y", "aspect_b",
                 "--facet", "flow", "--where", "theta0_deg == 0", "-o",
                 str(tmp_path / "p.png")]) == 0


def test_info_into_a_closed_pipe_ends_quietly(study, tmp_path):
    import subprocess
    import sys

    assert main(["run", str(study), "--no-progress"]) == 0
    # `true` exits at once, so the pipe is closed before info writes: EPIPE on every run.
    command = f"{sys.executable} -m softparticles.cli info {tmp_path / 'results'} | true"
    result = subprocess.run(command, shell=True, capture_output=True, text=True, check=False)
    assert "Traceback" not in result.stderr and "BrokenPipe" not in result.stderr, result.stderr
