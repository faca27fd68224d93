"""Smoke tests: the paper-reproduction scripts run in --quick mode and write their outputs."""

import importlib.util
from pathlib import Path

import matplotlib
import pandas as pd
import pytest

STUDIES = Path(__file__).resolve().parent.parent / "studies"


def _load(name):
    spec = importlib.util.spec_from_file_location(f"study_{name}", STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(("name", "figures"), [("paper_2d", (2, 3, 4, 5)),
                                               ("paper_3d", (6, 7, 8, 9))])
def test_paper_study_quick(name, figures, tmp_path, capsys):
    module = _load(name)
    assert module.main(["--quick", "--out", str(tmp_path)]) == 0
    assert matplotlib.get_backend().lower() == "agg"
    for k in figures:
        png = tmp_path / f"fig{k}.png"
        data = tmp_path / f"fig{k}.parquet"
        assert png.is_file() and png.stat().st_size > 10_000, png
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        df = pd.read_parquet(data)
        assert len(df) > 0 and df.shape[1] >= 2, data
    printed = capsys.readouterr().out
    assert "wrote" in printed
    if name == "paper_3d":
        assert "neutral G" in printed
        steady = pd.read_parquet(tmp_path / "fig7.parquet")
        assert set(steady.source) == {"newton", "roscoe", "simulate"}
