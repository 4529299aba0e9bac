"""Robust NMPC by constraint tightening (Raimondo, Limon, Alamo, Magni; SPEC §3).

The plant is ``x(k+1) = F(x(k), u(k)) + w(k)`` with ``|w| <= gamma`` (Euclidean), ``F`` the
sampled nominal model (:func:`sampled_map`: RK4 substeps of a batch-first
:class:`plantlab.plants.nominal.ControlAffineModel`), state box ``X``, input box ``U``
(optionally also a Euclidean ball), full state measured.

- :func:`lipschitz_constant`: ``L_f`` of ``F`` in ``x`` over ``X x U``, by sampling plus
  local maximisation of the Jacobian's spectral norm, times a safety factor.
- :func:`tightening_radii`: Lemma 1, ``|x^(k|t) - x(k)| <= r_{k-t}``,
  ``r_j = gamma (L^j - 1) / (L - 1)`` (``j gamma`` for ``L = 1``), and the tightened boxes
  ``X_j = X ~ B(r_j)`` (for a box: every side moved in by ``r_j``).
- :func:`terminal_set`: the auxiliary law ``kappa_f(x) = -K x`` (discrete LQR of the
  linearisation), ``V_f = x'Px`` (decreasing by ``(1 + margin) l`` on the linearisation
  under ``kappa_f``), ``Phi = {V_f <= alpha}`` with
  ``alpha`` as large as the conditions of Assumption 4 allow (``Phi`` inside ``X_{N-1}``,
  ``kappa_f(Phi)`` inside ``U``, ``V_f(F(x, kappa_f)) - V_f <= -l(x, kappa_f)`` on ``Phi``,
  each checked numerically), ``X_f = {V_f <= alpha_v}`` (Remark 5) and ``L_v``.
- :func:`admissible_gamma`: the largest ``gamma`` for which the shifted sequence stays
  feasible, ``L_v L^(N-1) gamma <= alpha - alpha_v`` for Algorithm 1 and
  ``L_v L^(N-M) (L^M - 1)/(L - 1) gamma <= alpha - alpha_M`` for Algorithm 2 (with the
  tightening's effect on ``alpha`` taken into account; :func:`terminal_level` gives
  ``alpha_M``, the level ``kappa_f`` reaches from ``Phi`` in ``M`` samples).
- :class:`RobustMPC`: the FHOCP solved by CasADi + IPOPT (multiple shooting on the plant's
  own model evaluated on CasADi symbols, exact derivatives, warm start by shifting).
  ``M = 1`` is Algorithm 1; ``M > 1`` Algorithm 2 (our reconstruction, docs/robust-mpc.md):
  the nominal state is reset to the measured one only every ``M`` samples, in between the
  controller re-optimises from the nominal state with the control horizon shrinking to the
  reset's terminal time (where ``V_f <= alpha_M``) and ``kappa_f`` beyond it, the
  tightening counted from the reset. Zero radii give the nominal NMPC baseline (same cost
  and terminal set). An
  infeasible FHOCP is a reported status; the fallback applies the shifted previous sequence
  (then ``kappa_f``) and the event is counted.
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize

from plantlab.controllers.base import Controller, ControllerError, as_matrix
from plantlab.plants.nominal import ControlAffineModel

SampledMap = Callable[[Any, Any], Any]
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6, "ipopt.max_iter": 200,
                 "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
                 "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
                 "ipopt.warm_start_slack_bound_push": 1e-6}
"""IPOPT for warm-started receding-horizon solves: the barrier starts small and the warm
start is pushed only ``1e-6`` off its bounds (on the cart-pole at ``N = 20`` these halve
the iterations of IPOPT's defaults: median 3 instead of 5, bench/robust_mpc.py)."""


# ------------------------------------------------------------------------------ sets
@dataclasses.dataclass(frozen=True)
class Box:
    """The box ``lower <= v <= upper`` (finite bounds)."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lower, upper = (np.asarray(v, float).reshape(-1) for v in (self.lower, self.upper))
        if lower.shape != upper.shape or not (np.all(np.isfinite(lower))
                                              and np.all(np.isfinite(upper))):
            raise ControllerError("a box needs finite lower and upper bounds of one shape")
        if np.any(lower > upper):
            raise ControllerError(f"empty box: lower {lower} above upper {upper}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @classmethod
    def symmetric(cls, bound: Sequence[float]) -> Box:
        """``|v_i| <= bound_i``."""
        bound = np.asarray(bound, float)
        return cls(-bound, bound)

    def shrink(self, radius: float) -> Box:
        """The Pontryagin difference with the ball of ``radius``: every side moved in.

        Raises
        ------
        ControllerError
            If the difference is empty.
        """
        return Box(self.lower + radius, self.upper - radius)

    def contains(self, v: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Whether each row of ``v (..., n)`` lies in the box (up to ``tol``)."""
        v = np.asarray(v, float)
        return np.all((v >= self.lower - tol) & (v <= self.upper + tol), axis=-1)

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """``count`` points uniform in the box."""
        return rng.uniform(self.lower, self.upper, (count, self.lower.size))


def sampled_map(model: ControlAffineModel, dt: float, substeps: int = 4) -> SampledMap:
    """``F(x, u)``: ``substeps`` RK4 steps of ``model`` over ``dt`` with ``u`` held, for numpy
    batches and CasADi symbols alike (the prediction model of the FHOCP)."""
    h = dt / substeps

    def step(x: Any, u: Any) -> Any:
        for _ in range(substeps):
            x = model.step(x, u, h)
        return x

    return step


def jacobians(F: SampledMap, x: np.ndarray, u: np.ndarray, eps: float = 1e-6
              ) -> tuple[np.ndarray, np.ndarray]:
    """``dF/dx (B, n, n)`` and ``dF/du (B, n, m)`` at rows of ``x (B, n)``, ``u (B, m)`` by
    central differences (one batched evaluation)."""
    x, u = np.atleast_2d(x), np.atleast_2d(u)
    (b, n), m = x.shape, u.shape[1]
    dx = np.concatenate([eps * np.eye(n), -eps * np.eye(n), np.zeros((2 * m, n))])
    du = np.concatenate([np.zeros((2 * n, m)), eps * np.eye(m), -eps * np.eye(m)])
    rows = 2 * (n + m)
    values = F((x[:, None] + dx).reshape(-1, n), (u[:, None] + du).reshape(-1, m))
    values = values.reshape(b, rows, n)
    jx = (values[:, :n] - values[:, n:2 * n]).transpose(0, 2, 1) / (2 * eps)
    ju = (values[:, 2 * n:2 * n + m] - values[:, 2 * n + m:]).transpose(0, 2, 1) / (2 * eps)
    return jx, ju


# ------------------------------------------------------------------------ Lipschitz
@dataclasses.dataclass(frozen=True)
class Lipschitz:
    """A Lipschitz constant estimate: ``value = safety * max(sampled, refined)``.

    Attributes
    ----------
    value : float
        The constant used (safety factor applied).
    sampled : float
        Largest spectral norm of ``dF/dx`` over the samples.
    refined : float
        Largest after local maximisation from the best samples.
    at : ndarray
        ``[x, u]`` where the largest norm was found.
    samples : int
    safety : float
    """

    value: float
    sampled: float
    refined: float
    at: np.ndarray
    samples: int
    safety: float


def lipschitz_constant(F: SampledMap, x_box: Box, u_box: Box, samples: int = 4000,
                       refine: int = 5, safety: float = 1.05, seed: int = 0) -> Lipschitz:
    """``L_f``: the largest ``||dF/dx||_2`` over ``X x U``.

    Sampled uniformly (``samples`` points), then maximised locally (L-BFGS-B within the
    boxes) from the ``refine`` best samples; the result is multiplied by ``safety`` (the
    sampled maximum of a smooth function can only underestimate the supremum; the factor
    covers what the local search may miss). By the mean-value theorem on the convex set
    ``X``, ``|F(x, u) - F(y, u)| <= L_f |x - y|``.
    """
    if samples < 1 or refine < 0 or not safety >= 1.0:
        raise ControllerError("need samples >= 1, refine >= 0 and safety >= 1")
    rng = np.random.default_rng(seed)
    n = x_box.lower.size
    x, u = x_box.sample(samples, rng), u_box.sample(samples, rng)
    norms = np.linalg.norm(jacobians(F, x, u)[0], 2, axis=(1, 2))
    best = float(norms.max())
    at = np.concatenate([x[int(np.argmax(norms))], u[int(np.argmax(norms))]])
    sampled = best
    lower = np.concatenate([x_box.lower, u_box.lower])
    upper = np.concatenate([x_box.upper, u_box.upper])

    def negative_norm(z: np.ndarray) -> float:
        return -float(np.linalg.norm(jacobians(F, z[None, :n], z[None, n:])[0][0], 2))

    for i in np.argsort(norms)[::-1][:refine]:
        res = scipy.optimize.minimize(negative_norm, np.concatenate([x[i], u[i]]),
                                      method="L-BFGS-B", bounds=list(zip(lower, upper,
                                                                         strict=True)))
        if -res.fun > best:
            best, at = float(-res.fun), res.x
    return Lipschitz(safety * best, sampled, best, at, samples, float(safety))


def tightening_radii(gamma: float, lipschitz: float, count: int) -> np.ndarray:
    """``r_j = gamma (L^j - 1) / (L - 1)`` for ``j = 0 .. count - 1`` (``j gamma`` at
    ``L = 1``): the bound of Lemma 1 on ``|x^(t+j|t) - x(t+j)|``."""
    if not (gamma >= 0 and lipschitz > 0):
        raise ControllerError("need gamma >= 0 and L > 0")
    j = np.arange(count, dtype=float)
    if math.isclose(lipschitz, 1.0):
        return gamma * j
    return gamma * (lipschitz**j - 1.0) / (lipschitz - 1.0)


# --------------------------------------------------------------------- terminal set
@dataclasses.dataclass(frozen=True)
class TerminalSet:
    """The terminal ingredients of Assumption 4 and Remark 5.

    Attributes
    ----------
    p, k : ndarray
        ``V_f = x'Px`` and ``kappa_f(x) = -K x``.
    alpha, alpha_v : float
        ``Phi = {V_f <= alpha}``, ``X_f = {V_f <= alpha_v}``: ``alpha_v`` is the largest
        ``V_f(F(x, kappa_f(x)))`` over ``Phi`` (sampled, then maximised locally; times
        ``1 + 1e-6``), so every point of ``Phi`` maps into ``X_f``.
    alpha_v_remark5 : float
        Remark 5's analytic choice ``alpha / (1 + lambda_min(Q) / lambda_max(P))`` (valid,
        checked, and far more conservative).
    lipschitz_v : float
        ``L_v = max_Phi |grad V_f| = max_Phi 2 |Px| = 2 sqrt(alpha lambda_max(P))``, the
        Lipschitz constant of ``V_f`` on ``Phi`` (convex, so the mean-value theorem applies).
    limits : dict
        The largest ``alpha`` each condition allows (``box``, ``input``, ``decrease``).
    checks : dict
        Numerical checks on samples of ``Phi`` (largest violation of each condition; all
        must be <= 0).
    """

    p: np.ndarray
    k: np.ndarray
    alpha: float
    alpha_v: float
    alpha_v_remark5: float
    lipschitz_v: float
    limits: dict[str, float]
    checks: dict[str, float]

    def failed_checks(self, tol: float = 1e-9) -> dict[str, float]:
        """The numerical checks violated by more than ``tol`` (empty: certified)."""
        return {name: v for name, v in self.checks.items() if v > tol}

    def value(self, x: np.ndarray) -> np.ndarray:
        """``V_f(x)`` over the leading axes."""
        x = np.asarray(x, float)
        return np.einsum("...i,ij,...j->...", x, self.p, x)


def _ellipsoid_points(p: np.ndarray, alpha: float, count: int, rng: np.random.Generator,
                      shell: bool = False) -> np.ndarray:
    """Points of ``{x'Px <= alpha}`` (uniform in the radius' square, or on its shell)."""
    n = p.shape[0]
    z = rng.standard_normal((count, n))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    scale = np.ones(count) if shell else np.sqrt(rng.uniform(0, 1, count))
    root = scipy.linalg.cholesky(p)  # p = root' root
    return np.sqrt(alpha) * scale[:, None] * scipy.linalg.solve_triangular(root, z.T).T


def decrease_margin(F: SampledMap, terminal_p: np.ndarray, k: np.ndarray, q: np.ndarray,
                    r: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``V_f(F(x, -Kx)) - V_f(x) + l(x, -Kx)`` at rows of ``x`` (<= 0 where Assumption 4's
    decrease holds)."""
    u = -x @ k.T
    nxt = F(x, u)
    return (np.einsum("bi,ij,bj->b", nxt, terminal_p, nxt)
            - np.einsum("bi,ij,bj->b", x, terminal_p, x)
            + np.einsum("bi,ij,bj->b", x, q, x) + np.einsum("bi,ij,bj->b", u, r, u))


def terminal_set(F: SampledMap, q: Any, r: Any, x_box: Box, u_box: Box,
                 u_bound: float | None = None, samples: int = 4000, seed: int = 0,
                 margin: float = 0.1) -> TerminalSet:
    """The terminal ingredients for the box ``x_box`` (``X_{N-1}``) and inputs ``u_box``.

    ``K`` is the discrete LQR of ``F``'s linearisation ``(A, B)`` at the origin with the
    stage weights; ``P`` solves ``(A - BK)' P (A - BK) - P = -(1 + margin)(Q + K'RK)``, so
    that on the linearisation ``V_f`` decreases by ``(1 + margin) l`` (the LQR's own
    Riccati matrix decreases by exactly ``l``, leaving nothing for the nonlinearity: the
    margin is what makes the decrease hold on a neighbourhood). ``alpha`` is the smallest
    of: the largest ellipsoid inside ``x_box`` (closed form, ``min_i b_i^2 / (P^-1)_ii``),
    the largest with ``-Kx`` inside ``u_box`` (and the ball ``u_bound``), and the largest
    on which the decrease holds, found by bisection on samples of the ellipsoid (and its
    shell); every condition is then checked on fresh samples (the decrease also maximised
    locally). ``alpha_v`` is the largest value of ``V_f`` one sample later
    (:func:`largest_value_after`); Remark 5's analytic ``alpha_v`` is kept beside it.

    Raises
    ------
    ControllerError
        If the linearisation is not stabilisable or no ``alpha > 0`` satisfies the decrease.
    """
    n = x_box.lower.size
    q, r = as_matrix(q, (n, n), "Q"), as_matrix(r, (u_box.lower.size,) * 2, "R")
    a, b = jacobians(F, np.zeros((1, n)), np.zeros((1, u_box.lower.size)))
    a, b = a[0], b[0]
    try:
        riccati = scipy.linalg.solve_discrete_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ControllerError(f"no LQR terminal law: {exc}") from exc
    k = np.linalg.solve(r + b.T @ riccati @ b, b.T @ riccati @ a)
    closed = a - b @ k
    p = scipy.linalg.solve_discrete_lyapunov(closed.T, (1.0 + margin) * (q + k.T @ r @ k))
    p = 0.5 * (p + p.T)
    p_inv = np.linalg.inv(p)
    half = np.minimum(-x_box.lower, x_box.upper)
    limits = {"box": float(np.min(half**2 / np.diag(p_inv)))}
    kpk = np.einsum("ij,jk,ik->i", k, p_inv, k)
    limits["input"] = float(np.min(np.minimum(-u_box.lower, u_box.upper) ** 2 / kpk))
    if u_bound is not None:
        limits["input"] = min(limits["input"],
                              float(u_bound**2 / np.linalg.eigvalsh(k @ p_inv @ k.T).max()))
    rng = np.random.default_rng(seed)
    upper = min(limits.values())

    def worst(alpha: float) -> tuple[float, np.ndarray]:
        pts = np.vstack([_ellipsoid_points(p, alpha, samples, rng),
                         _ellipsoid_points(p, alpha, samples, rng, shell=True)])
        margin = decrease_margin(F, p, k, q, r, pts)
        return float(margin.max()), pts[np.argsort(margin)[::-1][:3]]

    lo, hi = 0.0, upper
    if worst(hi)[0] <= 0:
        lo = hi
    else:
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if worst(mid)[0] <= 0 else (lo, mid)
    if lo <= 0:
        raise ControllerError("the LQR terminal cost decreases on no ellipsoid")
    limits["decrease"] = lo if lo < upper else float("inf")
    alpha = min(lo, upper)
    eig_p = np.linalg.eigvalsh(p)
    remark5 = alpha / (1.0 + np.linalg.eigvalsh(q).min() / eig_p.max())
    alpha_v = min(alpha, (1.0 + 1e-6) * largest_value_after(F, p, k, alpha, 1, samples, rng))
    lipschitz_v = float(2.0 * math.sqrt(alpha * eig_p.max()))
    checks = _terminal_checks(F, p, k, q, r, alpha, (alpha_v, remark5), x_box, u_box,
                              u_bound, samples, rng)
    return TerminalSet(p, k, float(alpha), float(alpha_v), float(remark5), lipschitz_v,
                       limits, checks)


def largest_value_after(F: SampledMap, p: np.ndarray, k: np.ndarray, alpha: float,
                        steps: int, samples: int, rng: np.random.Generator) -> float:
    """``max V_f`` over ``Phi = {V_f <= alpha}`` after ``steps`` samples of the nominal loop
    under ``kappa_f``: sampled (inside and on the shell), then maximised locally inside
    ``Phi`` from the three largest samples (:func:`maximise_in_ellipsoid`)."""

    def after(x: np.ndarray) -> np.ndarray:
        for _ in range(steps):
            x = F(x, -x @ k.T)
        return np.einsum("bi,ij,bj->b", x, p, x)

    pts = np.vstack([_ellipsoid_points(p, alpha, samples, rng),
                     _ellipsoid_points(p, alpha, samples, rng, shell=True)])
    return maximise_in_ellipsoid(after, p, alpha, pts)


def maximise_in_ellipsoid(fun: Callable[[np.ndarray], np.ndarray], p: np.ndarray,
                          alpha: float, pts: np.ndarray, starts: int = 5) -> float:
    """The largest ``fun`` (batched: rows to values) over samples ``pts`` of
    ``{x'Px <= alpha}``, then over SLSQP local maximisations from the ``starts`` best
    samples. The searches run in the unit ball, ``x = sqrt(alpha) R^-1 z`` with
    ``P = R'R`` (the ellipsoid's own scaling; in ``x`` the problem is as ill-conditioned as
    ``P``), with gradients by central differences in one batched call; an end point just
    outside the ball is scaled onto it and evaluated there; a failed search is ignored."""
    values = fun(pts)
    best = float(np.max(values))
    n = p.shape[0]
    to_x = math.sqrt(alpha) * np.linalg.inv(scipy.linalg.cholesky(p))  # x = to_x @ z

    def negative(z: np.ndarray) -> tuple[float, np.ndarray]:
        probe = np.vstack([z, z + 1e-7 * np.eye(n), z - 1e-7 * np.eye(n)]) @ to_x.T
        with np.errstate(all="ignore"):
            out = fun(probe)
        return -float(out[0]), -(out[1:n + 1] - out[n + 1:]) / 2e-7

    ball = {"type": "ineq", "fun": lambda z: 1.0 - z @ z, "jac": lambda z: -2.0 * z}
    for x in pts[np.argsort(values)[::-1][:starts]]:
        res = scipy.optimize.minimize(negative, np.linalg.solve(to_x, x), jac=True,
                                      method="SLSQP", constraints=[ball])
        if not (res.success and np.all(np.isfinite(res.x))):
            continue
        z = res.x / max(1.0, float(np.linalg.norm(res.x)))
        with np.errstate(all="ignore"):
            value = float(fun((to_x @ z)[None])[0])
        if np.isfinite(value):
            best = max(best, value)
    return best


def _terminal_checks(F: SampledMap, p: np.ndarray, k: np.ndarray, q: np.ndarray,
                     r: np.ndarray, alpha: float, alpha_v: tuple[float, float], x_box: Box,
                     u_box: Box,
                     u_bound: float | None, samples: int, rng: np.random.Generator
                     ) -> dict[str, float]:
    """Largest violation of each terminal condition on fresh samples of ``Phi`` and its
    shell, the decrease also maximised locally (:func:`maximise_in_ellipsoid`);
    ``alpha_v`` is the level used and Remark 5's (both checked)."""
    pts = np.vstack([_ellipsoid_points(p, alpha, samples, rng),
                     _ellipsoid_points(p, alpha, samples, rng, shell=True)])
    u = -pts @ k.T
    nxt = F(pts, u)
    refined = maximise_in_ellipsoid(lambda x: decrease_margin(F, p, k, q, r, x), p, alpha,
                                    pts)
    v_next = np.einsum("bi,ij,bj->b", nxt, p, nxt)
    checks = {
        "decrease": float(refined),
        "phi_in_box": float(np.max(np.maximum(x_box.lower - pts, pts - x_box.upper))),
        "input_in_u": float(np.max(np.maximum(u_box.lower - u, u - u_box.upper))),
        "invariant": float(v_next.max() - alpha),
        "phi_maps_into_xf": float(v_next.max() - alpha_v[0]),
        "phi_maps_into_remark5_xf": float(v_next.max() - alpha_v[1]),
    }
    if u_bound is not None:
        checks["input_in_ball"] = float(np.linalg.norm(u, axis=1).max() - u_bound)
    return checks


# -------------------------------------------------------------------- admissible gamma
@dataclasses.dataclass(frozen=True)
class Admissible:
    """``gamma_max`` of Algorithm 1 (``steps = 1``) or Algorithm 2 and the ingredients at it.

    Attributes
    ----------
    gamma : float
        The largest admissible ``|w|``.
    terminal : TerminalSet
        The terminal set for ``X_{N-1}`` tightened at ``gamma``.
    level : float
        ``alpha_M``, the terminal constraint ``V_f <= alpha_M`` at the reset's terminal
        time: the largest ``V_f`` after ``M`` samples of ``kappa_f`` from ``Phi``
        (``alpha_v`` for ``M = 1``).
    steps : int
        ``M``.
    growth : float
        ``L^(N-M) (L^M - 1) / (L - 1)``: the deviation at the old terminal time per unit
        ``gamma``.
    """

    gamma: float
    terminal: TerminalSet
    level: float
    steps: int
    growth: float


def terminal_level(F: SampledMap, terminal: TerminalSet, steps: int, samples: int = 2000,
                   seed: int = 0) -> float:
    """``alpha_M``: the largest ``V_f`` after ``steps`` samples of ``kappa_f`` from ``Phi``
    (times ``1 + 1e-6``; ``alpha_v`` for one step), never above ``alpha_v``."""
    if steps == 1:
        return terminal.alpha_v
    rng = np.random.default_rng(seed)
    after = largest_value_after(F, terminal.p, terminal.k, terminal.alpha, steps, samples, rng)
    return min(terminal.alpha_v, (1.0 + 1e-6) * after)


def admissible_gamma(F: SampledMap, q: Any, r: Any, x_box: Box, u_box: Box,
                     lipschitz: float, horizon: int, u_bound: float | None = None,
                     steps: int = 1, samples: int = 2000, seed: int = 0, margin: float = 0.1
                     ) -> Admissible:
    """``gamma_max``: the largest ``gamma`` with
    ``L_v L^(N-M) (L^M - 1)/(L - 1) gamma <= alpha - alpha_M`` (``M = steps``; for ``M = 1``
    ``L_v L^(N-1) gamma <= alpha - alpha_v``): the candidate at the next reset (the old plan
    shifted by ``M``, then ``kappa_f``) keeps its state at the old terminal time inside
    ``Phi``, hence reaches ``{V_f <= alpha_M}`` (docs/robust-mpc.md). ``alpha`` itself
    shrinks with ``gamma`` once ``Phi`` no longer fits the tightened box ``X_{N-1}``.

    The condition is linear in ``gamma`` while ``alpha`` is fixed by the input and decrease
    conditions (closed form); only where the tightened box binds is ``gamma`` found by
    bisection.

    Raises
    ------
    ControllerError
        If no positive ``gamma`` is admissible or ``steps`` is not in ``1 .. horizon``.
    """
    if not 1 <= steps <= horizon:
        raise ControllerError(f"need 1 <= steps <= horizon, got {steps}, {horizon}")
    radius_factor = float(tightening_radii(1.0, lipschitz, horizon)[-1])
    growth = lipschitz ** (horizon - steps) * float(tightening_radii(1.0, lipschitz,
                                                                     steps + 1)[-1])

    def solve(gamma: float) -> tuple[float, TerminalSet, float] | None:
        """The ``gamma`` the terminal set at ``gamma`` admits, the set and ``alpha_M``."""
        try:
            term = terminal_set(F, q, r, x_box.shrink(gamma * radius_factor), u_box, u_bound,
                                samples, seed, margin)
        except ControllerError:
            return None
        level = terminal_level(F, term, steps, samples, seed)
        return (term.alpha - level) / (term.lipschitz_v * growth), term, level

    first = solve(0.0)
    if first is None or first[0] <= 0:
        raise ControllerError("no positive disturbance bound is admissible")
    candidate = first[0]
    at_candidate = solve(candidate)
    if at_candidate is not None and at_candidate[0] >= candidate:
        return Admissible(candidate, at_candidate[1], at_candidate[2], steps, growth)
    lo, hi, best = 0.0, candidate, first
    while hi - lo > 1e-3 * hi:  # the tightened box binds: bisection on gamma
        mid = 0.5 * (lo + hi)
        found = solve(mid)
        if found is not None and found[0] >= mid:
            lo, best = mid, found
        else:
            hi = mid
    if lo <= 0:
        raise ControllerError("no positive disturbance bound is admissible")
    return Admissible(lo, best[1], best[2], steps, growth)


# ---------------------------------------------------------------------- transcription
class Transcription:
    """The FHOCP as a CasADi NLP (SX, multiple shooting, exact derivatives, IPOPT):
    variables ``X (n, N+1)`` and ``U (m, N)``, parameter ``x0``, cost
    ``sum_k x_k'Qx_k + u_k'Ru_k + x_N'Px_N``, constraints ``x_0 = x0``,
    ``x_{k+1} = F(x_k, u_k)``, ``u_k + K x_k`` (tail rows), ``x_k'Px_k`` (terminal rows)
    and ``|u_k|^2`` (ball rows, unbounded without a ball). Everything a method or
    disturbance level changes (the tightening, the control horizon, the terminal level)
    is in the bounds, so one transcription serves them all; :func:`transcription` caches
    them. :attr:`nlp` is the CasADi NLP dict (``x``, ``p``, ``f``, ``g``) for other solvers.
    """

    def __init__(self, F: SampledMap, n: int, m: int, horizon: int, q: np.ndarray,
                 r: np.ndarray, p: np.ndarray, k: np.ndarray) -> None:
        import casadi as ca

        xs, us, x0 = ca.SX.sym("X", n, horizon + 1), ca.SX.sym("U", m, horizon), \
            ca.SX.sym("x0", n)
        qd, rd, pd, kd = (ca.DM(v) for v in (q, r, p, k))
        cost = sum(ca.bilin(qd, xs[:, i], xs[:, i]) + ca.bilin(rd, us[:, i], us[:, i])
                   for i in range(horizon)) + ca.bilin(pd, xs[:, horizon], xs[:, horizon])
        self.rows = {
            "dynamics": ca.vertcat(xs[:, 0] - x0, *[xs[:, i + 1] - F(xs[:, i], us[:, i])
                                                    for i in range(horizon)]),
            "tail": ca.vertcat(*[us[:, i] + ca.mtimes(kd, xs[:, i]) for i in range(horizon)]),
            "terminal": ca.vertcat(*[ca.bilin(pd, xs[:, i], xs[:, i])
                                     for i in range(1, horizon + 1)]),
            "ball": ca.vertcat(*[ca.dot(us[:, i], us[:, i]) for i in range(horizon)])}
        self.symbols = (xs, us, x0)
        self.nlp = {"x": ca.vertcat(ca.vec(xs), ca.vec(us)), "p": x0, "f": cost,
                    "g": ca.vertcat(*self.rows.values())}
        self.solver = ca.nlpsol("robust_mpc", "ipopt", self.nlp, IPOPT_OPTIONS)
        self._phase1: Any = None

    def phase1(self) -> Any:
        """The phase-1 NLP (built on first use): the same rows with the state boxes and
        terminal rows relaxed by slacks ``S (n, N+1) >= 0``, ``T (N,) >= 0``; minimises
        ``sum S + sum T``. Rows: dynamics, tail, terminal ``- T``, ball, ``X - S``,
        ``X + S``."""
        if self._phase1 is None:
            import casadi as ca

            xs, us, x0 = self.symbols
            slack = ca.SX.sym("S", *xs.shape)
            level = ca.SX.sym("T", us.shape[1])
            g = self.rows
            self._phase1 = ca.nlpsol(
                "robust_mpc_phase1", "ipopt",
                {"x": ca.vertcat(ca.vec(xs), ca.vec(us), ca.vec(slack), level), "p": x0,
                 "f": ca.sum1(ca.vec(slack)) + ca.sum1(level),
                 "g": ca.vertcat(g["dynamics"], g["tail"], g["terminal"] - level, g["ball"],
                                 ca.vec(xs) - ca.vec(slack), ca.vec(xs) + ca.vec(slack))},
                {**IPOPT_OPTIONS, "ipopt.tol": 1e-10})
        return self._phase1


_TRANSCRIPTIONS: weakref.WeakKeyDictionary[ControlAffineModel, dict[tuple, Transcription]] = (
    weakref.WeakKeyDictionary())


def transcription(model: ControlAffineModel, dt: float, substeps: int, horizon: int,
                  q: np.ndarray, r: np.ndarray, terminal: TerminalSet) -> Transcription:
    """The :class:`Transcription` of ``model`` sampled at ``dt`` (``substeps`` RK4 steps)
    over ``horizon`` with these weights and terminal ``P``, ``K``: built once per model and
    settings (CasADi takes a fraction of a second per NLP; a study builds hundreds of
    controllers)."""
    key = (float(dt), int(substeps), int(horizon), q.tobytes(), r.tobytes(),
           terminal.p.tobytes(), terminal.k.tobytes())
    built = _TRANSCRIPTIONS.setdefault(model, {})
    if key not in built:
        built[key] = Transcription(sampled_map(model, dt, substeps), model.n, model.m,
                                   horizon, q, r, terminal.p, terminal.k)
    return built[key]


# ------------------------------------------------------------------------ controller
class RobustMPC(Controller):
    """Robust NMPC by constraint tightening: Algorithm 1 (``steps = 1``), Algorithm 2
    (``steps = M > 1``) or, with zero ``radii``, the nominal NMPC.

    At a reset (every ``M``-th sample, every sample for ``M = 1``) the nominal state is the
    measured one; ``j`` samples after a reset it is the nominal model's prediction from the
    reset under the inputs applied since. The FHOCP from the nominal state (multiple
    shooting, IPOPT) minimises ``sum_{k<N} l(x_k, u_k) + V_f(x_N)`` with ``x_{k+1} =
    F(x_k, u_k)``, ``u_k in U``, the control horizon ``N_c = N - j``: ``x_k in X_{j+k}``
    for ``1 <= k < N_c``, ``V_f(x_{N_c}) <= terminal_level`` (the reset's terminal time),
    ``u_k = kappa_f(x_k)`` for ``k >= N_c``.

    Parameters
    ----------
    model : ControlAffineModel
        The nominal model (batch-first; evaluated on CasADi symbols for the NLP).
    dt : float
        Sample time (s).
    horizon : int
        ``N``.
    q, r : array_like
        Stage cost ``l = x'Qx + u'Ru``.
    x_box, u_box : Box
        ``X`` and ``U``.
    terminal : TerminalSet
        ``K``, ``P``, ``alpha_v``.
    radii : array_like
        ``r_0 .. r_{N-1}`` (:func:`tightening_radii`; zeros: no tightening).
    steps : int
        ``M``, samples between resets of the nominal state (``1 <= M <= N``).
    terminal_level : float, optional
        The terminal constraint ``V_f(x_{N_c}) <= terminal_level`` (default ``alpha_v``;
        Algorithm 2 uses ``alpha_M``, :func:`terminal_level`).
    u_bound : float, optional
        Also ``|u| <= u_bound``.
    substeps : int
        RK4 steps per sample of the prediction model.
    outputs : sequence of str, optional
        The plant's output names (the model's states are read from them by name).
    label : str
        Name in trajectories (``robust-mpc``, ``nominal-mpc``, ...).

    Attributes
    ----------
    infeasible : int
        FHOCPs since :meth:`reset` that IPOPT did not solve (each replaced by the fallback:
        the previous plan shifted, ``kappa_f`` appended).
    transcription : Transcription
        The NLP (shared by every controller of the same model and settings).
    last_problem : dict
        The last FHOCP: ``x0``, ``since_reset``, the warm start ``z0`` and IPOPT's bounds
        (``lbx``, ``ubx``, ``lbg``, ``ubg``), for solving it with another method.
    """

    name = "robust-mpc"

    def __init__(self, model: ControlAffineModel, dt: float, horizon: int, q: Any, r: Any,
                 x_box: Box, u_box: Box, terminal: TerminalSet, radii: Any, steps: int = 1,
                 terminal_level: float | None = None, u_bound: float | None = None,
                 substeps: int = 4,
                 outputs: Sequence[str] | None = None, label: str | None = None) -> None:
        super().__init__()
        n, m, big_n = model.n, model.m, int(horizon)
        if big_n < 1 or not 1 <= steps <= big_n:
            raise ControllerError(f"need horizon >= 1 and 1 <= steps <= horizon, got "
                                  f"{horizon}, {steps}")
        radii = np.asarray(radii, float).reshape(-1)
        if radii.shape != (big_n,) or np.any(radii < 0):
            raise ControllerError(f"radii must be {big_n} values >= 0 (r_0 .. r_N-1)")
        self.model, self.dt, self.horizon, self.steps = model, float(dt), big_n, int(steps)
        self.q, self.r = as_matrix(q, (n, n), "Q"), as_matrix(r, (m, m), "R")
        self.x_box, self.u_box, self.terminal, self.radii = x_box, u_box, terminal, radii
        self.u_bound = u_bound
        self.terminal_level = terminal.alpha_v if terminal_level is None else float(
            terminal_level)
        if not 0 < self.terminal_level <= terminal.alpha:
            raise ControllerError(f"terminal_level must be in (0, alpha = {terminal.alpha:g}]")
        self.name = label or self.name
        self.F = sampled_map(model, dt, substeps)
        self._select = None if outputs is None else model.output_index(outputs)
        self._n, self._m = n, m
        self.transcription = transcription(model, self.dt, substeps, big_n, self.q, self.r,
                                           terminal)
        self._sizes = (n * (big_n + 1), m * big_n)
        self.reset()

    # ------------------------------------------------------------------ bounds
    def _limits(self, j: int) -> dict[str, np.ndarray]:
        """Lower and upper bounds of the states ``(N+1, n)``, inputs ``(N, m)``, tail
        equalities ``(N, m)``, ``V_f`` rows ``(N,)`` and ``|u|^2`` rows ``(N,)``, ``j``
        samples after a reset (control horizon ``N - j``)."""
        n, m, big_n = self._n, self._m, self.horizon
        nc = big_n - j
        x_lo, x_hi = np.full((big_n + 1, n), -np.inf), np.full((big_n + 1, n), np.inf)
        for k in range(1, nc):
            box = self.x_box.shrink(self.radii[j + k])
            x_lo[k], x_hi[k] = box.lower, box.upper
        tail = np.where(np.arange(big_n) >= nc, 0.0, np.inf)[:, None] * np.ones(m)
        ball = np.inf if self.u_bound is None else self.u_bound**2
        return {"x_lo": x_lo, "x_hi": x_hi,
                "u_lo": np.tile(self.u_box.lower, (big_n, 1)),
                "u_hi": np.tile(self.u_box.upper, (big_n, 1)),
                "tail_lo": -tail, "tail_hi": tail,
                "terminal_hi": np.where(np.arange(1, big_n + 1) == nc, self.terminal_level,
                                        np.inf),
                "ball_hi": np.full(big_n, ball)}

    def bounds(self, j: int) -> dict[str, np.ndarray]:
        """IPOPT's bounds ``j`` samples after a reset (control horizon ``N - j``)."""
        lim, big_n, n = self._limits(j), self.horizon, self._n
        free = np.full(big_n, -np.inf)
        # casadi vec() is column-major: X (n, N+1) -> stage after stage
        return {"lbx": np.concatenate([lim["x_lo"].ravel(), lim["u_lo"].ravel()]),
                "ubx": np.concatenate([lim["x_hi"].ravel(), lim["u_hi"].ravel()]),
                "lbg": np.concatenate([np.zeros(n * (big_n + 1)), lim["tail_lo"].ravel(),
                                       free, free]),
                "ubg": np.concatenate([np.zeros(n * (big_n + 1)), lim["tail_hi"].ravel(),
                                       lim["terminal_hi"], lim["ball_hi"]])}

    # ------------------------------------------------------------- feasibility
    def violation(self, x0: Any, j: int = 0) -> float:
        """The least total violation of the FHOCP's state and terminal constraints from
        ``x0`` (``j`` samples after a reset): 0 where the FHOCP is feasible.

        A phase-1 NLP (IPOPT): the same dynamics, inputs, tail and input ball held exactly,
        the state boxes and the terminal level relaxed by slacks ``s >= 0``, ``sum s``
        minimised. About ten times faster than finding an FHOCP infeasible (IPOPT then
        runs to its iteration limit or detects local infeasibility); the domains of
        attraction are computed with it (a local solver: 0 found is a certificate, a
        positive value the best found).
        """
        x0 = np.asarray(x0, float).reshape(-1)
        if x0.shape != (self._n,) or not np.all(np.isfinite(x0)):
            raise ControllerError(f"x0 must be {self._n} finite values, got {x0}")
        big_n, n = self.horizon, self._n
        lim = self._limits(j)
        nx, nu = self._sizes
        inf, zeros = np.full(nx, np.inf), np.zeros(n * (big_n + 1))
        z0 = self._warm_start(x0, shifted=False)  # kappa_f from x0, clipped to U
        states = z0[:nx].reshape(big_n + 1, n)
        slack = np.maximum(0.0, np.maximum(lim["x_lo"] - states, states - lim["x_hi"]))
        excess = np.maximum(0.0, self.terminal.value(states[1:]) - lim["terminal_hi"])
        sol = self.transcription.phase1()(  # started where the slacks make the rollout feasible
            x0=np.concatenate([z0, slack.ravel(), np.where(np.isfinite(excess), excess, 0)]),
            p=x0,
            lbx=np.concatenate([-inf, lim["u_lo"].ravel(), np.zeros(nx + big_n)]),
            ubx=np.concatenate([inf, lim["u_hi"].ravel(), inf, np.full(big_n, np.inf)]),
            lbg=np.concatenate([zeros, lim["tail_lo"].ravel(), np.full(2 * big_n, -np.inf),
                                -inf, lim["x_lo"].ravel()]),
            ubg=np.concatenate([zeros, lim["tail_hi"].ravel(), lim["terminal_hi"],
                                lim["ball_hi"], lim["x_hi"].ravel(), inf]))
        return max(0.0, float(sol["f"]))

    # ------------------------------------------------------------------ loop
    def reset(self) -> None:
        """Forget the nominal state, the warm start and the counters."""
        self._k = 0
        self._nominal: np.ndarray | None = None
        self._last_u: np.ndarray | None = None
        self._plan: tuple[np.ndarray, np.ndarray] | None = None
        self._duals: tuple[np.ndarray, np.ndarray] | None = None
        self.infeasible = 0
        self.last_problem: dict[str, Any] = {}

    def nominal_state(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        """The FHOCP's initial state and ``j`` (samples since the last reset)."""
        j = self._k % self.steps
        if j == 0 or self._nominal is None:
            return x, 0
        return np.asarray(self.F(self._nominal[None], self._last_u[None]))[0], j

    def _warm_start(self, x0: np.ndarray, shifted: bool = True) -> np.ndarray:
        """The previous plan shifted by one sample, ``kappa_f`` appended (or, for the first
        solve or ``shifted=False``, ``kappa_f`` from ``x0`` clipped to ``U``)."""
        k, big_n = self.terminal.k, self.horizon
        if self._plan is None or not shifted:
            xs, us = [x0], []
            for _ in range(big_n):
                us.append(np.clip(-k @ xs[-1], self.u_box.lower, self.u_box.upper))
                xs.append(np.asarray(self.F(xs[-1][None], us[-1][None]))[0])
            xs, us = np.array(xs), np.array(us)
        else:
            px, pu = self._plan
            tail_u = -k @ px[-1]
            xs = np.vstack([px[1:], np.asarray(self.F(px[-1][None], tail_u[None]))])
            us = np.vstack([pu[1:], tail_u])
        xs = xs.copy()
        xs[0] = x0
        return np.concatenate([xs.ravel(), us.ravel()])

    def _compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        x = y if self._select is None else y[self._select]
        if x.shape != (self._n,) or not np.all(np.isfinite(x)):
            raise ControllerError(f"{self.name}: the measured state must be {self._n} finite "
                                  f"values, got {x}")
        x0, j = self.nominal_state(x)
        z0 = self._warm_start(x0)
        self.last_problem = {"x0": x0, "since_reset": j, "z0": z0, **self.bounds(j)}
        options = {"lam_x0": self._duals[0], "lam_g0": self._duals[1]} if self._duals else {}
        start = time.perf_counter()
        solver = self.transcription.solver
        sol = solver(x0=z0, p=x0, **self.bounds(j), **options)
        stats = solver.stats()
        nxs, nus = self._sizes
        z = np.asarray(sol["x"]).ravel()
        success = bool(stats["success"])
        if success:
            self._plan = (z[:nxs].reshape(self.horizon + 1, self._n),
                          z[nxs:].reshape(self.horizon, self._m))
            self._duals = (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        else:  # fallback: the shifted previous plan (kappa_f appended), counted
            self.infeasible += 1
            self._plan = (z0[:nxs].reshape(self.horizon + 1, self._n),
                          z0[nxs:].reshape(self.horizon, self._m))
            self._duals = None
        u = self._plan[1][0].copy()
        self.stats.update(nlp_ms=1e3 * (time.perf_counter() - start),
                          iterations=float(stats["iter_count"]), feasible=float(success),
                          cost=float(sol["f"]) if success else float("nan"),
                          since_reset=float(j), control_horizon=float(self.horizon - j))
        self._nominal, self._last_u = x0, u
        self._k += 1
        return u

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "horizon": self.horizon, "steps": self.steps,
                "dt": self.dt, "radii": self.radii.tolist(),
                "alpha": self.terminal.alpha, "terminal_level": self.terminal_level}
