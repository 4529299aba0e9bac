"""Errors for bad identification input."""


class IdentificationError(ValueError):
    """Bad data, lags, scaling or model files (too short, NaN, mismatched shapes)."""
