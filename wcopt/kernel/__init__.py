"""The simulation kernel of nonlinear models: casadi -> numba code, SIMD lanes, vector libm, counter-based noise."""
