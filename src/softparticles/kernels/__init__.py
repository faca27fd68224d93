"""Numba kernels: no Python objects, no allocation in hot loops, status codes not exceptions.

Layers, each importing only those below it:

* ``drivers``: what Python calls. ``loop`` is the one step loop, specialised per stepper,
  observer and model variant; ``batch`` runs a chunk of study cases in a ``prange`` loop;
  ``trajectory`` samples one trajectory for ``simulate``.
* ``analysis``: observers of the step loop (``observer`` is their interface): ``online``, the
  studies' analysis (signals, events, windows, early stopping, ``classify``), and ``sampler``,
  ``simulate``'s output rows; ``tracking`` (axis labels) and ``events`` (event location).
* ``ode``: the steppers behind one interface (``registry``): ``dopri5``, ``dop853``, ``rodas4``,
  their shared step control (``control``) and dense-output form (``dense``).
* ``model``: the particle. ``layout`` (state and workspace), ``params`` (the packed parameter
  vector), ``flow`` (the far field ``L0(t)``), ``materials`` (the constitutive laws: neo-Hookean,
  Gent), ``polarization`` (3.19)/(3.20) with the particle's viscosity ratio, ``rhs`` (the
  right-hand side), ``limits`` (where the model stops: the extensibility limit, a singular
  polarization), ``initial`` (initial states), ``observables`` (rheology and shape from a
  state).
* ``math``: Carlson's integrals, the shape tensors P and R, small linear algebra.

Compile-time choices (the dimension, shape tensors, material and flow protocol of the model
variant, ``codes.model_code``; the stepper; the observer) are literal arguments, so each kernel
compiles only the code it runs (``_jit.specialise_on_literal``).
"""
