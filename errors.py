"""The base class of every error that means bad input from the user."""

from __future__ import annotations


class PlantlabError(ValueError):
    """Bad input: an unknown name, a wrong shape, a non-finite value, an unusable file.

    The command line reports these with exit code 2 and a one-line reason; any other
    exception is a bug (exit code 1 with its traceback).
    """
