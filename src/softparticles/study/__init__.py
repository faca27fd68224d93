"""Parameter studies: a TOML spec in, a Parquet dataset out.

* :mod:`.spec` -- the study file format: parse, validate, defaults, canonical JSON and hash;
* :mod:`.sampling` -- the cases of chunk k (grid, random, Sobol'), never all cases at once;
* :mod:`.refine` -- adaptive refinement of regime boundaries, level by level;
* :mod:`.schema` -- the columns of the output, with types, units and descriptions;
* :mod:`.evaluate` -- one chunk's cases through the batch kernel (the seam to the kernels);
* :mod:`.sink` -- atomic part files with checksums, manifest, resume/overwrite, reading
  back (:func:`load`, :func:`info`);
* :mod:`.verify` -- checking a dataset file by file (:func:`verify`);
* :mod:`.plan` -- a run planned without running it (:func:`dry_run`);
* :mod:`.progress` -- progress bars and lines, and what is compiling.

The chunks are run by a backend (:mod:`softparticles.backends`, the layer above this one);
:func:`softparticles.run_study` (:mod:`softparticles.workflow`) picks the backend and draws
the ``[plot]``. Nothing here compiles numba code: only :func:`.evaluate.evaluate_chunk` does.
"""

from __future__ import annotations

from .plan import RunPlan, dry_run
from .sink import info, load
from .spec import read_spec, resolve_output
from .verify import Verification, verify

__all__ = ["RunPlan", "Verification", "dry_run", "info", "load", "read_spec", "resolve_output",
           "verify"]
