"""The per-thread CPU clock the step loop reads for its CPU-time budget."""

import time

import pytest
from numba import njit

from softparticles.kernels.drivers.clock import HAS_THREAD_CLOCK, thread_cpu_ns

pytestmark = pytest.mark.skipif(not HAS_THREAD_CLOCK, reason="no per-thread CPU clock")


@njit
def _read():
    return thread_cpu_ns()


@njit
def _spin(n):
    x = 0.0
    for i in range(n):
        x += 1.0 / (i + 1.0)
    return x


def test_the_compiled_clock_reads_the_thread_cpu_time_that_python_reads():
    _read()  # compile
    before = time.thread_time_ns()
    first = _read()
    _spin(20_000_000)
    second = _read()
    after = time.thread_time_ns()
    assert before <= first <= second <= after
    assert second - first > 1_000_000  # the spin took CPU time (> 1 ms)


def test_the_clock_does_not_advance_while_the_thread_sleeps():
    _read()
    first = _read()
    time.sleep(0.2)
    second = _read()
    assert second - first < 50_000_000  # CPU time, not the wall clock
