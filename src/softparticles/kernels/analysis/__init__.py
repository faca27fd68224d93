"""Observers of the step loop: the studies' online analysis, simulate's sampler, labels, events."""
