"""The package's layers (pyproject.toml, [tool.importlinter]) hold: imports point down only."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import softparticles

ROOT = Path(__file__).resolve().parents[1]


def test_the_import_contracts_are_kept():
    pytest.importorskip("importlinter")
    # The contracts are checked on the sources under test, not on another installed copy.
    assert Path(softparticles.__file__).resolve().is_relative_to(ROOT / "src")
    # In a process of its own: lint-imports reconfigures logging (disabling other loggers).
    script = ("import sys; from importlinter.cli import lint_imports; "
              f"sys.exit(lint_imports(config_filename={str(ROOT / 'pyproject.toml')!r}, "
              "no_cache=True, no_logo=True))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT / "src"), *filter(None, [os.environ.get("PYTHONPATH")])])}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            env=env, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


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
