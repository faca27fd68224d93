"""The documentation stays in step with the code.

* README.md: its two commands are CI's, its Python and ``softparticles`` examples run as
  written, it stays short and free of measurement history, and it names every regime.
* docs/study-format.md: every example study validates, every setting and output column is
  documented there with the code's type, unit and default.
* docs/python-api.md: every trajectory column is documented, its examples run.
* docs/time-dependent-flows.md: every case and summary column and setting of a flow protocol.
* docs/architecture.md: every file path it names exists.
* docs/performance.md: every figure comes from the benchmark report it names, the latest one.
* Every relative link of README.md, CHANGELOG.md and docs/ resolves, anchors included; the
  version in CITATION.cff is the package's.
"""

import re
import shlex
import shutil
from pathlib import Path

import pytest

from softparticles import __version__
from softparticles.codes import REGIME_LABELS, STATUS_LABELS
from softparticles.settings import (
    CLASSIFICATION_DEFAULTS,
    INTEGRATION_DEFAULTS,
    PROTOCOL_CLASSIFICATION_DEFAULTS,
)
from softparticles.study.schema import (
    CASE_COLUMNS,
    PROTOCOL_CASE_COLUMNS,
    PROTOCOL_SUMMARY_COLUMNS,
    RATIO_COLUMNS,
    REFINE_COLUMNS,
    SUMMARY_COLUMNS,
)
from softparticles.study.spec import tomllib

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = (ROOT / "README.md").read_text(encoding="utf-8")
STUDY_FORMAT = (DOCS / "study-format.md").read_text(encoding="utf-8")
PYTHON_API = (DOCS / "python-api.md").read_text(encoding="utf-8")
ARCHITECTURE = (DOCS / "architecture.md").read_text(encoding="utf-8")
HOW_IT_WORKS = (DOCS / "how-it-works.md").read_text(encoding="utf-8")
PERFORMANCE = (DOCS / "performance.md").read_text(encoding="utf-8")
FLOWS_DOC = (DOCS / "time-dependent-flows.md").read_text(encoding="utf-8")

#: The longest the README may grow (lines).
README_MAX_LINES = 250


def fenced_blocks(text: str, languages=("python", "bash", "toml")) -> list[tuple[str, str]]:
    """``(language, code)`` of every fenced block of ``text`` in these languages, in order."""
    pattern = r"^```(" + "|".join(languages) + r")\n(.*?)^```$"
    return [(m.group(1), m.group(2)) for m in re.finditer(pattern, text, re.M | re.S)]


def table_rows(text: str, header: str) -> list[list[str]]:
    """The cells of every row of the Markdown table whose header row starts with ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in re.split(r"(?<!\\)\|", line.strip())[1:-1]])
    return rows


def run_examples(text: str, where: str, namespace: dict, shell: bool = True) -> list[str]:
    """Run the Python blocks and (``shell``) the ``softparticles`` lines of the bash blocks.

    In the order of the page. Returns the command lines that were run; each must exit with
    status 0. Without ``shell`` the bash blocks are left alone (pages whose commands name
    placeholders such as STUDY.toml).
    """
    from softparticles.cli import main

    commands = []
    for language, code in fenced_blocks(text, ("python", "bash")):
        if language == "python":
            exec(compile(code, where, "exec"), namespace)  # the example, as written
            continue
        if not shell:
            continue
        for line in code.splitlines():
            line = line.split("  #", 1)[0].strip()
            if line.startswith("softparticles "):
                assert main(shlex.split(line)[1:]) == 0, line
                commands.append(line)
    return commands


@pytest.fixture(scope="module")
def demo_directory(tmp_path_factory):
    """A working directory holding ``studies/demo_shear_2d.toml``, as in a fresh clone."""
    work = tmp_path_factory.mktemp("clone")
    (work / "studies").mkdir()
    shutil.copy(ROOT / "studies" / "demo_shear_2d.toml", work / "studies")
    return work


@pytest.fixture
def in_demo_directory(demo_directory, monkeypatch):
    monkeypatch.chdir(demo_directory)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    return demo_directory


# --- README ---------------------------------------------------------------------------------

def test_readme_commands_match_ci():
    ci = (ROOT / ".ci" / "run").read_text()
    test_command = ".venv/bin/python -m pytest"
    assert f"```bash\n{test_command}\n```" in README
    assert ci.rstrip().endswith(test_command)
    setup = ('python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && '
             ".venv/bin/softparticles run studies/demo_shear_2d.toml")
    assert f"```bash\n{setup}\n```" in README
    assert (ROOT / "studies" / "demo_shear_2d.toml").is_file()


@pytest.mark.slow
def test_readme_examples_run(in_demo_directory):
    namespace = {}
    commands = run_examples(README, "README.md", namespace)
    out = in_demo_directory / "studies" / "output" / "demo_shear_2d"
    assert "softparticles run studies/demo_shear_2d.toml" in commands
    assert any(line.startswith("softparticles simulate") for line in commands)
    assert any(line.startswith("softparticles plot") for line in commands)
    assert (out / "_phase.png").is_file() and (in_demo_directory / "period.png").is_file()
    assert namespace["results"]["regime"].notna().all()
    assert len(namespace["results"]) == 384
    assert set(namespace["tumbling"]["regime"]) == {"tumbling"}


def test_readme_is_short_and_holds_no_measurement_history():
    lines = README.splitlines()
    assert len(lines) <= README_MAX_LINES, len(lines)
    prose = re.sub(r"^```.*?^```$", "", README, flags=re.M | re.S)
    assert not re.findall("\\[[\\d.,\u00d7x% /\u2013-]+\\]", prose), "bracketed figures"
    assert not re.findall(r"\b20\d\d-\d\d-\d\d\b", README), "dates of reports"
    for phrase in ("UTC", "tried and not kept", "work tree", "alternating", "the report of",
                   "benchmarks/results/"):
        assert phrase not in README, phrase
    durations = re.findall(r"\b\d+(?:\.\d+)? ?(?:ms|µs|us|ns|s|min|minutes|seconds)\b", prose)
    assert len(durations) <= 2, durations  # what a user needs once: the first compile


def test_readme_and_how_it_works_name_every_regime_and_status():
    for label in REGIME_LABELS:
        assert f"| `{label}` |" in README, label
        assert f"| `{label}` |" in HOW_IT_WORKS, label
    for label in STATUS_LABELS[1:]:  # the failures a user sees in `failed` cases
        assert f"`{label}`" in README, label


def test_readme_shows_the_figures_it_names():
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README):
        assert (ROOT / image).is_file(), image
    assert "docs/figures/regimes.png" in README and "docs/figures/overview.png" in README


# --- docs/study-format.md -------------------------------------------------------------------

def study_examples():
    return [code for language, code in fenced_blocks(STUDY_FORMAT, ("toml",))]


def test_every_study_example_is_a_valid_study():
    from softparticles.plots import check_plot_section
    from softparticles.study import read_spec, sampling
    from softparticles.study.refine import Lattice

    examples = study_examples()
    assert len(examples) >= 5
    for code in examples:
        spec, _ = read_spec(tomllib.loads(code))
        check_plot_section(spec)  # a [plot] that run would accept
    first, _ = read_spec(tomllib.loads(examples[0]))
    assert sampling.n_cases(first) == 40 * 30 * 2 * 23 == 55200  # as the page says
    assert sampling.cases(first, 55199, 55200).flow.iloc[0] == "matrix"
    refine = [read_spec(tomllib.loads(code))[0] for code in examples
              if "method = \"refine\"" in code]
    lattice = Lattice(refine[0])
    assert lattice.shape == (1025, 1025) and lattice.n_slices == 2  # "like 1025 x 1025"
    prolate = read_spec(tomllib.loads(next(c for c in examples if "prolate" in c)))[0]
    assert sampling.n_cases(prolate) == 200


def test_documented_defaults_are_the_code_s():
    block = study_examples()[0]
    for section, defaults in (("integration", INTEGRATION_DEFAULTS),
                              ("classification", CLASSIFICATION_DEFAULTS)):
        documented = tomllib.loads(block)[section]
        assert documented == {k: v for k, v in defaults.items() if v is not None}, section
        for key in defaults:
            assert re.search(rf"^#? ?{key} =", block, re.M), key  # every setting shown


def test_every_study_column_is_documented_with_its_type_and_unit():
    rows = {row[0]: row for row in table_rows(STUDY_FORMAT, "| column | type | unit |")}
    for name, dtype, unit, _ in (*CASE_COLUMNS, *RATIO_COLUMNS, *SUMMARY_COLUMNS,
                                 *REFINE_COLUMNS):
        key = "`L0_11` … `L0_33`" if name.startswith("L0_") else f"`{name}`"
        assert key in rows, name
        no_unit = "\u2013"  # an en dash
        assert rows[key][1:3] == [dtype, unit or no_unit], (name, rows[key])
    assert len(rows) == len(CASE_COLUMNS) - 8 + len(RATIO_COLUMNS) + len(SUMMARY_COLUMNS) + len(
        REFINE_COLUMNS)


@pytest.mark.slow
def test_study_format_and_python_api_examples_run(in_demo_directory):
    run_examples(PYTHON_API, "docs/python-api.md", {}, shell=False)
    namespace = {}
    run_examples(STUDY_FORMAT, "docs/study-format.md", namespace, shell=False)
    assert namespace["both"]["case_id"].size == 2 * 384  # two datasets combined
    assert (in_demo_directory / "_period.png").is_file()


def test_the_spec_docstring_points_to_the_page():
    from softparticles.study import spec

    assert "docs/study-format.md" in spec.__doc__
    assert len(spec.__doc__.splitlines()) < 25  # the reference lives on the page


# --- docs/python-api.md ---------------------------------------------------------------------

def test_every_trajectory_column_is_documented():
    from softparticles import simulate

    documented = {row[0] for row in table_rows(PYTHON_API, "| column | meaning |")}
    names = {name for cell in documented for name in re.findall(r"`([A-Za-z0-9_]+)`", cell)}
    for column in simulate(0.3, t_end=0.5, n_out=2).columns:
        family = column.rsplit("_", 1)[0]  # A_12 -> A, tau_ab -> tau
        assert column in names or family in ("A", "tau", "Xi"), column
    for family in ("A_11", "tau_11", "tau_aa", "Xi_11"):
        assert family in names, family


def test_every_simulate_argument_is_documented():
    import inspect

    from softparticles import simulate

    documented = {name for row in table_rows(PYTHON_API, "| argument | meaning |")
                  for name in re.findall(r"`([A-Za-z0-9_]+)`", row[0])}
    assert set(inspect.signature(simulate).parameters) == documented


# --- docs/time-dependent-flows.md -----------------------------------------------------------

def test_every_protocol_column_and_setting_is_documented():
    for protocol in ("oscillatory", "cessation"):
        for name, *_ in (*PROTOCOL_CASE_COLUMNS[protocol], *PROTOCOL_SUMMARY_COLUMNS[protocol]):
            assert f"`{name}`" in FLOWS_DOC, (protocol, name)
        for key, value in PROTOCOL_CLASSIFICATION_DEFAULTS[protocol].items():
            found = re.findall(rf"`{key} = ([^`]+)`", FLOWS_DOC)
            assert found, (protocol, key)
            written = found[0] == "true" if isinstance(value, bool) else float(found[0])
            assert written == value, (protocol, key, found[0])


def test_the_study_format_shows_an_oscillatory_study():
    from softparticles.study import read_spec, sampling

    example = next(code for code in study_examples() if "oscillatory" in code)
    spec, _ = read_spec(tomllib.loads(example))
    assert sampling.n_cases(spec) == 31 * 41  # as the page says


# --- docs/architecture.md -------------------------------------------------------------------

PATH_PATTERN = re.compile(r"(?<![\w/.<])((?:[\w.-]+/)+[\w.-]*)")


def named_paths(text: str) -> set[str]:
    """Repository paths named in ``text``: tokens with a slash that end like a file or folder."""
    paths = set()
    for token in PATH_PATTERN.findall(text):
        token = token.rstrip(".,;:")
        if "<" in token or token.startswith(("http", "tcp", "1/")):
            continue
        if re.search(r"\.(py|toml|md|png|txt|cff)$", token) or re.search(r"\w{3}/$", token):
            paths.add(token)
    return paths


def test_every_path_on_the_architecture_page_exists():
    paths = named_paths(ARCHITECTURE)
    assert len(paths) > 40
    package = ROOT / "src" / "softparticles"
    missing = [p for p in sorted(paths) if not (ROOT / p).exists() and not (package / p).exists()]
    assert not missing, missing


def test_every_layer_module_is_on_the_architecture_page():
    package = ROOT / "src" / "softparticles"
    for path in sorted(package.rglob("*.py")):
        if path.name == "__init__.py" or "__pycache__" in path.parts:
            continue
        relative = path.relative_to(package).as_posix()
        assert path.name in ARCHITECTURE or relative in ARCHITECTURE, relative


# --- docs/performance.md --------------------------------------------------------------------

def test_performance_figures_come_from_the_latest_report():
    reports = sorted((ROOT / "benchmarks" / "results").glob("*/report.md"))
    latest = reports[-1]
    name = latest.relative_to(ROOT).as_posix()
    assert name in PERFORMANCE, f"the page must quote {name}"
    assert latest.parent.name in PERFORMANCE  # its date
    report = latest.read_text(encoding="utf-8").replace(",", "")
    prose = re.sub(r"^```.*?^```$", "", PERFORMANCE, flags=re.M | re.S)
    prose = re.sub(r"\([^)]*\.(?:md|png)\)", "", prose)  # link targets
    figures = set(re.findall(r"(?<![\w.])\d[\d,]*\.\d+|(?<![\w.])\d{1,3}(?:,\d{3})+|(?<![\w.])"
                             r"\d{3,}(?![\w,])", prose))
    assert len(figures) > 50
    missing = sorted(f for f in figures if f.replace(",", "") not in report)
    assert not missing, f"figures not in {name}: {missing}"


# --- links, citation ------------------------------------------------------------------------

def slug(heading: str) -> str:
    """The anchor GitHub gives a heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"^```.*?^```$", "", text, flags=re.M | re.S)
    return {slug(m) for m in re.findall(r"^#+ (.+)$", text, re.M)}


PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted(DOCS.glob("*.md"))]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page):
    text = page.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+://", target):
            continue
        file, _, anchor = target.partition("#")
        resolved = (page.parent / file).resolve() if file else page
        assert resolved.exists(), f"{page.name}: {target}"
        if anchor:
            assert anchor in anchors(resolved), f"{page.name}: {target}"


def test_citation_and_license_match_the_package():
    yaml = pytest.importorskip("yaml")
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert citation["version"] == __version__
    assert citation["license"] == "MIT"
    paper = citation["preferred-citation"]
    assert paper["journal"] == "Journal of Fluid Mechanics" and paper["volume"] == 687
    license_text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert license_text.startswith("MIT License") and "softparticles contributors" in license_text
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert pyproject["project"]["license"] == "MIT"
    assert pyproject["project"]["license-files"] == ["LICENSE"]
    assert pyproject["project"]["version"] == __version__
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert "## [Unreleased]" in changelog and f"## [{__version__}]" in changelog

