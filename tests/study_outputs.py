"""Run the scripts of ``studies/`` and look at what they draw: figures, pixels, colours."""

import contextlib
import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.image import imread

STUDIES = Path(__file__).resolve().parents[1] / "studies"


@dataclass
class StudyRun:
    """Where a study script wrote, and every matplotlib Figure it saved, by file name."""

    out: Path
    figures: dict = field(default_factory=dict)


def load_study(name):
    """The script ``studies/<name>.py`` as a module (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(f"study_{name}", STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@contextlib.contextmanager
def recorded_figures():
    """Collect every Figure saved inside the block, by file name (the scripts close them)."""
    figures = {}
    original = Figure.savefig

    def recording(fig, fname, *args, **kwargs):
        figures[Path(fname).name] = fig
        return original(fig, fname, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Figure, "savefig", recording)
        yield figures


def run_study_script(name, out, *args):
    """Run a study script into ``out`` and return its :class:`StudyRun`."""
    main = load_study(name).main
    with recorded_figures() as figures:
        assert main([*args, "--out", str(out)]) == 0
    return StudyRun(Path(out), figures)


def pixels(png):
    """RGB pixels of a PNG in [0, 1], shape (height, width, 3)."""
    return imread(png)[..., :3]


def assert_not_blank(png, min_colours=3):
    """A picture, not an empty canvas: varied pixels, several colours, a good share inked."""
    rgb = pixels(png)
    assert rgb.std() > 0.05, png
    inked = np.any(rgb < 0.9, axis=-1).mean()
    assert inked > 0.02, (png, inked)
    bytes_ = (rgb * 255).round().astype(np.int32)
    colours = np.unique(bytes_[..., 0] << 16 | bytes_[..., 1] << 8 | bytes_[..., 2])
    assert len(colours) >= min_colours, (png, len(colours))


def colour_at(png, fig, ax, x, y):
    """RGB of the saved ``png`` at the data point (x, y) of ``ax`` in ``fig``.

    The saved image may have another dpi than the figure: display coordinates are scaled by
    the ratio of the image width to the figure's width in display units.
    """
    rgb = pixels(png)
    height, width = rgb.shape[:2]
    scale = width / (fig.get_figwidth() * fig.dpi)
    px, py = ax.transData.transform((x, y)) * scale
    return rgb[round(height - py), round(px)]


def has_colour(rgb, colour, tol=0.02):
    """Whether one pixel's RGB is ``colour`` (any matplotlib colour spec) within ``tol``."""
    return bool(np.all(np.abs(np.asarray(rgb) - np.asarray(to_rgb(colour))) <= tol))


def legend_labels(legend):
    """Texts of a legend's entries."""
    return [text.get_text() for text in legend.get_texts()]


def legend_counts(legend):
    """``{"tumbling": 37, ...}`` from a regime legend's entries ``"tumbling (37)"``."""
    counts = {}
    for text in legend_labels(legend):
        name, _, number = text.rpartition(" (")
        counts[name] = int(number.rstrip(")"))
    return counts
