"""Helpers shared by the benchmark scripts: number formatting, Markdown tables, machine facts.

Nothing here imports the package's kernels, so a report can still be written (with the failed
sections named) when a kernel module does not import.
"""

from __future__ import annotations

import datetime
import importlib
import math
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import scipy

ROOT = Path(__file__).resolve().parents[1]
OUTPUT_DIR = ROOT / "benchmarks" / "output"


def _sig(x, digits=3):
    """``x`` to ``digits`` significant digits, without exponent for ordinary magnitudes."""
    if x == 0.0 or not math.isfinite(x):
        return f"{x:g}"
    if 1e-3 <= abs(x) < 1e6:
        decimals = max(0, digits - 1 - math.floor(math.log10(abs(x))))
        return f"{x:.{decimals}f}"
    return f"{x:.{digits - 1}e}"


sig = _sig


def spread(values, scale=1.0, digits=3):
    """Format ``median [min, max]`` of repeated measurements, multiplied by ``scale``.

    Parameters
    ----------
    values : sequence of float
        Repeated measurements.
    scale : float
        Unit conversion applied before formatting.
    digits : int
        Significant digits.

    Returns
    -------
    str
    """
    v = np.asarray(values, dtype=float) * scale
    med = _sig(float(np.median(v)), digits)
    if v.size == 1:
        return med
    return f"{med} [{_sig(float(v.min()), digits)}, {_sig(float(v.max()), digits)}]"


def time_min(func, repeat):
    """Smallest wall time of ``repeat`` calls of ``func`` (at least one) and its last result."""
    best, result = math.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        result = func()
        best = min(best, time.perf_counter() - t0)
    return best, result


def table(header, rows):
    """Format a Markdown table from a header tuple and rows of cells."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def load_average():
    """Return the 1-minute load average (NaN where the OS does not provide it)."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan


def cpu_info():
    """CPU facts from ``/proc/cpuinfo``: model, family, model number, clock, flags, cores.

    Returns
    -------
    dict
        ``model`` (str), ``family``, ``model_number`` (str or None), ``mhz`` (float or NaN,
        the clock the kernel reports, which in a virtual machine is the nominal one),
        ``flags`` (set of str), ``cores`` (usable by this process).
    """
    info = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            info.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    try:
        mhz = float(info.get("cpu MHz", "nan"))
    except ValueError:
        mhz = math.nan
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "model": info.get("model name", platform.processor() or "unknown CPU"),
        "family": info.get("cpu family"),
        "model_number": info.get("model"),
        "mhz": mhz,
        "flags": set(info.get("flags", "").split()),
        "cores": cores,
    }


def machine_line(load_start, load_end=None):
    """CPU model, cores, clock, library versions, date and load averages of this run."""
    cpu = cpu_info()
    model = cpu["model"]
    if cpu["family"] is not None and cpu["model_number"] is not None:
        model += f" (family {cpu['family']}, model {cpu['model_number']})"
    clock = f", {cpu['mhz']:.0f} MHz" if math.isfinite(cpu["mhz"]) else ""
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    end = load_average() if load_end is None else load_end
    return (f"Machine: {model}, {cpu['cores']} cores{clock}; Python {platform.python_version()}, "
            f"numba {numba.__version__}, numpy {np.__version__}, scipy {scipy.__version__}; "
            f"{now}; 1-min load average {load_start:.2f} at the start, {end:.2f} "
            "at the end (the benchmark itself adds about 1)")


def git_state():
    """Commit of the work tree and whether ``src/`` has uncommitted changes (or None)."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                                capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return f"{commit}" + (" with uncommitted changes in src/" if dirty else "")


def peak_rss_mb():
    """Peak resident set size of this process in MiB.

    ``VmHWM`` from ``/proc/self/status`` where it exists: it belongs to the current address
    space, whereas ``getrusage``'s ``ru_maxrss`` survives ``exec`` and so can report the
    parent's size in a freshly started child. ``ru_maxrss`` (KiB on Linux) elsewhere.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def load_naive():
    """Import ``tests/naive.py`` (the plain numpy/scipy reference implementation)."""
    tests_dir = str(ROOT / "tests")
    if tests_dir not in sys.path:
        sys.path.insert(0, tests_dir)
    return importlib.import_module("naive")
