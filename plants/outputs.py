"""Output folders and files: checked before any work starts, complete or absent after it."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from plantlab.plants.errors import PlantError


def check_output_dir(out: str | Path) -> Path:
    """``out`` as a folder that can be created or written.

    Raises
    ------
    PlantError
        If ``out`` is a file, lies under a file, or cannot be written (permissions).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise PlantError(f"output folder {out} is a file")
    existing = next(p for p in (out, *out.parents) if p.exists())
    if not existing.is_dir():
        raise PlantError(f"output folder {out} lies under the file {existing}")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise PlantError(f"output folder {out} cannot be written ({existing}: permission "
                         "denied)")
    return out


def check_output_file(path: str | Path, suffix: str | None = None) -> Path:
    """``path`` as a file that can be written (its folder checked by
    :func:`check_output_dir`), with ``suffix`` if given.

    Raises
    ------
    PlantError
        If ``path`` is a folder, has another suffix, or its folder cannot be written.
    """
    path = Path(path)
    if suffix is not None and path.suffix.lower() != suffix:
        raise PlantError(f"{path} must end in {suffix}")
    if path.is_dir():
        raise PlantError(f"output file {path} is a folder")
    check_output_dir(path.parent)
    return path


@contextlib.contextmanager
def staged_output(out: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``out``; on success move its files into ``out``.

    ``out`` is checked first (:func:`check_output_dir`). If the body raises, the
    temporary folder is removed and ``out`` is left as it was.
    """
    out = check_output_dir(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.staging-"))
    try:
        yield tmp
        out.mkdir(parents=True, exist_ok=True)
        for item in sorted(tmp.iterdir()):
            os.replace(item, out / item.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
