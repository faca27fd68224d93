"""Adaptive refinement (sampling.method = "refine"): spec, levels, resume, plots, real model."""

import re

import numpy as np
import pandas as pd
import pytest

import study_fakes
from softparticles import run_study
from softparticles.backends.local import run_local
from softparticles.cli import main
from softparticles.study import evaluate as evaluation
from softparticles.study import info, load, read_spec, sampling, sink
from softparticles.study import spec as spec_module
from softparticles.study.refine import (
    Lattice,
    Refinement,
    boundary_midpoints,
    boundary_pairs,
    distance_to,
    grid_coordinates,
)
from softparticles.study.spec import canonical_json, spec_from_json, to_toml, tomllib, validate
from study_fakes import fake_evaluate

RAW = {
    "study": {"name": "refined", "dim": 2},
    "parameters": {"G": {"log": [0.01, 10.0], "n": 5}, "aspect_b": {"linear": [0.1, 1.0], "n": 5}},
    "sampling": {"method": "refine", "axes": ["G", "aspect_b"], "max_depth": 4},
    "integration": {"t_end": 50.0},
    "output": {"chunk_size": 32},
}  # finest lattice 65 x 65
FINE = 65


def with_changes(changes, base=RAW):
    """Copy of ``base`` with ``{"section.key": value}`` set (value None deletes the key)."""
    return study_fakes.with_changes(changes, base)


def full_grid(raw, points):
    """The grid study over the same parameters with ``points`` values per refined axis."""
    out = with_changes({"sampling": None, "output.chunk_size": 0}, raw)
    for name in raw["sampling"]["axes"]:
        out["parameters"][name]["n"] = points
    return out


def boundary_b(g, theta0_deg=0.0):
    """The b/a below which the synthetic particle tumbles: smooth in log G (and theta0)."""
    return 0.55 + 0.3 * np.tanh(np.log10(g) + 0.7) + 0.002 * theta0_deg


def regime_evaluate(cases, dim, integration, classification, threads=None):
    """fake_evaluate with a known boundary: tumbling below boundary_b(G), trembling above."""
    out = fake_evaluate(cases, dim, integration, classification, threads)
    tumbling = cases.aspect_b < boundary_b(cases.G, cases.theta0_deg)
    out["regime"] = pd.array(np.where(tumbling, "tumbling", "trembling"), dtype="string")
    return out


class Recording:
    """regime_evaluate that records the case ids and raises KeyboardInterrupt on call k."""

    def __init__(self, interrupt_on=-1, evaluate=regime_evaluate):
        self.interrupt_on, self.evaluate = interrupt_on, evaluate
        self.calls, self.ids = 0, []

    def __call__(self, cases, *args, **kwargs):
        self.calls += 1
        if self.calls - 1 == self.interrupt_on:
            raise KeyboardInterrupt
        self.ids.extend(cases["case_id"].tolist())
        return self.evaluate(cases, *args, **kwargs)


def run(out, raw=RAW, evaluate=regime_evaluate, **kwargs):
    spec, text = read_spec(raw)
    return run_local(spec, out, spec_text=text, evaluate=evaluate, progress=False, **kwargs)


def parts(out):
    return sorted(p.name for p in out.glob("part-*.parquet"))


def part_bytes(out):
    return {name: (out / name).read_bytes() for name in parts(out)}


def boundary_set(df, columns):
    """Boundary pairs as a set of ((coords), (coords)) on the lattice of ``columns``."""
    coords = df[list(columns)].to_numpy()
    first, second = boundary_pairs(coords, df["regime"])
    return {(tuple(coords[a]), tuple(coords[b])) for a, b in zip(first, second, strict=True)}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted refinement and the full grid of its finest resolution."""
    root = tmp_path_factory.mktemp("reference")
    recording = Recording()
    out = run(root / "refined", evaluate=recording)
    grid = run(root / "grid", raw=full_grid(RAW, FINE))
    return {"out": out, "df": load(out), "bytes": part_bytes(out), "ids": recording.ids,
            "calls": recording.calls, "grid": load(grid),
            "levels": sink.read_manifest(out)["refine"]["levels"]}


# --- the refinement ---------------------------------------------------------------------------

def test_refined_boundary_is_the_full_grids_at_a_fraction_of_the_cases(reference):
    df, grid = reference["df"], reference["grid"]
    assert len(grid) == FINE**2 and len(df) < 0.15 * len(grid)
    # Same lattice values as the grid of the finest resolution, hence the same regimes ...
    assert np.isin(df.G, grid.G).all() and np.isin(df.aspect_b, grid.aspect_b).all()
    refined = boundary_set(df, ["refine_i", "refine_j"])
    full = boundary_set(grid.assign(i=grid_coordinates(grid, ["G"])[:, 0],
                                    j=grid_coordinates(grid, ["aspect_b"])[:, 0]), ["i", "j"])
    assert len(full) > 100 and refined == full  # ... and exactly the same boundary edges
    reach = distance_to(boundary_midpoints(grid_coordinates(grid, ["G", "aspect_b"]),
                                           grid.regime),
                        boundary_midpoints(df[["refine_i", "refine_j"]], df.regime))
    assert reach.max() <= 1.0  # the looser test of the study script, in finest cells


def test_each_node_is_evaluated_once_at_its_level(reference):
    df, ids = reference["df"], reference["ids"]
    assert len(ids) == len(set(ids)) == len(df) and sorted(ids) == df.case_id.tolist()
    lattice = Lattice(read_spec(RAW)[0])
    coords = df[["refine_i", "refine_j"]].to_numpy()
    np.testing.assert_array_equal(df.refine_level, lattice.levels(coords))
    assert df.refine_level.max() == 4 and (df.refine_level == 0).sum() == 25
    step = 2 ** (4 - df.refine_level)  # a level-L node lies on the lattice of level L
    assert ((df.refine_i % step == 0) & (df.refine_j % step == 0)).all()
    levels = reference["levels"]
    assert [level["n_cases"] for level in levels] == df.refine_level.value_counts(
        ).sort_index().tolist()
    names = [sink.level_part_name(level["level"], chunk) for level in levels
             for chunk in range(level["n_chunks"])]
    assert parts(reference["out"]) == sorted(names) and names[0] == "part-L00-000000.parquet"
    assert reference["calls"] == len(names)


def test_case_ids_come_from_the_lattice_and_are_stable(reference, tmp_path):
    df = reference["df"]
    np.testing.assert_array_equal(df.case_id, df.refine_i * FINE + df.refine_j)
    corner = df[(df.G == 10.0) & (df.aspect_b == 1.0)]
    assert corner.case_id.tolist() == [FINE**2 - 1] and corner.refine_level.tolist() == [0]
    again = load(run(tmp_path / "again"))
    pd.testing.assert_frame_equal(again, df)
    assert part_bytes(tmp_path / "again") == reference["bytes"]
    rechunked = load(run(tmp_path / "rechunked", raw=with_changes({"output.chunk_size": 7})))
    rechunked.attrs, plain = {}, df.copy()
    plain.attrs = {}
    pd.testing.assert_frame_equal(rechunked, plain)  # ids and rows independent of chunking


def test_levels_are_planned_from_results_alone(reference):
    spec = read_spec(RAW)[0]
    plan, seen = Refinement(spec), []
    while not plan.finished:
        cases = plan.lattice.cases(plan.case_ids())
        results = regime_evaluate(cases, 2, spec["integration"], spec["classification"])
        seen.append(plan.case_ids().copy())
        plan.advance(results.iloc[::-1])  # any row order
    assert plan.level == 5 and [len(ids) for ids in seen] == [
        level["n_cases"] for level in reference["levels"]]
    np.testing.assert_array_equal(np.sort(np.concatenate(seen)), reference["df"].case_id)
    with pytest.raises(RuntimeError, match="finished"):
        plan.advance(results)
    again = Refinement(spec)
    with pytest.raises(ValueError, match="level 0 must hold exactly its 25 planned cases"):
        again.advance(results.iloc[:3])


@pytest.mark.parametrize("where", ["first chunk", "middle of level 2", "middle of the last level"])
def test_resume_after_ctrl_c_in_a_level(tmp_path, reference, where, capsys):
    chunks = [level["n_chunks"] for level in reference["levels"]]
    first_call = np.concatenate([[0], np.cumsum(chunks)])
    interrupt_on = {"first chunk": 0, "middle of level 2": first_call[2] + chunks[2] // 2,
                    "middle of the last level": first_call[-2] + chunks[-1] // 2}[where]
    out = tmp_path / "out"
    first = Recording(interrupt_on)
    with pytest.raises(KeyboardInterrupt):
        run(out, evaluate=first)
    assert "Run the same command again to resume" in capsys.readouterr().err
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    progress = info(out)
    assert progress["cases_done"] == len(first.ids) < progress["n_cases"]
    second = Recording()
    run(out, evaluate=second)
    assert first.calls + second.calls - 1 == reference["calls"]  # no chunk run twice
    assert sorted(first.ids + second.ids) == sorted(reference["ids"])  # no node twice
    pd.testing.assert_frame_equal(load(out), reference["df"])
    assert part_bytes(out) == reference["bytes"]
    finished = Recording()
    run(out, evaluate=finished)
    assert finished.calls == 0  # a finished study is replayed from disk, not re-run


def test_a_level_part_that_does_not_match_the_plan_is_recomputed(tmp_path, reference):
    out = tmp_path / "out"
    run(out)
    (out / "part-L02-000001.parquet").unlink()
    (out / "part-L03-000000.parquet").write_bytes(b"PAR1 truncated")
    (out / "part-L01-000009.parquet").write_bytes(b"beyond the level's chunks")
    (out / ".part-L04-000000.parquet.tmp-1-deadbeef").write_bytes(b"from a killed run")
    recording = Recording()
    run(out, evaluate=recording)
    assert recording.calls == 2
    pd.testing.assert_frame_equal(load(out), reference["df"])
    assert part_bytes(out) == reference["bytes"]


def test_schema_readers_and_info(reference):
    out, spec = reference["out"], read_spec(RAW)[0]
    extra = ["refine_level", "refine_i", "refine_j"]
    assert sink.schema_of(spec).names == [*sink.SCHEMA.names, *extra]
    assert "refine_level" not in sink.SCHEMA.names  # other studies keep the plain schema
    raw = pd.read_parquet(out)
    assert list(raw.columns) == sink.schema_of(spec).names and len(raw) == len(reference["df"])
    df = reference["df"]
    assert df.refine_level.dtype == np.int64 and df.attrs["units"]["refine_i"] == ""
    assert df.attrs["n_cases"] == len(df) and "finest lattice" in df.attrs["descriptions"][
        "refine_j"]
    assert list(load(out, columns=["refine_level"]).columns) == ["case_id", "refine_level"]
    summary = info(out)
    assert summary["method"] == "refine" and summary["cases_done"] == summary["n_cases"]
    assert summary["chunks_done"] == summary["n_chunks"] == reference["calls"]
    levels = dict(summary["summary"])["levels"]
    assert levels.startswith("L0 25, L1 ") and levels.endswith("cases (complete)")


def test_layout_functions_refuse_a_refine_spec():
    spec = read_spec(RAW)[0]
    with pytest.raises(ValueError, match=r"sampling\.method: a 'refine' study has no number"):
        sampling.layout(spec)
    assert sampling.layout_of(spec, 100) == (100, 32, 4)
    assert sampling.layout_of(validate(with_changes({"output.chunk_size": 0})), 100).chunk_size \
        == 64


def test_other_study_in_the_directory_is_refused_unless_overwrite(tmp_path):
    out = tmp_path / "out"
    run(out, raw=full_grid(RAW, 5))
    with pytest.raises(ValueError, match="holds a different study"):
        run(out)
    run(out, overwrite=True)
    assert not sink.part_files(out) and sink.level_part_files(out)
    deeper = with_changes({"sampling.max_depth": 5})
    with pytest.raises(ValueError, match="holds a different study"):
        run(out, raw=deeper)


def test_column_criterion_refines_where_the_column_jumps(tmp_path):
    def ramp_evaluate(cases, *args):
        out = regime_evaluate(cases, *args)
        out["mu_int_mean"] = np.tanh(8.0 * (np.log10(cases.G.to_numpy()) + 0.5))
        return out

    raw = with_changes({"sampling.criterion": "mu_int_mean", "sampling.tolerance": 0.3})
    df = load(run(tmp_path / "out", raw=raw, evaluate=ramp_evaluate))
    distance = np.abs(np.log10(df.G) + 0.5)  # decades from the middle of the ramp
    assert (df.refine_level == 4).any() and (distance[df.refine_level == 4] < 0.4).all()
    assert (distance[df.refine_level >= 2] < 0.8).all()  # the flat parts stay coarse
    assert len(df) < 0.15 * FINE**2


def test_other_axes_make_independent_slices(tmp_path, reference):
    raw = with_changes({"parameters.theta0_deg": [0.0, 45.0]})
    df = load(run(tmp_path / "out", raw=raw, evaluate=Recording()))
    lattice = Lattice(read_spec(raw)[0])
    assert lattice.n_slices == 2 and lattice.size == FINE**2
    for slice_index, theta in enumerate((0.0, 45.0)):
        part = df[df.theta0_deg == theta]
        assert (part.case_id // lattice.size == slice_index).all()
        expected = boundary_b(part.G, theta) > part.aspect_b
        assert ((part.regime == "tumbling") == expected).all()
    alone = df[df.theta0_deg == 0.0].reset_index(drop=True)
    columns = ["case_id", "G", "aspect_b", "regime", "refine_level", "refine_i", "refine_j"]
    pd.testing.assert_frame_equal(alone[columns], reference["df"][columns])


def test_three_refined_axes_match_the_full_grid(tmp_path):
    raw = with_changes({"parameters.G.n": 3, "parameters.aspect_b.n": 3,
                        "parameters.theta0_deg": {"linear": [0.0, 90.0], "n": 3},
                        "sampling.axes": ["G", "aspect_b", "theta0_deg"],
                        "sampling.max_depth": 2, "output.chunk_size": 0})
    df = load(run(tmp_path / "refined", raw=raw))
    grid = load(run(tmp_path / "grid", raw=full_grid(raw, 9)))
    assert list(df.columns[-4:]) == ["refine_level", "refine_i", "refine_j", "refine_k"]
    assert len(df) < len(grid) == 9**3
    ranks = grid_coordinates(grid, ["G", "aspect_b", "theta0_deg"])
    full = boundary_set(grid.assign(i=ranks[:, 0], j=ranks[:, 1], k=ranks[:, 2]), "ijk")
    assert full and boundary_set(df, ["refine_i", "refine_j", "refine_k"]) == full


def test_lam_can_be_refined_for_the_mixed_flow():
    raw = {"study": {"name": "lam", "dim": 2},
           "parameters": {"G": {"log": [0.1, 1.0], "n": 3}, "flow": "mixed",
                          "lam": {"linear": [-1.0, 1.0], "n": 3}},
           "sampling": {"method": "refine", "axes": ["lam", "G"], "max_depth": 1}}
    lattice = Lattice(validate(raw))
    cases = lattice.cases(np.arange(lattice.size))
    assert lattice.shape == (5, 5) and (cases.flow == "mixed").all()
    np.testing.assert_array_equal(cases.L0_21, cases.lam)
    assert sorted(cases.lam.unique()) == [-1.0, -0.5, 0.0, 0.5, 1.0]


# --- the spec ---------------------------------------------------------------------------------

@pytest.mark.parametrize(("changes", "message"), [
    ({"sampling.axes": None}, "sampling.axes: required by method 'refine'"),
    ({"sampling.axes": "G"}, "sampling.axes: expected a list of 2 or 3 axis names"),
    ({"sampling.axes": ["G"]}, "sampling.axes: expected a list of 2 or 3 axis names"),
    ({"sampling.axes": ["G", "G"]}, "sampling.axes: 'G' is repeated"),
    ({"sampling.axes": ["G", "aspect_c"]},
     "sampling.axes: 'aspect_c' is not a numeric parameter axis of a 2-D study"),
    ({"sampling.axes": ["G", "flow"]}, "sampling.axes: 'flow' is not a numeric parameter axis"),
    ({"sampling.axes": ["G", "lam"]}, "sampling.axes: 'lam' can only be refined when"),
    ({"sampling.max_depth": None}, "sampling.max_depth: required by method 'refine'"),
    ({"sampling.max_depth": -1}, "sampling.max_depth: expected an integer >= 0"),
    ({"sampling.max_depth": 2.5}, "sampling.max_depth: expected an integer >= 0"),
    ({"sampling.max_depth": True}, "sampling.max_depth: expected an integer >= 0"),
    ({"sampling.max_depth": 19},
     "sampling.max_depth: the finest lattice of parameters.G would have 2,097,153 points"),
    ({"sampling.criterion": "regim"},
     "sampling.criterion: 'regim' is neither 'regime' nor a numeric summary column (did you "
     "mean 'regime'?)"),
    ({"sampling.criterion": "status"}, "sampling.criterion: 'status' is neither"),
    ({"sampling.criterion": "period"}, "sampling.tolerance: required by criterion 'period'"),
    ({"sampling.tolerance": 0.1}, "sampling.tolerance: only used with a column criterion"),
    ({"sampling.criterion": "period", "sampling.tolerance": 0.0},
     "sampling.tolerance: must be > 0"),
    ({"sampling.criterion": "period", "sampling.tolerance": "big"},
     "sampling.tolerance: expected a number"),
    ({"sampling.criterion": "period", "sampling.tolerance": float("inf")},
     "sampling.tolerance: must be finite"),
    ({"sampling.n": 100}, "sampling.n: not used by method 'refine'"),
    ({"sampling.seed": 1}, "sampling.seed: not used by method 'refine'"),
    ({"sampling.depth": 3}, "sampling.depth: unknown key"),
    ({"sampling.method": "grid"}, "sampling.axes: only used by method 'refine'"),
    ({"sampling.method": "random", "sampling.n": 10, "sampling.axes": None},
     "sampling.max_depth: only used by method 'refine'"),
    ({"parameters.aspect_b": [0.5, 1.0]},
     "parameters.aspect_b: refined (sampling.axes), so it must be a range table"),
    ({"parameters.G": {"log": [0.01, 10.0]}}, "parameters.G.n: required by the refine method"),
    ({"parameters.G.n": 1}, "parameters.G.n: expected an integer >= 2"),
    ({"parameters.flow": ["mixed", "shear"], "parameters.lam": {"linear": [-1, 1], "n": 3},
      "sampling.axes": ["G", "lam"]}, "sampling.axes: 'lam' can only be refined when"),
    ({"plot": {"x": "G", "y": "aspect_b", "boundary": "yes"}},
     "plot.boundary: expected true or false"),
])
def test_every_refine_error_names_its_field(changes, message):
    with pytest.raises(ValueError) as error:
        validate(with_changes(changes))
    assert str(error.value).startswith(message), str(error.value)


def test_canonical_spec_round_trips():
    spec = validate(with_changes({"sampling.criterion": "period", "sampling.tolerance": 1}))
    assert spec["sampling"] == {"method": "refine", "axes": ["G", "aspect_b"], "max_depth": 4,
                                "criterion": "period", "tolerance": 1.0}
    assert spec_from_json(canonical_json(spec)) == spec
    assert validate(tomllib.loads(to_toml(spec))) == spec
    assert "tolerance" not in validate(RAW)["sampling"]
    with_plot = validate(with_changes({"plot": {"x": "G", "y": "aspect_b", "boundary": True}}))
    assert with_plot["plot"]["boundary"] is True and "boundary" not in validate(
        with_changes({"plot": {"x": "G", "y": "aspect_b"}}))["plot"]
    described = dict(spec_module.describe(spec))
    assert described["sampling"].startswith("refine G x aspect_b to depth 4")
    assert "coarse grid values, refined" in described["G"]


# --- plots --------------------------------------------------------------------------------------

def collections(fig, kind):
    return [c for ax in fig.axes for c in ax.collections if type(c).__name__ == kind]


def test_phase_diagram_of_refined_data_with_boundary(reference):
    from softparticles.plots import phase_diagram

    df = reference["df"]
    fig = phase_diagram(df, "G", "aspect_b", boundary=True)
    (cells,) = collections(fig, "PolyCollection")
    assert len(cells.get_paths()) == len(df)
    (lines,) = collections(fig, "LineCollection")
    assert len(lines.get_segments()) == len(boundary_set(df, ["refine_i", "refine_j"]))
    ax = fig.axes[0]
    assert ax.get_xlim() == pytest.approx((0.01, 10.0)) and ax.get_xscale() == "log"
    assert ax.get_ylim() == pytest.approx((0.1, 1.0))
    swapped = phase_diagram(df, "aspect_b", "G", color="mu_int_mean", boundary=True)
    assert len(collections(swapped, "LineCollection")[0].get_segments()) == len(
        lines.get_segments())


def test_boundary_on_grid_and_scattered_data(reference):
    from softparticles.plots import phase_diagram

    grid = reference["grid"]
    fig = phase_diagram(grid, "G", "aspect_b", boundary=True)
    ranks = grid_coordinates(grid, ["G", "aspect_b"])
    expected = len(boundary_pairs(ranks, grid.regime)[0])
    assert len(collections(fig, "LineCollection")[0].get_segments()) == expected
    scattered = grid.sample(200, random_state=1)
    with pytest.raises(ValueError, match="boundary: needs grid or refined data"):
        phase_diagram(scattered.assign(G=scattered.G * (1 + 1e-3 * np.arange(200))), "G",
                      "aspect_b", boundary=True)


def test_cli_plot_boundary_and_plot_section(reference, tmp_path, monkeypatch, capsys):
    png = tmp_path / "phase.png"
    assert main(["plot", str(reference["out"]), "--x", "G", "--y", "aspect_b", "--boundary",
                 "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    monkeypatch.setattr(evaluation, "evaluate_chunk", regime_evaluate)
    out = run_study(with_changes({"plot": {"x": "G", "y": "aspect_b", "boundary": True}}),
                    out=tmp_path / "study", progress=False)
    assert (out / "_phase.png").stat().st_size > 1000
    assert main(["info", str(out)]) == 0
    assert re.search(r"levels +L0 25, L1 \d+, L2 \d+, L3 \d+, L4 \d+ cases \(complete\)",
                     capsys.readouterr().out)


# --- the real model -------------------------------------------------------------------------------

def test_real_model_boundary_matches_a_full_grid():
    """Coarse 3 x 3, depth 2, t_end 60 against the 9 x 9 grid of the same resolution."""
    raw = with_changes({"parameters.G.n": 3, "parameters.aspect_b.n": 3,
                        "sampling.max_depth": 2, "integration.t_end": 60.0,
                        "output.chunk_size": 0})
    spec = read_spec(raw)[0]
    plan, results = Refinement(spec), []
    while not plan.finished:
        cases = plan.lattice.cases(plan.case_ids())
        results.append(evaluation.evaluate_chunk(cases, 2, spec["integration"],
                                             spec["classification"]).assign(
            **plan.lattice.lattice_columns(plan.case_ids())))
        plan.advance(results[-1])
    refined = pd.concat(results, ignore_index=True)
    grid_spec = read_spec(full_grid(raw, 9))[0]
    grid = evaluation.evaluate_chunk(sampling.cases(grid_spec, 0, 81), 2, grid_spec["integration"],
                                 grid_spec["classification"])
    assert len(refined) < len(grid) == 81 and refined.case_id.is_unique
    shared = refined.merge(grid, on=["G", "aspect_b"], suffixes=("", "_grid"))
    assert len(shared) == len(refined) and (shared.regime == shared.regime_grid).all()
    reach = distance_to(boundary_midpoints(grid_coordinates(grid, ["G", "aspect_b"]),
                                           grid.regime),
                        boundary_midpoints(refined[["refine_i", "refine_j"]], refined.regime))
    assert reach.size and reach.max() <= 1.0
