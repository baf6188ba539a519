"""The simulation kernel of nonlinear models: casadi -> numba code, SIMD lanes, vector libm, counter-based noise."""

#: Nothing is imported here: import each module of the layer by its name.
__all__: list[str] = []
