"""Markdown pipe tables for the tables an experiment's docs show (``Experiment.tables``)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]],
                   caption: str | None = None) -> str:
    """A pipe table (cells as ``str``, ``|`` escaped), after its one-line caption."""
    def line(cells: Sequence[Any]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    lines = [caption, ""] if caption else []
    lines += [line(header), "|" + "---|" * len(header), *(line(row) for row in rows)]
    return "\n".join(lines) + "\n"


def record(folder: Path) -> dict[str, Any]:
    """A finished run's ``metrics.json`` record."""
    return json.loads((Path(folder) / "metrics.json").read_text())


def number(value: float | None, fmt: str = ".2f") -> str:
    """``value`` formatted, ``-`` for none."""
    return "-" if value is None else format(value, fmt)


def versus(ours: float | None, document: float | None, fmt: str = ".2f") -> str:
    """``ours (+x.x%)`` against the document's number (``-`` for none)."""
    if ours is None:
        return "-"
    if not document:
        return format(ours, fmt)
    return f"{ours:{fmt}} ({100.0 * (ours - document) / abs(document):+.1f}%)"


def tables_markdown(blocks: dict[str, str]) -> str:
    """An experiment's ``tables.md``: its blocks in order, each after its doc marker's key."""
    return "\n".join(f"<!-- {key} -->\n{text}" for key, text in blocks.items())
