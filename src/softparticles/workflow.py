"""Running a study end to end: the backend that runs its chunks, then its ``[plot]``.

This sits above the study engine (:mod:`softparticles.study`), its backends
(:mod:`softparticles.backends`) and the plots (:mod:`softparticles.plots`), which know nothing
of each other's callers.
"""

from __future__ import annotations

from pathlib import Path

from .backends.dask import run_dask
from .backends.local import run_local
from .plots import save_study_plot
from .study.spec import read_spec, resolve_output

__all__ = ["run_study"]


def run_study(spec, out=None, threads=None, overwrite=False, progress=True,
              scheduler=None) -> Path:
    """Run a parameter study in this process and return its output directory.

    Parameters
    ----------
    spec : str, os.PathLike or dict
        Path of a TOML study file, or the same content as a dict (format:
        ``docs/study-format.md``).
    out : str or os.PathLike, optional
        Output directory; ``study.output`` of the spec (relative to the current directory) by
        default.
    threads : int, optional
        numba threads (1 .. ``numba.config.NUMBA_NUM_THREADS``); numba's current setting by
        default. Results do not depend on it.
    overwrite : bool
        Replace a study already in ``out`` (its part files are deleted first). Without it, a
        directory holding the same study is resumed and one holding another study is refused.
    progress : bool
        Show a progress bar (cases done, cases/s, time left) on stderr.
    scheduler : str, distributed.Client or cluster, optional
        Run the chunks on a Dask cluster (:func:`softparticles.backends.dask.run_dask`,
        ``docs/distributed.md``): ``"tcp://HOST:8786"``, ``"local:N"``, a cluster object or a
        Client. This process still writes the part files; ``threads`` is then per chunk on a
        worker.

    Returns
    -------
    pathlib.Path
        The absolute output directory; read it with :func:`softparticles.load`. With a
        ``[plot]`` section, the phase diagram is drawn there too (default ``_phase.png``).

    Raises
    ------
    ValueError
        Before any work, for an invalid spec (the message starts with the dotted field name),
        bad ``threads``, or an output directory holding another study.
    ConnectionError
        The scheduler did not answer (nothing written).
    KeyboardInterrupt
        On Ctrl-C, after the finished chunks are safely on disk; rerun to resume.
    """
    spec, spec_text = read_spec(spec)
    options = {"spec_text": spec_text, "threads": threads, "overwrite": overwrite,
               "progress": progress}
    if scheduler is None:
        out = run_local(spec, resolve_output(spec, out), **options)
    else:
        out = run_dask(spec, resolve_output(spec, out), scheduler=scheduler, **options)
    if spec["plot"] is not None:
        save_study_plot(out, spec["plot"])
    return out
