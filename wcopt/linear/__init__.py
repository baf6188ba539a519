"""Linear analysis: LTI algebra, the plant and its filter bank, linear simulation, signatures, proofs."""
