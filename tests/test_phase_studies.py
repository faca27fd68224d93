"""Smoke tests: the phase-diagram study scripts run end to end in --quick mode."""

import importlib.util
import json
from pathlib import Path

import pandas as pd
import pytest

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    ("name", "images"),
    [
        ("phase_shear_2d", ["regime.png", "period.png", "mu_int.png", "N1.png"]),
        ("phase_shear_3d", ["prolate_regime.png", "oblate_out_of_plane.png",
                            "triaxial_regime.png"]),
        ("phase_flow_type", ["regime.png"]),
    ],
)
def test_quick_mode_writes_pictures_and_data(name, images, tmp_path):
    module = _load(name)
    assert module.main(["--quick", "--no-progress", "--out", str(tmp_path)]) == 0
    for image in images:
        assert (tmp_path / image).stat().st_size > 5000, image
    assert (tmp_path / "summary.md").read_text().startswith(f"# {name}")
    parts = list(tmp_path.rglob("part-*.parquet"))
    assert parts and len(pd.read_parquet(parts[0])) > 0


def test_overwrite_recomputes_output_of_another_engine_revision(tmp_path):
    module = _load("phase_flow_type")
    args = ["--quick", "--no-progress", "--out", str(tmp_path)]
    assert module.main(args) == 0
    manifest_path = next(tmp_path.rglob("_manifest.json"))
    manifest = json.loads(manifest_path.read_text())
    manifest["engine_revision"] = manifest["engine_revision"] - 1  # as if written earlier
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="another revision of the engine"):
        module.main(args)
    assert module.main([*args, "--overwrite"]) == 0
    rewritten = json.loads(manifest_path.read_text())
    assert rewritten["engine_revision"] == manifest["engine_revision"] + 1


def test_critical_g_is_the_first_stretching_case():
    module = _load("phase_flow_type")
    df = pd.DataFrame({"lam": [0.5, 0.5, 0.5, -1.0], "G": [0.1, 1.0, 3.0, 1.0],
                       "regime": ["steady", "stretching", "stretching", "steady"]})
    crit = module.critical_g(df)
    assert crit.set_index("lam")["G_c"].to_dict() == pytest.approx({-1.0: float("nan"), 0.5: 1.0},
                                                                  nan_ok=True)
