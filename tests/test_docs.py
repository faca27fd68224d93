"""The docs stay in step with the code: every output column and setting is documented.

The README documents steady flows; docs/time-dependent-flows.md the flow protocols, their
columns and settings.
"""

import re
from pathlib import Path

from softparticles.engine import CASE_COLUMNS, CLASSIFICATION_DEFAULTS, SUMMARY_COLUMNS
from softparticles.settings import PROTOCOL_CLASSIFICATION_DEFAULTS
from softparticles.study.schema import PROTOCOL_CASE_COLUMNS, PROTOCOL_SUMMARY_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
FLOWS_DOC = (ROOT / "docs" / "time-dependent-flows.md").read_text(encoding="utf-8")


def test_every_study_column_is_documented():
    for name, *_ in (*CASE_COLUMNS, *SUMMARY_COLUMNS):
        if name.startswith("L0_"):
            continue
        assert f"`{name}`" in README, name
    assert "`L0_11 … L0_33`" in README


def test_every_trajectory_column_is_documented():
    from softparticles import simulate

    documented = set(re.findall(r"`([A-Za-z0-9_]+)`", README + FLOWS_DOC))
    for column in simulate(0.3, t_end=0.5, n_out=2).columns:
        family = column.rsplit("_", 1)[0]  # A_12 -> A, tau_ab -> tau
        assert column in documented or family in ("A", "tau", "Xi"), column
    for family in ("A_11", "tau_11", "tau_aa", "Xi_11"):
        assert f"`{family}`" in README


def test_classification_settings_are_documented():
    for key in CLASSIFICATION_DEFAULTS:
        assert f"{key} =" in README, key


def test_every_protocol_column_and_setting_is_documented():
    for protocol in ("oscillatory", "cessation"):
        for name, *_ in (*PROTOCOL_CASE_COLUMNS[protocol], *PROTOCOL_SUMMARY_COLUMNS[protocol]):
            assert f"`{name}`" in FLOWS_DOC, (protocol, name)
        for key, value in PROTOCOL_CLASSIFICATION_DEFAULTS[protocol].items():
            found = re.findall(rf"`{key} = ([^`]+)`", FLOWS_DOC)
            assert found, (protocol, key)
            written = found[0] == "true" if isinstance(value, bool) else float(found[0])
            assert written == value, (protocol, key, found[0])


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
