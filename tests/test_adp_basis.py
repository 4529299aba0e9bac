"""Shared ADP pieces: quadratic basis, weight maps, least squares, RLS."""

from __future__ import annotations

import numpy as np
import pytest

from plantlab.controllers.adp.basis import (
    ADPError,
    IterateHistory,
    RecursiveLeastSquares,
    least_squares,
    quadratic_basis,
    symmetric_from_weights,
    weights_from_symmetric,
)


def test_quadratic_basis_reproduces_quadratic_forms():
    rng = np.random.default_rng(0)
    for n in (1, 2, 4):
        a = rng.normal(size=(n, n))
        p = a + a.T
        x = rng.normal(size=(5, n))
        w = weights_from_symmetric(p)
        np.testing.assert_allclose(quadratic_basis(x) @ w, np.einsum("ki,ij,kj->k", x, p, x))
        np.testing.assert_allclose(symmetric_from_weights(w, n), p)


def test_least_squares_refuses_unexciting_data():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(30, 3))
    w = rng.normal(size=6)
    np.testing.assert_allclose(least_squares(quadratic_basis(x), quadratic_basis(x) @ w), w)
    collinear = np.outer(rng.normal(size=30), [1.0, 2.0, 3.0])  # one direction only
    with pytest.raises(ADPError, match="probing noise"):
        least_squares(quadratic_basis(collinear), np.zeros(30))
    with pytest.raises(ADPError, match="at least"):
        least_squares(quadratic_basis(x[:3]), np.zeros(3))


def test_rls_converges_to_least_squares():
    rng = np.random.default_rng(2)
    phi = rng.normal(size=(200, 4))
    y = phi @ np.array([1.0, -2.0, 0.5, 3.0]) + 0.01 * rng.normal(size=200)
    rls = RecursiveLeastSquares(4)
    for row, target in zip(phi, y, strict=True):
        rls.update(row, target)
    np.testing.assert_allclose(rls.w, np.linalg.lstsq(phi, y, rcond=None)[0], atol=1e-6)


def test_history_relative_errors():
    h = IterateHistory()
    ref = np.eye(2)
    h.append(np.zeros((2, 2)), 1.0)
    h.append(ref, 0.0)
    np.testing.assert_allclose(h.relative_errors(ref), [1.0, 0.0])
