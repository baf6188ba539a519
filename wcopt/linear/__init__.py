"""Linear analysis: LTI algebra, the plant and its filter bank, linear simulation, signatures, proofs."""

#: Nothing is imported here: import each module of the layer by its name.
__all__: list[str] = []
