"""The README stays in step with the code: every output column and setting is documented."""

import re
from pathlib import Path

from softparticles.engine import CASE_COLUMNS, CLASSIFICATION_DEFAULTS, SUMMARY_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_every_study_column_is_documented():
    # Documented in the README or, for the columns of the particle's constitution (issue 21),
    # in the study-format docstring of study/spec.py until the README's rewrite lists them.
    from softparticles.study import spec
    from softparticles.study.schema import ADDED_COLUMNS

    newer = {name for names in ADDED_COLUMNS.values() for name in names}
    for name, *_ in (*CASE_COLUMNS, *SUMMARY_COLUMNS):
        if name.startswith("L0_"):
            continue
        where = README + (spec.__doc__ if name in newer else "")
        assert f"`{name}`" in where, name
    assert "`L0_11 … L0_33`" in README


def test_every_trajectory_column_is_documented():
    from softparticles import simulate

    documented = set(re.findall(r"`([A-Za-z0-9_]+)`", README))
    for column in simulate(0.3, t_end=0.5, n_out=2).columns:
        family = column.rsplit("_", 1)[0]  # A_12 -> A, tau_ab -> tau
        assert column in documented or family in ("A", "tau", "Xi"), column
    for family in ("A_11", "tau_11", "tau_aa", "Xi_11"):
        assert f"`{family}`" in README


def test_classification_settings_are_documented():
    for key in CLASSIFICATION_DEFAULTS:
        assert f"{key} =" in README, key


def test_readme_commands_match_ci():
    ci = (ROOT / ".ci" / "run").read_text()
    test_command = ".venv/bin/python -m pytest"
    assert f"```bash\n{test_command}\n```" in README
    assert ci.rstrip().endswith(test_command)
    assert "softparticles run studies/demo_shear_2d.toml" in README
    assert (ROOT / "studies" / "demo_shear_2d.toml").is_file()


def test_readme_python_example_runs(tmp_path, monkeypatch):
    import shutil

    block = README.split("## Python API", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    (tmp_path / "studies").mkdir()
    shutil.copy(ROOT / "studies" / "demo_shear_2d.toml", tmp_path / "studies")
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(block, "README.md", "exec"), namespace)  # the README example, as written
    assert (tmp_path / "studies" / "output" / "demo_shear_2d" / "_phase.png").is_file()
    assert namespace["results"]["regime"].notna().all()
