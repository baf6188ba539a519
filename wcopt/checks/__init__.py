"""Checks on a finished run: validation with fresh noise, and the CI gate on margin regressions."""
