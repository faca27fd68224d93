"""Progress of a study run on stderr: a bar, plain lines in a log file, or nothing.

* In a terminal: a tqdm bar; in a Jupyter notebook: its widget bar (``tqdm.auto``).
* Elsewhere (stderr redirected to a file, a batch job): one plain line every
  :data:`LINE_INTERVAL` seconds, and one at the end, instead of a bar redrawn with carriage
  returns.

The rate and the time left are measured from the end of the first chunk, whose time includes
compiling the kernels (see :mod:`softparticles.compilation`): the runners say what is
compiling before that chunk starts (:func:`compile_notice`).
"""

from __future__ import annotations

import sys
import time

from .. import compilation
from ..codes import PROTOCOL_LABELS, model_code
from ..settings import STEPPER_LABELS, stepper_of
from .schema import protocol_of

#: Seconds between two plain progress lines (when stderr is not a terminal).
LINE_INTERVAL = 10.0


def format_duration(seconds: float) -> str:
    """``'42 s'``, ``'12 min'``, ``'3.2 h'`` or ``'4.5 days'``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    if seconds < 48 * 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def in_notebook() -> bool:
    """Whether this process is a Jupyter kernel (where tqdm.auto draws a widget)."""
    return "ipykernel" in sys.modules


class Progress:
    """Cases done out of ``total``, reported as :data:`mode` says.

    Parameters
    ----------
    total, done : int
        Cases of the run, and those already on disk when it starts.
    desc : str
        What is running (the study's name).
    enabled : bool
        False: report nothing (``progress=False``).
    stream : file, optional
        Where to report (stderr by default).
    clock : callable, optional
        Seconds, monotonic (``time.monotonic`` by default; tests pass their own).
    """

    def __init__(self, total: int, done: int, desc: str, enabled: bool = True, stream=None,
                 clock=None):
        self.total, self.done, self.desc = int(total), int(done), desc
        self.stream = sys.stderr if stream is None else stream
        self.clock = time.monotonic if clock is None else clock
        self.started = self.clock()
        self._measured_from = None  # (time, cases done) at the end of the first chunk
        self._last_line = None
        if not enabled:
            self.mode = "off"
        elif in_notebook():
            self.mode = "notebook"
        elif _isatty(self.stream):
            self.mode = "bar"
        else:
            self.mode = "lines"
        self._bar = None
        if self.mode in ("bar", "notebook"):
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, unit=" cases", desc=desc,
                             dynamic_ncols=True, file=None if self.mode == "notebook"
                             else self.stream)

    def note(self, message: str) -> None:
        """A line of its own (above the bar), e.g. what is compiling."""
        if self.mode == "off":
            return
        text = f"{self.desc}: {message}"
        if self._bar is not None:
            self._bar.write(text, file=None if self.mode == "notebook" else self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def update(self, cases: int) -> None:
        """``cases`` more are done (a chunk finished)."""
        self.done += int(cases)
        now = self.clock()
        first = self._measured_from is None
        if first:
            self._measured_from = (now, self.done)
        if self._bar is not None:
            self._bar.update(cases)
            if first:  # start rate and time left now: the first chunk included compiling
                self._bar.reset(total=self.total)
                self._bar.initial = self._bar.n = self._bar.last_print_n = self.done
                self._bar.refresh()
        elif self.mode == "lines" and (first or now - self._last_line >= LINE_INTERVAL
                                       or self.done == self.total):
            self._line(now)

    def rate(self, now: float | None = None) -> float | None:
        """Cases per second since the first chunk finished (None before two chunks)."""
        if self._measured_from is None:
            return None
        now = self.clock() if now is None else now
        since, at = self._measured_from
        if now <= since or self.done == at:
            return None
        return (self.done - at) / (now - since)

    def status(self, now: float | None = None) -> str:
        """``'name: 1,234 of 20,000 cases (6 %), 150 cases/s, about 2 min left'``."""
        percent = 100.0 * self.done / self.total if self.total else 100.0
        text = f"{self.desc}: {self.done:,} of {self.total:,} cases ({percent:.0f} %)"
        rate = self.rate(now)
        if rate:
            text += (f", {rate:,.3g} cases/s, about "
                     f"{format_duration((self.total - self.done) / rate)} left")
        return text

    def _line(self, now: float) -> None:
        self._last_line = now
        print(self.status(now), file=self.stream, flush=True)

    def close(self) -> None:
        """Finish the bar, or print the last line."""
        if self._bar is not None:
            self._bar.close()
        elif self.mode == "lines" and self._last_line is not None:
            now = self.clock()
            if self._last_line != now:
                self._line(now)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _isatty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def compile_notice(spec: dict, cases) -> str | None:
    """What the first chunk (``cases``) will compile, as a sentence; None if nothing.

    Only for the batch kernel: :func:`softparticles.study.evaluate.evaluate_chunk`. The
    steppers are those its cases take (``integration.method``, ``stiff_below_G``).
    """
    integration = spec["integration"]
    names = sorted(set(stepper_of(cases["G"].to_numpy(), integration["method"],
                                  integration["stiff_below_G"])))
    dim = spec["study"]["dim"]
    model = model_code(dim, protocol=PROTOCOL_LABELS.index(protocol_of(spec)))
    compiling = [name for name in names
                 if compilation.batch_kernel_state(model, STEPPER_LABELS.index(name))
                 == "compile"]
    if not compiling:
        return None
    return compilation.compiling_message(f"{dim}-D study kernel", compiling)
