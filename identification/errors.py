"""Errors for bad identification input."""

from plantlab.errors import PlantlabError


class IdentificationError(PlantlabError):
    """Bad data, lags, scaling or model files (too short, NaN, mismatched shapes)."""
