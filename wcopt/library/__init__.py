"""The signal library that model files use: pitch manoeuvres, Dryden turbulence, symbolic helpers."""
