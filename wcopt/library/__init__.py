"""The signal library that model files use: pitch manoeuvres, Dryden turbulence, symbolic helpers."""

#: Nothing is imported here: import each module of the layer by its name.
__all__: list[str] = []
