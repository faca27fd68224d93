"""The ``softparticles`` command: version, help, usage on errors, options, Ctrl-C, run/verify.

Study runs use the fake evaluate of ``study_fakes`` (no numba), except where a test says so.
"""

import argparse
import inspect
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import softparticles
from softparticles import settings
from softparticles.cli import SIMULATE_METHODS, build_parser, main
from softparticles.study import evaluate as evaluation
from study_fakes import fake_evaluate

SRC = Path(softparticles.__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent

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

PLOT_SECTION = """
[plot]
x = "G"
y = "aspect_b"
where = "theta0_deg == 0"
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
    out, err = capsys.readouterr()
    return info.value.code, out + err


def subparsers():
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, action.choices


def run_python(code, *args, env_extra=None, timeout=120):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), str(TESTS)]),
           **(env_extra or {})}
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          env=env, timeout=timeout, check=False)


# --- version, python -m, help, usage ---------------------------------------------------------

def test_version_prints_the_package_version(capsys):
    code, out = exit_code(["--version"], capsys)
    assert code == 0 and out.strip() == f"softparticles {softparticles.__version__}"


def test_python_dash_m_softparticles_is_the_command():
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    version = subprocess.run([sys.executable, "-m", "softparticles", "--version"],
                             capture_output=True, text=True, env=env, check=False)
    assert version.returncode == 0, version.stderr
    assert version.stdout.strip() == f"softparticles {softparticles.__version__}"
    bad = subprocess.run([sys.executable, "-m", "softparticles", "info", "no/such/dir"],
                         capture_output=True, text=True, env=env, check=False)
    assert bad.returncode == 2 and "usage: softparticles info" in bad.stderr


def test_every_subcommand_help_has_a_description_defaults_and_an_example():
    _, commands = subparsers()
    assert set(commands) == {"simulate", "run", "info", "verify", "plot", "cache-clear"}
    for name, sub in commands.items():
        text = " ".join(sub.format_help().split())
        assert sub.description and " ".join(sub.description.split()) in text, name
        assert "example" in text and f"softparticles {name}" in text.split("example")[-1], name
        for action in sub._actions:
            if (action.option_strings and action.default not in (None, False)
                    and action.default is not argparse.SUPPRESS):
                # the default is stated, either appended or in the option's own words
                help_text = " ".join((action.help or "").split())
                assert (f"(default: {action.default})" in text
                        or "default" in help_text), (name, action.dest)


def test_simulate_help_explains_every_option():
    _, commands = subparsers()
    for action in commands["simulate"]._actions:
        assert action.help, action.dest
    text = " ".join(commands["simulate"].format_help().split())
    assert "final time, in units of 1/rate (default: 50.0)" in text
    assert "relative tolerance" in text and "absolute tolerance" in text
    assert "3: an ellipsoid; 2: an elliptic cylinder" in text


@pytest.mark.parametrize(("argv", "command"), [
    (["simulate", "--G", "0.2", "--out", "x.txt"], "simulate"),
    (["run", "missing.toml"], "run"),
    (["info", "no/such/dir"], "info"),
    (["plot", "no/such/dir", "--x", "G", "--y", "aspect_b", "-o", "p.png"], "plot"),
])
def test_an_error_prints_the_usage_of_its_subcommand(argv, command, capsys, tmp_path,
                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = exit_code(argv, capsys)
    assert code == 2 and f"usage: softparticles {command}" in err, err


# --- no abbreviations -----------------------------------------------------------------------

REQUIRED = {"simulate": ["--G", "1"], "run": ["s.toml"], "info": ["d"], "verify": ["d"],
            "plot": ["d"], "cache-clear": []}


def test_no_option_is_taken_from_an_abbreviation():
    parser, commands = subparsers()
    for name, sub in [("", parser), *commands.items()]:
        options = {o for a in sub._actions for o in a.option_strings if o.startswith("--")}
        for option in options:
            prefix = option[:-1]
            if prefix in options or len(prefix) < 3:
                continue
            argv = [prefix, "info", "d"] if sub is parser else [*REQUIRED[name], prefix]
            _, extras = sub.parse_known_args(argv)
            assert extras == [prefix], (name, option)


def test_over_is_refused_and_the_study_is_kept(study, tmp_path, capsys):
    assert main(["run", str(study), "--no-progress"]) == 0
    study.write_text(STUDY.replace("n = 6", "n = 7"))
    code, err = exit_code(["run", str(study), "--over", "--no-progress"], capsys)
    assert code == 2 and "unrecognized arguments: --over" in err
    assert len(pd.read_parquet(tmp_path / "results")) == 48  # the first study, untouched


# --- simulate -------------------------------------------------------------------------------

def test_simulate_defaults_are_the_apis():
    from softparticles.api import simulate

    _, commands = subparsers()
    defaults = {a.dest: a.default for a in commands["simulate"]._actions}
    for name, parameter in inspect.signature(simulate).parameters.items():
        if name in defaults and name not in ("G", "flow"):
            assert defaults[name] == parameter.default, name
    assert defaults["flow"] == inspect.signature(simulate).parameters["flow"].default
    assert set(SIMULATE_METHODS) == set(settings.METHODS)


def test_simulate_takes_the_apis_options(tmp_path, capsys):
    path = tmp_path / "traj.parquet"
    assert main(["simulate", "--G", "0.3", "--dim", "2", "--t-end", "2", "--n-out", "3",
                 "--method", "rodas4", "--h-max", "0.05", "--tau0", "0.1,0,0,-0.1",
                 "--out", str(path)]) == 0
    df = pd.read_parquet(path)
    meta = json.loads(pq.read_schema(path).metadata[b"softparticles"])
    assert meta["method"] == "rodas4"
    assert meta["n_steps"] >= 2 / 0.05  # no step longer than h_max
    assert df.tau_11.iloc[0] == pytest.approx(0.1) and df.tau_22.iloc[0] == pytest.approx(-0.1)

    code = main(["simulate", "--G", "0.3", "--dim", "2", "--t-end", "20", "--max-steps", "5",
                 "--out", str(path)])
    err = capsys.readouterr().err
    assert code == 1 and "status max_steps (integration stopped at t = " in err
    assert "IntegrationWarning" not in err  # said once, in the command's words


def test_simulate_takes_the_flow_protocols(tmp_path, capsys):
    path = tmp_path / "traj.csv"
    assert main(["simulate", "--G", "0.3", "--dim", "2", "--protocol", "oscillatory",
                 "--strain-amplitude", "0.5", "--t-end", "3", "--n-out", "4", "--out",
                 str(path)]) == 0
    df = pd.read_csv(path)
    t = df.t.to_numpy()
    np.testing.assert_allclose(df.rate, np.cos(2.0 * t), atol=1e-12)
    np.testing.assert_allclose(df.strain, np.sin(2.0 * t) / 2.0, atol=1e-12)
    assert main(["simulate", "--G", "0.3", "--dim", "2", "--protocol", "cessation", "--t-off",
                 "1", "--t-end", "3", "--n-out", "4", "--out", str(path)]) == 0
    assert list(pd.read_csv(path).rate) == [1.0, 0.0, 0.0, 0.0]
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--G", "0.3", "--omega", "2", "--out", str(path)])
    assert exit_info.value.code == 2
    assert "--omega: only the oscillatory protocol takes omega" in capsys.readouterr().err


def test_simulate_combines_the_protocols_with_the_materials(tmp_path):
    # A viscous Gent particle in oscillatory shear and in cessation. At t = 0 the stress-free
    # circle's intrinsic viscosity is the Newtonian inclusion's, 2 (kappa - 1) / (1 + kappa)
    # (docs/linear-viscoelasticity.md): 1 at kappa = 3, where the elastic particle has -2.
    path = tmp_path / "traj.csv"
    for protocol in (["oscillatory", "--omega", "2"], ["cessation", "--t-off", "1"]):
        assert main(["simulate", "--G", "0.3", "--dim", "2", "--protocol", *protocol,
                     "--viscosity-ratio", "3", "--material", "gent", "--Jm", "2", "--t-end",
                     "3", "--n-out", "4", "--out", str(path)]) == 0
        df = pd.read_csv(path)
        assert df.mu_int.iloc[0] == pytest.approx(1.0, rel=1e-12)
        assert np.isfinite(df.Xi_12).all()
    assert list(df.rate) == [1.0, 0.0, 0.0, 0.0]


def test_simulate_orientation_is_in_degrees(tmp_path):
    path = tmp_path / "traj.csv"
    assert main(["simulate", "--G", "0.3", "--dim", "2", "--axes", "2,1",
                 "--orientation", "30", "--t-end", "1", "--n-out", "2", "--out",
                 str(path)]) == 0
    assert pd.read_csv(path).theta.iloc[0] == pytest.approx(math.radians(30))


def test_simulate_refuses_an_unwritable_out_before_integrating(tmp_path, capsys,
                                                               monkeypatch):
    import softparticles.api

    monkeypatch.setattr(softparticles.api, "simulate", no_kernel)
    (tmp_path / "taken.csv").mkdir()
    for target, message in [(tmp_path / "no" / "such" / "dir" / "x.parquet",
                             f"--out: no such directory: {tmp_path / 'no' / 'such' / 'dir'}"),
                            (tmp_path / "taken.csv", "is a directory")]:
        code, err = exit_code(["simulate", "--G", "0.3", "--out", str(target)], capsys)
        assert code == 2 and message in err and "usage: softparticles simulate" in err, err


# --- run ------------------------------------------------------------------------------------

def test_run_goes_through_the_public_run_study(study, tmp_path, monkeypatch, capsys):
    real = softparticles.run_study
    calls = []

    def spy(*args, **kwargs):
        calls.append((args, kwargs))
        return real(*args, **kwargs)

    monkeypatch.setattr(softparticles, "run_study", spy)
    assert main(["run", str(study), "--threads", "1", "--no-progress"]) == 0
    assert len(calls) == 1
    args, kwargs = calls[0]
    assert Path(args[0]) == study
    assert kwargs["threads"] == 1 and kwargs["progress"] is False
    assert Path(kwargs["out"]).resolve() == (tmp_path / "results").resolve()
    assert "48 cases in" in capsys.readouterr().out


TWO_FLOWS = STUDY.replace("theta0_deg = [0.0, 45.0]",
                          "theta0_deg = [0.0, 45.0]\nflow = ['shear', 'planar_extension']")


@pytest.mark.parametrize(("text", "message"), [
    (STUDY + PLOT_SECTION.replace('y = "aspect_b"', 'y = "regime"'),
     "plot.y: column 'regime' is not numeric"),
    (STUDY + PLOT_SECTION.replace("theta0_deg == 0", "theta0_deg =="), "plot.where:"),
    (STUDY + PLOT_SECTION.replace("theta0_deg == 0", "thta0_deg == 0"),
     "did you mean 'theta0_deg'?"),
    (STUDY + PLOT_SECTION + "boundary = true\n[sampling]\nmethod = 'random'\nn = 20\n",
     "plot.boundary: needs grid or refined data"),
    (TWO_FLOWS + PLOT_SECTION.replace('where = "theta0_deg == 0"\n', ""),
     "plot.where: besides x = G and y = aspect_b, other parameters vary: theta0_deg (2 "
     "values), flow (2 values)"),
])
def test_a_plot_section_that_cannot_be_drawn_is_refused_before_the_run(text, message, study,
                                                                       tmp_path, capsys,
                                                                       monkeypatch):
    monkeypatch.setattr(evaluation, "evaluate_chunk", no_kernel)
    study.write_text(text.replace(
        "G = { log = [0.01, 10.0], n = 6 }\naspect_b = { linear = [0.2, 1.0], n = 4 }",
        "G = { log = [0.01, 10.0] }\naspect_b = { linear = [0.2, 1.0] }")
        if "'random'" in text else text)
    code, err = exit_code(["run", str(study), "--no-progress"], capsys)
    assert code == 2 and message in err, err
    assert not (tmp_path / "results").exists()


def test_a_plot_that_fails_after_the_run_warns_and_exits_0(study, tmp_path, capsys):
    study.write_text(STUDY + PLOT_SECTION.replace("theta0_deg == 0", "G > 100"))
    assert main(["run", str(study), "--no-progress"]) == 0
    out, err = capsys.readouterr()
    assert "48 cases in" in out
    assert "warning: the phase diagram was not drawn: plot.where: no case matches" in err
    assert "softparticles plot" in err  # how to draw it by hand
    assert not (tmp_path / "results" / "_phase.png").exists()


def test_run_draws_the_plot_section(study, tmp_path, capsys):
    study.write_text(STUDY + PLOT_SECTION)
    assert main(["run", str(study), "--no-progress"]) == 0
    image = tmp_path / "results" / "_phase.png"
    assert f"wrote {image}" in capsys.readouterr().out
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dry_run_writes_nothing(study, tmp_path, capsys):
    import softparticles.study

    if not hasattr(softparticles.study, "dry_run"):
        pytest.skip("softparticles.study.dry_run(spec, out=None, threads=None) -> dict is "
                    "provided by the study engine (not on this branch yet)")
    assert main(["run", str(study), "--dry-run", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "48 in 3 chunks of 16" in out and "nothing (dry run)" in out
    assert "time" in out and "disk" in out
    assert not (tmp_path / "results").exists()


def test_verify_names_every_bad_file(study, tmp_path, capsys):
    import softparticles.study

    if not hasattr(softparticles.study, "verify"):
        pytest.skip("softparticles.study.verify(directory) -> report is provided by the study "
                    "engine (not on this branch yet)")
    assert main(["run", str(study), "--no-progress"]) == 0
    out = tmp_path / "results"
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    assert ": complete: 48 of 48 cases verified" in capsys.readouterr().out
    parts = sorted(out.glob("part-*.parquet"))
    for part in (parts[0], parts[2]):
        data = bytearray(part.read_bytes())
        middle = len(data) // 2
        data[middle:middle + 64] = bytes(b ^ 0xFF for b in data[middle:middle + 64])
        part.write_bytes(bytes(data))
    assert main(["verify", str(out)]) == 1
    text = capsys.readouterr().out
    assert parts[0].name in text and parts[2].name in text and parts[1].name not in text
    code, err = exit_code(["verify", str(tmp_path)], capsys)
    assert code == 2 and "usage: softparticles verify" in err


# --- plot -----------------------------------------------------------------------------------

def test_plot_takes_its_defaults_from_the_plot_section(study, tmp_path, capsys):
    study.write_text(STUDY + PLOT_SECTION)
    assert main(["run", str(study), "--no-progress"]) == 0
    out = tmp_path / "results"
    image = out / "_phase.png"
    image.unlink()
    capsys.readouterr()
    assert main(["plot", str(out)]) == 0
    assert f"wrote {image}" in capsys.readouterr().out and image.stat().st_size > 1000
    other = tmp_path / "mu.png"
    assert main(["plot", str(out), "--color", "mu_int_mean", "-o", str(other)]) == 0
    assert other.stat().st_size > 1000


def test_plot_without_a_plot_section_needs_x_and_y(study, tmp_path, capsys):
    assert main(["run", str(study), "--no-progress"]) == 0
    out = str(tmp_path / "results")
    code, err = exit_code(["plot", out], capsys)
    assert code == 2 and "--x, --y: required (the dataset has no [plot] section" in err
    code, err = exit_code(["plot", out, "--x", "G"], capsys)
    assert code == 2 and "--y: required with --x" in err
    code, err = exit_code(["plot", out, "--x", "G", "--y", "aspect_b"], capsys)
    assert code == 2 and "-o/--output: required" in err


def test_a_mistyped_column_gets_a_did_you_mean(study, tmp_path, capsys):
    assert main(["run", str(study), "--no-progress"]) == 0
    out, png = str(tmp_path / "results"), str(tmp_path / "p.png")
    code, err = exit_code(["plot", out, "--x", "Gx", "--y", "aspect_b", "-o", png], capsys)
    assert code == 2 and "--x: unknown column 'Gx' (did you mean 'G'?)" in err
    code, err = exit_code(["plot", out, "--x", "G", "--y", "aspect_b", "--where",
                           "thta0_deg == 0", "-o", png], capsys)
    assert code == 2 and "did you mean 'theta0_deg'?" in err


def test_plot_combines_several_studies(study, tmp_path, capsys):
    low = STUDY.replace('output = "results"', 'output = "low"').replace(
        "G = { log = [0.01, 10.0], n = 6 }", "G = { log = [0.01, 0.5], n = 4 }")
    high = STUDY.replace('output = "results"', 'output = "high"').replace(
        "G = { log = [0.01, 10.0], n = 6 }", "G = { log = [1.0, 10.0], n = 3 }")
    for text in (low, high):
        study.write_text(text)
        assert main(["run", str(study), "--no-progress"]) == 0
    png = tmp_path / "both.png"
    assert main(["plot", str(tmp_path / "low"), str(tmp_path / "high"), "--x", "G", "--y",
                 "aspect_b", "--where", "theta0_deg == 0", "--boundary", "-o", str(png)]) == 0
    assert png.stat().st_size > 1000


# --- Ctrl-C ---------------------------------------------------------------------------------

INTERRUPT_IMPORT = """
import sys

class CtrlC:
    def find_spec(self, name, path=None, target=None):
        if name == sys.argv[1]:
            raise KeyboardInterrupt  # as if Ctrl-C were pressed while this module imports

sys.meta_path.insert(0, CtrlC())
from softparticles.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize(("module", "argv"), [
    ("pandas", ["simulate", "--G", "0.3"]),
    ("pyarrow", ["info", "somewhere"]),
    ("matplotlib", ["plot", "somewhere", "--x", "G", "--y", "aspect_b", "-o", "p.png"]),
])
def test_ctrl_c_while_importing_exits_130_quietly(module, argv):
    result = run_python(INTERRUPT_IMPORT, module, *argv)
    assert result.returncode == 130, result.stderr
    assert "Traceback" not in result.stderr and "KeyboardInterrupt" not in result.stderr


SLOW_RUN = """
import signal
import sys

if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    from softparticles.study import evaluate
    import test_cli

    evaluate.evaluate_chunk = test_cli.slow_evaluate  # the workers import it by name
    from softparticles.cli import main
    sys.exit(main(sys.argv[1:]))
"""


def slow_evaluate(cases, *args, **kwargs):
    """The fake evaluate, a second per chunk (run on Dask workers)."""
    time.sleep(1.0)
    return fake_evaluate(cases, *args, **kwargs)


def test_ctrl_c_on_a_local_dask_run_prints_no_worker_tracebacks(tmp_path):
    pytest.importorskip("distributed")
    study = tmp_path / "study.toml"
    study.write_text(STUDY.replace("chunk_size = 16", "chunk_size = 2"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), str(TESTS)])}
    process = subprocess.Popen(
        [sys.executable, "-c", SLOW_RUN, "run", str(study), "--scheduler", "local:2",
         "--no-progress"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while not list((tmp_path / "results").glob("part-*.parquet")):
            assert process.poll() is None and time.monotonic() < deadline, "no chunk written"
            time.sleep(0.2)
        os.killpg(process.pid, signal.SIGINT)  # Ctrl-C in a terminal: the whole group
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    assert process.returncode == 130, err
    assert "interrupted:" in err and "Run the same command again to resume" in err
    after = err.split("interrupted:")[1]
    assert "Traceback" not in after and "KeyboardInterrupt" not in after, err
    assert not re.search(r"ended with CancelledError", err), err


# --- install extras -------------------------------------------------------------------------

def test_every_install_extra_named_in_a_message_exists():
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    pyproject = tomllib.loads((SRC.parent / "pyproject.toml").read_text())
    extras = set(pyproject["project"]["optional-dependencies"])
    named = set()
    for path in (SRC / "softparticles").rglob("*.py"):
        named |= set(re.findall(r"softparticles\[([A-Za-z0-9_,-]+)\]", path.read_text()))
    assert named, "expected the dask extra to be named somewhere"
    assert {extra for group in named for extra in group.split(",")} <= extras, named
