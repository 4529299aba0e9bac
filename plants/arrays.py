"""What batch-first models are written with, so that one definition serves numpy batches
and CasADi symbols alike.

A model reads its state's components with :func:`components` and builds its results with
:func:`stack` and :func:`matrix`; elementary functions come from :func:`namespace`
(``numpy`` for arrays, ``casadi`` for symbols), and :func:`clip` and :func:`arcsin`, whose
names differ between the two; :func:`entry` reads a matrix's entry in either. For a numpy
state of shape ``(..., n)`` the results have shapes ``(..., n)`` and ``(..., n, m)``; for a
CasADi column ``(n, 1)`` they are a column and an ``n x m`` matrix, which an NLP solver
differentiates exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np


def is_symbolic(x: Any) -> bool:
    """Whether ``x`` is a CasADi expression (``SX``, ``MX`` or ``DM``)."""
    return type(x).__module__.startswith("casadi")


def namespace(x: Any) -> ModuleType:
    """``casadi`` for a CasADi expression, else ``numpy`` (``sin``, ``cos``, ... of both)."""
    if is_symbolic(x):
        import casadi

        return casadi
    return np


def clip(v: Any, lo: float, hi: float) -> Any:
    """``v`` clipped to ``[lo, hi]`` (``numpy.clip``; ``fmin(fmax)`` for CasADi)."""
    if is_symbolic(v):
        import casadi

        return casadi.fmin(casadi.fmax(v, lo), hi)
    return np.clip(v, lo, hi)


def arcsin(v: Any) -> Any:
    """``numpy.arcsin`` (``casadi.asin`` for CasADi)."""
    if is_symbolic(v):
        import casadi

        return casadi.asin(v)
    return np.arcsin(v)


def entry(m: Any, i: int, j: int) -> Any:
    """Entry ``(i, j)`` of a matrix built by :func:`matrix`: ``m[..., i, j]`` of a numpy
    batch, ``m[i, j]`` of a CasADi matrix."""
    return m[i, j] if is_symbolic(m) else m[..., i, j]


def components(x: Any, n: int) -> list[Any]:
    """The ``n`` components of a state along its last axis (a CasADi column's entries)."""
    if is_symbolic(x):
        return [x[i] for i in range(n)]
    x = np.asarray(x, dtype=float)
    return [x[..., i] for i in range(n)]


def stack(parts: Sequence[Any], like: Any) -> Any:
    """The components ``parts`` as one state: ``(..., len)`` for numpy (scalars broadcast
    to the batch of ``like``), a column for CasADi."""
    if is_symbolic(like):
        import casadi

        return casadi.vertcat(*parts)
    shape = np.shape(like)[:-1]
    out = np.empty(shape + (len(parts),))
    for i, part in enumerate(parts):
        out[..., i] = part
    return out


def matrix(rows: Sequence[Sequence[Any]], like: Any) -> Any:
    """The matrix of entries ``rows[i][j]``: ``(..., len(rows), len(rows[0]))`` for numpy
    (scalars broadcast to the batch of ``like``), an ``n x m`` matrix for CasADi."""
    if is_symbolic(like):
        import casadi

        return casadi.vertcat(*[casadi.horzcat(*row) for row in rows])
    shape = np.shape(like)[:-1]
    out = np.empty(shape + (len(rows), len(rows[0])))
    for i, row in enumerate(rows):
        for j, entry in enumerate(row):
            out[..., i, j] = entry
    return out
