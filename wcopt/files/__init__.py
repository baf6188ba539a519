"""Files wcopt writes and reads: thresholds.yaml and its schemas, run records, output folders, untrusted input."""
