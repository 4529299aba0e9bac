"""Progress bars that stay on a terminal and stay out of logs."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from tqdm.auto import tqdm


def progress(iterable: Iterable[Any] | None = None, enabled: bool = True, **options: Any) -> tqdm:
    """A ``tqdm`` bar over ``iterable``, shown only when ``enabled`` and the output is a
    terminal (``disable=None``: tqdm stays silent when stderr is not a TTY, so logs and
    CI output are not flooded)."""
    return tqdm(iterable, disable=None if enabled else True, **options)
