"""Optimizer methods written in wcopt itself (batched: many points per call of the objective)."""

#: Nothing is imported here: import each module of the layer by its name.
__all__: list[str] = []
