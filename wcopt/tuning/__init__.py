"""Tuning the evaluation: detection times, margins against them, the smallest faults each residual detects."""

__all__: list = []
