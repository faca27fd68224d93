"""The steppers, their shared step control and dense output, and their registry."""
