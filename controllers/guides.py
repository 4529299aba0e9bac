"""Guide functions ``xi(x, theta)`` for the GPMN law (SPEC §2, the document's eq. 21)."""

from __future__ import annotations

import itertools
from math import factorial

import numpy as np

from plantlab.controllers.base import ControllerError


class BernsteinGuide:
    """Bernstein-type polynomial guide of order ``k`` in ``n`` states, one per input.

    The basis has one term per exponent tuple ``(a_1, ..., a_n, c)`` with
    ``a_1 + ... + a_n + c = k``:

        ``b_a(x) = k! / (a_1! ... a_n! c!) x_1^a_1 ... x_n^a_n (1 - x_1 - ... - x_n)^c``,

    i.e. the terms of the multinomial expansion of ``(x_1 + ... + x_n + (1 - sum x))^k = 1``,
    so the basis is a partition of unity. For two states this is the SPEC's printed form:
    order 1 ``th00 (1 - x1 - x2) + th10 x1 + th01 x2``; order 2 ``th00 (1-x1-x2)^2
    + 2 th01 x2 (1-x1-x2) + 2 th10 x1 (1-x1-x2) + 2 th11 x1 x2 + th02 x2^2 + th20 x1^2``
    (the printed 2s are the multinomial coefficients ``2!/(1! 1!)``). Terms are ordered by
    total degree of ``x`` then descending lexicographically (``00, 10, 01, 20, 11, 02`` for
    two states); :attr:`exponents` lists them. ``xi_j = theta[j] . basis(x)`` with
    ``theta`` of shape ``(m, n_terms)`` flattened row-major.

    Note ``xi(0) = theta[:, 0]`` (only the term ``(1 - sum x)^k`` is nonzero at the origin),
    not 0: the document's Proposition III assumes ``xi(0) = 0``, its examples use this basis
    as printed; ``vanish_at_origin`` fixes ``theta[:, 0] = 0`` through :attr:`bounds`.

    Parameters
    ----------
    n_states : int
        Number of states ``n``.
    order : int
        Polynomial order ``k >= 0``.
    m_inputs : int
        Number of inputs ``m``.
    bound : float
        Box bound ``|theta_i| <= bound`` for the optimiser (SPEC §2: 300 worked).
    vanish_at_origin : bool
        Bound the origin terms ``theta[:, 0]`` to 0, so that ``xi(0) = 0``.
    """

    def __init__(self, n_states: int, order: int, m_inputs: int = 1, bound: float = 300.0,
                 vanish_at_origin: bool = False) -> None:
        if n_states < 1 or order < 0 or m_inputs < 1:
            raise ControllerError(
                f"need n_states >= 1, order >= 0, m_inputs >= 1; got {n_states}, {order}, "
                f"{m_inputs}"
            )
        if not (np.isfinite(bound) and bound > 0):
            raise ControllerError(f"bound must be positive and finite, got {bound}")
        self.n_states, self.order, self.m_inputs = int(n_states), int(order), int(m_inputs)
        self.bound = float(bound)
        self.vanish_at_origin = bool(vanish_at_origin)
        exps = [
            e
            for degree in range(order + 1)
            for e in sorted(
                (t for t in itertools.product(range(degree + 1), repeat=n_states)
                 if sum(t) == degree),
                reverse=True,
            )
        ]
        self.exponents = np.array(exps, dtype=int).reshape(len(exps), n_states)
        rest = order - self.exponents.sum(axis=1)
        self._rest = rest
        # order 1: each term is one coordinate of z = [x, 1 - sum(x)]
        self._linear_index = np.where(rest == 1, n_states, np.argmax(self.exponents, axis=1))
        self.coefficients = np.array(
            [factorial(order) / (np.prod([factorial(int(v)) for v in e]) * factorial(int(c)))
             for e, c in zip(self.exponents, rest, strict=True)]
        )

    @property
    def n_terms(self) -> int:
        """Basis terms per input, ``C(n + k, k)``."""
        return self.exponents.shape[0]

    @property
    def n_params(self) -> int:
        """Length of ``theta``: ``m * n_terms``."""
        return self.m_inputs * self.n_terms

    @property
    def bounds(self) -> np.ndarray:
        """``(n_params, 2)`` array of ``(-bound, bound)`` pairs (scipy-style bounds); ``(0, 0)``
        for the origin terms with ``vanish_at_origin``."""
        out = np.tile([-self.bound, self.bound], (self.n_params, 1))
        if self.vanish_at_origin:
            out[:: self.n_terms] = 0.0
        return out

    def basis(self, x: np.ndarray) -> np.ndarray:
        """Basis values, shape ``(..., n_terms)`` for ``x`` of shape ``(..., n)``.

        Built from tables of the powers of ``z = [x, 1 - sum x]`` (a few multiplications
        per term, the hot path of the ENMPC's batched predictions).
        """
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != self.n_states:
            raise ControllerError(f"x must end in {self.n_states} states, got shape {x.shape}")
        z = np.concatenate([x, 1.0 - x.sum(axis=-1, keepdims=True)], axis=-1)
        if self.order == 1:
            return self.coefficients * z[..., self._linear_index]
        rows = z.reshape(-1, self.n_states + 1)
        powers = np.ones((self.order + 1,) + rows.shape)
        for j in range(1, self.order + 1):
            powers[j] = powers[j - 1] * rows
        cols = np.arange(self.n_states)
        terms = powers[self.exponents, :, cols].prod(axis=1) * powers[self._rest, :, -1]
        return (self.coefficients * terms.T).reshape(x.shape[:-1] + (self.n_terms,))

    def _theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.shape[-1] != self.n_params:
            raise ControllerError(
                f"theta must end in {self.n_params} parameters, got shape {theta.shape}"
            )
        return theta.reshape(*theta.shape[:-1], self.m_inputs, self.n_terms)

    def __call__(self, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Guide value ``xi(x, theta)``, shape ``(..., m)`` for ``x`` of shape ``(..., n)``
        and ``theta`` of shape ``(n_params,)`` or, row-paired with ``x``, ``(..., n_params)``."""
        return np.einsum("...mt,...t->...m", self._theta(theta), self.basis(x))

    def batch(self, x: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """Guide values at one state for a batch of parameters ``(B, n_params)``: ``(B, m)``."""
        return np.einsum("bmt,t->bm", self._theta(np.atleast_2d(thetas)), self.basis(x))
