"""Files wcopt writes and reads: thresholds.yaml and its schemas, run records, output folders, untrusted input."""

#: Nothing is imported here: import each module of the layer by its name.
__all__: list[str] = []
