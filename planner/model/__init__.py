"""Layer 1, the model: geometry, the workspace and cell data, errors with named codes, conventions.

Imports nothing of ``planner`` outside this package; every other layer builds on it.
"""
