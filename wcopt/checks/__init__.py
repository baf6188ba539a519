"""Checks on a finished run: validation with fresh noise, and the CI gate on margin regressions."""

#: Nothing is imported here: import each module of the layer by its name.
__all__: list[str] = []
