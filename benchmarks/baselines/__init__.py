"""Benchmark-only copies of code the product no longer uses, kept to measure against in the same
run. Nothing under ``planner/`` or a test's assertion may import these."""
