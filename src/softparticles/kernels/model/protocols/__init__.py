"""Flow protocols: the time dependence ``g(t)`` of the far field ``L0(t) = g(t) L_hat``.

Each protocol is a module of this package named after its label in ``codes.PROTOCOL``, with

* ``rate(t, params)``: ``g(t)``, the applied rate in units of the rate amplitude;
* ``rate_derivative(t, params)``: ``dg/dt`` inside a phase (the non-autonomous term of the
  Rosenbrock stepper);
* ``strain(t, params)``: the applied strain ``int_0^t g dt'`` (of ``L_hat``'s shear);
* ``breakpoint(k, params)``: the time of the k-th breakpoint (k = 1, 2, ...), ``inf`` when
  there is none. ``g`` is smooth between breakpoints; the step loop ends a step on each, so
  that no step straddles a jump of ``g`` and an oscillatory response is sampled at the same
  phases in every cycle;
* ``max_step(params)``: the largest step that resolves the forcing (``inf`` for a constant g);
* ``TIME_DEPENDENT``: whether ``g`` varies inside a phase;
* ``PHASES``: the labels of the autonomous protocols the step loop integrates before and
  after the first breakpoint, or ``()`` to integrate the protocol itself throughout.
  Cessation is ``("steady", "rest")``: a jump of ``g`` at ``t_off`` is then two smooth
  problems, and the stages of a step that ends at ``t_off`` see the rate before it.

The kernels are inlined and read their parameters (``omega``, ``t_off``) from the case's
parameter vector (:mod:`..params`); ``..flow`` compiles only the protocol it is given.
"""
