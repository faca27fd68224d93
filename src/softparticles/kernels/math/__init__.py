"""Carlson's integrals, the shape tensors P and R, small linear algebra."""
