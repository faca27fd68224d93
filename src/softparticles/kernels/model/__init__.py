"""The particle: state, parameters, far field, materials, polarization, right-hand side, limits."""
