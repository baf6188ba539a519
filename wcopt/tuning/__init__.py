"""Tuning the evaluation: worst-case detection times, the margin-time front, minimum detectable amplitudes."""

__all__: list = []
