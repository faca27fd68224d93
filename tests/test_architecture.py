"""The package's layers (pyproject.toml, [tool.importlinter]) hold: imports point down only."""

from pathlib import Path

import pytest

import softparticles

ROOT = Path(__file__).resolve().parents[1]


def test_the_import_contracts_are_kept(capsys):
    lint = pytest.importorskip("importlinter.cli")
    # The contracts are checked on the sources under test, not on another installed copy.
    assert Path(softparticles.__file__).resolve().is_relative_to(ROOT / "src")
    code = lint.lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True,
                             no_logo=True)
    report = capsys.readouterr().out
    assert code == 0, report
    assert "0 broken" in report


def test_the_contracts_name_every_layer_that_exists():
    """A module renamed or moved must not silently drop out of the layers contract."""
    tomllib = pytest.importorskip("tomllib")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = next(c for c in config["contracts"] if c["type"] == "layers")["layers"]
    named = {name.strip().strip("()") for layer in layers
             for name in layer.replace("|", ":").split(":")}
    package = ROOT / "src" / "softparticles"
    present = {f"softparticles.{path.stem}" for path in package.glob("*.py")
               if path.stem != "__init__"}
    present |= {f"softparticles.{path.parent.name}" for path in package.glob("*/__init__.py")}
    assert present <= named, sorted(present - named)
