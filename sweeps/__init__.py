"""Sweeps: a base run and axes expanded into tasks, run on every core or a Ray cluster,
one Parquet table of results (:mod:`plantlab.sweeps.config`, :mod:`plantlab.sweeps.runner`).

The studies' grids are shipped as sweep files in ``sweeps/configs`` (:func:`shipped`).
"""

from __future__ import annotations

from pathlib import Path

from plantlab.sweeps.config import Sweep, SweepError, load
from plantlab.sweeps.runner import read_table, run_sweep

CONFIGS = Path(__file__).parent / "configs"

__all__ = ["CONFIGS", "Sweep", "SweepError", "find", "load", "read_table", "run_sweep",
           "shipped"]


def shipped() -> list[str]:
    """Names of the sweep files shipped with plantlab (``plantlab sweep NAME``)."""
    return sorted(p.stem for p in CONFIGS.glob("*.toml"))


def find(name_or_path: str) -> Path:
    """A sweep file: the path itself, or the shipped file of that name.

    Raises
    ------
    SweepError
        If it is neither.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    if (CONFIGS / f"{name_or_path}.toml").is_file():
        return CONFIGS / f"{name_or_path}.toml"
    raise SweepError(f"no sweep file {name_or_path} (shipped: {', '.join(shipped()) or 'none'})")
