"""The interface between the one step loop (:mod:`..drivers.loop`) and what watches it.

An observer is a module of this package listed in :data:`OBSERVERS`, with three kernels that
take the model variant's parts ``(dim, material, protocol)`` as compile-time constants:

* ``start(dim, material, protocol, params, ws, settings, t_end, y, f, obs)``: at t = 0, right
  after the right-hand side at the initial state (``ws`` holds its decomposition);
* ``step(dim, material, protocol, model, stepper, params, ws, sws, settings, t, t_new, h, last,
  y, y_new, f_new, dense, counts, obs) -> action``: after each accepted step from ``(t, y)`` to
  ``(t_new, y_new)``, with the step's continuous extension in ``dense`` (raise it to full order
  with ``ode.registry.extend_dense``); returns one of :data:`CONTINUE`, :data:`RETRY` (redo the
  step at half its size) or :data:`STOP` (end the integration here);
* ``finish(dim, material, protocol, stepper, status, t, y, settings, counts, obs)``: at the end,
  with the final status.

``obs`` is the observer's own tuple of arrays; ``settings`` the case's settings vector. A
studies' observer (:data:`STUDY_OBSERVER`) also has ``new_state(n)``, which allocates the first
member of ``obs`` (the per-case kernel passes ``(state, float_row, int_row)``), the slots
``STATE_FRAME`` and ``STATE_LOG_AXES`` of that state where the kernel writes the case's
initial frame and log squared axes, and the names of its output row (``FLOAT_FIELDS``,
``INT_FIELDS``) and of its settings (``SETTINGS``).
"""

from __future__ import annotations

CONTINUE, RETRY, STOP = 0, 1, 2

#: Observer modules, by code: simulate's sampler, and the studies' analysis of each protocol.
OBSERVERS = ("sampler", "online", "oscillatory", "recovery")
OBSERVER_SAMPLER, OBSERVER_ONLINE, OBSERVER_OSCILLATORY, OBSERVER_RECOVERY = range(4)
#: The studies' observer of each flow protocol, by label (``codes.PROTOCOL``).
STUDY_OBSERVER = {"steady": OBSERVER_ONLINE, "oscillatory": OBSERVER_OSCILLATORY,
                  "cessation": OBSERVER_RECOVERY}
