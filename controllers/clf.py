"""Control Lyapunov functions and the (generalised) pointwise min-norm laws (SPEC §2).

For ``x' = f(x) + g(x) u`` and a CLF ``V`` with rate ``sigma(x) > 0`` the admissible set

    ``K_V(x) = {u : V_x (f + g u) <= -sigma(x)} = {u : a.u <= b}``,
    ``a = V_x g``, ``b = -sigma(x) - V_x f``,

is a halfspace. Every law here returns a point of ``K_V(x) ∩ U`` (``U`` the input set:
everything, a Euclidean ball ``|u| <= u_bound`` or a box), so each is stabilising:

- PMN: the min-norm point of ``K_V ∩ U``;
- GPMN: the point of ``K_V ∩ U`` nearest to a guide value ``xi(x, theta)``;
- H-infinity GPMN (the document's eq. 33-35): the same projection onto the smaller
  halfspace of the H-infinity CLF condition (:class:`HInfCLFProblem`).

The projections are exact closed forms (halfspace ∩ ball) or an exact piecewise-linear
multiplier search (halfspace ∩ box).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from plantlab.controllers.base import ControllerError, as_matrix, as_vector
from plantlab.plants.nominal import ControlAffineModel

_A_ZERO = 1e-30  # |V_x g|^2 below this is treated as V_x g = 0


class QuadraticCLF:
    """Quadratic CLF ``V(x) = x' P x`` with rate ``sigma(x) = sigma_scale |x|^2``.

    Parameters
    ----------
    p : array_like, shape (n, n)
        Symmetric positive definite matrix.
    sigma_scale : float
        Positive factor of the rate ``sigma`` (SPEC §2: 0.1).

    Raises
    ------
    ControllerError
        If ``p`` is not square, symmetric and positive definite, or ``sigma_scale <= 0``.
    """

    def __init__(self, p: Any, sigma_scale: float = 0.1) -> None:
        arr = np.asarray(p, dtype=float)
        if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
            raise ControllerError(f"P must be a square matrix, got shape {arr.shape}")
        arr = as_matrix(arr, arr.shape, "P")
        if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12):
            raise ControllerError("P must be symmetric")
        try:
            np.linalg.cholesky(arr)
        except np.linalg.LinAlgError:
            raise ControllerError("P must be positive definite") from None
        if not sigma_scale > 0:
            raise ControllerError(f"sigma_scale must be positive, got {sigma_scale}")
        self.p = 0.5 * (arr + arr.T)
        self._two_p = 2.0 * self.p
        self.sigma_scale = float(sigma_scale)

    @property
    def n(self) -> int:
        """State dimension."""
        return self.p.shape[0]

    def value(self, x: np.ndarray) -> np.ndarray:
        """``V(x) = x' P x`` over the leading axes of ``x`` (shape ``(..., n)``)."""
        x = np.asarray(x, dtype=float)
        return np.einsum("...i,ij,...j->...", x, self.p, x)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """``V_x = 2 P x``, shape ``(..., n)``."""
        return np.asarray(x, dtype=float) @ self._two_p

    def sigma(self, x: np.ndarray) -> np.ndarray:
        """Rate ``sigma(x) = sigma_scale |x|^2``, shape ``(...)``."""
        x = np.asarray(x, dtype=float)
        return self.sigma_scale * np.einsum("...n,...n->...", x, x)


class CLFProblem:
    """The CLF decrease condition of a control-affine model and the laws built on it.

    Parameters
    ----------
    model : ControlAffineModel
        ``x' = f(x) + g(x) u``.
    clf : QuadraticCLF
        The CLF and its rate ``sigma``.
    u_bound : float, optional
        Euclidean input bound ``|u| <= u_bound`` (omni robot: 20).
    u_box : tuple of array_like, optional
        Box ``lo <= u <= hi`` (finite bounds). At most one of ``u_bound``, ``u_box``.
    on_empty : {"raise", "steepest"}
        Where ``K_V(x) ∩ U`` is empty: raise :class:`ControllerError` (default), or return
        the point of ``U`` with the steepest decrease of ``V`` (``argmin_{u in U} a.u``) and
        count the event in :attr:`empty_events`.
    """

    def __init__(
        self,
        model: ControlAffineModel,
        clf: QuadraticCLF,
        u_bound: float | None = None,
        u_box: tuple[Any, Any] | None = None,
        on_empty: str = "raise",
    ) -> None:
        if on_empty not in ("raise", "steepest"):
            raise ControllerError(f"on_empty must be 'raise' or 'steepest', got {on_empty!r}")
        self.on_empty = on_empty
        self.empty_events = 0
        self.model = model
        self.clf = clf
        self.m = len(model.input_names)
        if clf.n != len(model.state_names):
            raise ControllerError(f"the CLF has {clf.n} states, the model "
                                  f"{len(model.state_names)}")
        if u_bound is not None and u_box is not None:
            raise ControllerError("give at most one of u_bound and u_box")
        if u_bound is not None and not (np.isfinite(u_bound) and u_bound > 0):
            raise ControllerError(f"u_bound must be positive and finite, got {u_bound}")
        self.u_bound = None if u_bound is None else float(u_bound)
        self.u_box: tuple[np.ndarray, np.ndarray] | None = None
        if u_box is not None:
            lo = as_vector(u_box[0], self.m, "u_box lower bound")
            hi = as_vector(u_box[1], self.m, "u_box upper bound")
            if np.any(lo > hi):
                raise ControllerError("u_box needs lo <= hi")
            self.u_box = (lo, hi)

    # ------------------------------------------------------------------ conditions
    def constraint(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """``K_V(x) = {u : a.u <= b}``, ``a = V_x g`` (shape ``(m,)``),
        ``b = -sigma - V_x f - tightening(x)``."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.clf.n,) or not np.all(np.isfinite(x)):
            raise ControllerError(f"x must be {self.clf.n} finite values, got {x.tolist()}")
        vx = self.clf.gradient(x)
        a = vx @ np.asarray(self.model.g(x), dtype=float)
        b = -float(self.clf.sigma(x)) - float(vx @ np.asarray(self.model.f(x), dtype=float))
        return a, b - float(self.tightening(x[None])[0])

    def tightening(self, x: np.ndarray) -> np.ndarray:
        """Extra margin subtracted from ``b`` at a batch of states ``x (B, n)``: zero here
        (see :class:`HInfCLFProblem`)."""
        return np.zeros(np.shape(x)[0])

    def symbolic_halfspace(self, x: Any, f: Any, g: Any) -> tuple[Any, Any]:
        """``(a, b)`` of ``K_V`` at a CasADi column ``x`` with the model's ``f``, ``g`` there:
        the compiled criterion's form of :meth:`constraint` (a quadratic CLF)."""
        import casadi

        vx = casadi.mtimes(casadi.DM(self.clf._two_p).T, x)
        b = -self.clf.sigma_scale * casadi.dot(x, x) - casadi.dot(vx, f)
        return casadi.mtimes(g.T, vx), b - self.symbolic_tightening(x, vx)

    def symbolic_tightening(self, x: Any, vx: Any) -> Any:
        """:meth:`tightening` at a CasADi column ``x`` with ``V_x`` there: zero here."""
        return 0.0

    # ------------------------------------------------------------------ projection
    def project(self, a: np.ndarray, b: float, xi: np.ndarray) -> np.ndarray:
        """Exact Euclidean projection of ``xi`` onto ``{u : a.u <= b} ∩ U``.

        Parameters
        ----------
        a : ndarray, shape (m,)
        b : float
        xi : ndarray, shape (m,) or (B, m)
            One point or a batch.

        Returns
        -------
        ndarray, shape of ``xi``

        Raises
        ------
        ControllerError
            If ``{a.u <= b} ∩ U`` is empty (unless ``on_empty="steepest"``).
        """
        a = np.asarray(a, dtype=float)
        xi = np.asarray(xi, dtype=float)
        if a.shape != (self.m,):
            raise ControllerError(f"a must have shape ({self.m},), got {a.shape}")
        if xi.shape[-1] != self.m or xi.ndim > 2:
            raise ControllerError(
                f"xi must have shape ({self.m},) or (B, {self.m}), got {xi.shape}"
            )
        batch = np.atleast_2d(xi)
        rows = batch.shape[0]
        out, _ = self.project_rows(np.broadcast_to(a, batch.shape), np.full(rows, float(b)),
                                   batch)
        return out.reshape(xi.shape)

    def project_rows(
        self, a: np.ndarray, b: np.ndarray, xi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Row ``i`` of ``xi (B, m)`` projected onto ``{u : a_i.u <= b_i} ∩ U``.

        See :func:`project_rows`; empty sets raise or are counted per :attr:`on_empty`.
        Returns the projections and the boolean mask of rows whose set was empty.

        Raises
        ------
        ControllerError
            On wrong shapes or non-finite values, or an empty set with ``on_empty="raise"``.
        """
        a, b, xi = (np.asarray(v, dtype=float) for v in (a, b, xi))
        rows = xi.shape[0] if xi.ndim == 2 else -1
        if xi.shape != (rows, self.m) or a.shape != xi.shape or b.shape != (rows,):
            raise ControllerError(f"need a, xi of shape (B, {self.m}) and b of shape (B,); "
                                  f"got {a.shape}, {xi.shape}, {b.shape}")
        if not all(np.all(np.isfinite(v)) for v in (a, b, xi)):
            raise ControllerError("a, b and xi must be finite")
        out, empty = project_rows(a, b, xi, self.u_bound, self.u_box)
        if np.any(empty):
            if self.on_empty == "raise":
                i = int(np.argmax(empty))
                raise ControllerError(
                    f"admissible set K_V(x) ∩ U is empty: min over U of V_x g u = "
                    f"{_min_over_u(a[i], self.u_bound, self.u_box):.6g} > {b[i]:.6g} "
                    "= -sigma - V_x f (- the H-inf tightening)"
                )
            self.empty_events += int(np.sum(empty))
        return out, empty

    # ------------------------------------------------------------------ laws
    def gpmn(self, x: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """GPMN law: ``argmin_{u in K_V(x) ∩ U} |u - xi|``, shape ``(m,)``.

        Without input constraints: ``u = xi`` if ``a.xi <= b``, else
        ``u = xi - (a.xi - b) a / |a|^2``.
        """
        a, b = self.constraint(x)
        return self.project(a, b, as_vector(xi, self.m, "xi"))

    def gpmn_batch(self, x: np.ndarray, xi_batch: np.ndarray) -> np.ndarray:
        """GPMN for a batch of guide values ``xi_batch`` (shape ``(B, m)``) at one state."""
        a, b = self.constraint(x)
        xi_batch = np.asarray(xi_batch, dtype=float)
        if xi_batch.ndim != 2:
            raise ControllerError(f"xi_batch must have shape (B, {self.m}), got {xi_batch.shape}")
        return self.project(a, b, xi_batch)

    def pmn(self, x: np.ndarray) -> np.ndarray:
        """Pointwise min-norm law: the min-norm point of ``K_V(x) ∩ U`` (GPMN with ``xi = 0``).

        Unconstrained closed form: ``u = 0`` if ``b >= 0`` else ``u = b a / |a|^2``.
        """
        return self.gpmn(x, np.zeros(self.m))

    def sontag(self, x: np.ndarray, with_rate: bool = True) -> np.ndarray:
        """Sontag's universal formula, ``u = -(alpha + sqrt(alpha^2 + |beta|^4)) beta / |beta|^2``.

        ``beta = V_x g``; ``u = 0`` where ``beta = 0``. Variant: with ``with_rate`` (default)
        ``alpha = V_x f + sigma(x)``, so that ``V' = -sigma - sqrt(alpha^2 + |beta|^4)``
        and ``u`` lies in ``K_V(x)`` wherever ``beta != 0``; otherwise the classical
        ``alpha = V_x f``. Input constraints are not applied.
        """
        a, b = self.constraint(x)
        alpha = -b if with_rate else -b - float(self.clf.sigma(np.asarray(x, dtype=float)))
        bb = float(a @ a)
        if bb <= _A_ZERO:
            return np.zeros(self.m)
        return -(alpha + np.sqrt(alpha**2 + bb**2)) / bb * a

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable description."""
        return {
            "clf_p": self.clf.p.tolist(),
            "sigma_scale": self.clf.sigma_scale,
            "u_bound": self.u_bound,
            "u_box": None if self.u_box is None else [v.tolist() for v in self.u_box],
            "on_empty": self.on_empty,
        }


class HInfCLFProblem(CLFProblem):
    """H-infinity CLF condition (document eq. 34) for ``x' = f + g u + e(x) w``.

    ``K_V^H(x) = {u : V_x (f + g u) + |V_x e|^2 / (2 gamma^2) + |h(x)|^2 / 2
    + V_x e d_known <= -sigma(x)}``: the unknown disturbance ``w`` is attenuated with
    gain ``gamma`` from ``w`` to the output ``y = h(x)`` (finite-gain L2 stability,
    Proposition III); a known part ``d_known`` of the disturbance enters as drift. Every
    law of :class:`CLFProblem` then becomes its H-infinity version; the GPMN law without
    input constraints is the document's closed form (eq. 35):

        ``u = xi - [V_x f + |V_x e|^2/(2 gamma^2) + |h|^2/2 + V_x e d_known + a.xi
        + sigma] a' / |a|^2`` if the bracket is positive, else ``u = xi``.

    Parameters
    ----------
    model, clf
        As for :class:`CLFProblem`.
    gamma : float
        Attenuation level, positive.
    e : callable or array_like
        Disturbance input matrix: ``e(X (B, n)) -> (B, n, q)`` or a constant ``(n, q)``.
    h : callable, optional
        Penalised output ``h(X (B, n)) -> (B, p)``; omitted: ``h = 0``.
    d_known : array_like, optional
        Known part of the disturbance, shape ``(q,)``.
    **limits
        ``u_bound``, ``u_box``, ``on_empty`` of :class:`CLFProblem`.
    """

    def __init__(
        self, model: ControlAffineModel, clf: QuadraticCLF, gamma: float,
        e: Callable[[np.ndarray], np.ndarray] | np.ndarray,
        h: Callable[[np.ndarray], np.ndarray] | None = None,
        d_known: Any = None, **limits: Any,
    ) -> None:
        super().__init__(model, clf, **limits)
        if not (np.isfinite(gamma) and gamma > 0):
            raise ControllerError(f"gamma must be positive, got {gamma}")
        self.gamma = float(gamma)
        self._e_constant: np.ndarray | None = None
        if callable(e):
            self.e = e
        else:
            emat = np.asarray(e, dtype=float)
            if emat.ndim != 2 or emat.shape[0] != clf.n:
                raise ControllerError(f"e must have shape ({clf.n}, q), got {emat.shape}")
            self._e_constant = emat
            self.e = lambda x: np.broadcast_to(emat, (x.shape[0],) + emat.shape)
        self.h = h
        self.d_known = None if d_known is None else np.asarray(d_known, dtype=float)

    def tightening(self, x: np.ndarray) -> np.ndarray:
        """``|V_x e|^2 / (2 gamma^2) + |h|^2 / 2 + V_x e d_known`` at ``x (B, n)``."""
        x = np.asarray(x, dtype=float)
        emat = np.asarray(self.e(x), dtype=float)
        if emat.ndim != 3 or emat.shape[:2] != x.shape:
            raise ControllerError(f"e(x) must have shape (B, {x.shape[1]}, q), got {emat.shape}")
        vxe = np.einsum("bn,bnq->bq", self.clf.gradient(x), emat)
        out = np.sum(vxe * vxe, axis=1) / (2.0 * self.gamma**2)
        if self.h is not None:
            hx = np.asarray(self.h(x), dtype=float).reshape(x.shape[0], -1)
            out = out + 0.5 * np.sum(hx * hx, axis=1)
        if self.d_known is not None:
            out = out + vxe @ as_vector(self.d_known, emat.shape[2], "d_known")
        return out

    def symbolic_tightening(self, x: Any, vx: Any) -> Any:
        """:meth:`tightening` at a CasADi column ``x`` (``e`` and ``h`` must take CasADi
        symbols, e.g. written with :mod:`plantlab.plants.arrays`)."""
        import casadi

        emat = casadi.DM(self._e_constant) if self._e_constant is not None else self.e(x)
        vxe = casadi.mtimes(casadi.SX(emat).T, vx)
        out = casadi.dot(vxe, vxe) / (2.0 * self.gamma**2)
        if self.h is not None:
            hx = casadi.vec(casadi.SX(self.h(x)))
            out = out + 0.5 * casadi.dot(hx, hx)
        if self.d_known is not None:
            out = out + casadi.dot(vxe, casadi.DM(self.d_known))
        return out

    def describe(self) -> dict[str, Any]:
        """Adds ``gamma`` and ``d_known``."""
        out = super().describe()
        out.update(gamma=self.gamma,
                   d_known=None if self.d_known is None else self.d_known.tolist())
        return out
def project_rows(
    a: np.ndarray, b: np.ndarray, xi: np.ndarray, u_bound: float | None = None,
    u_box: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Row ``i`` of ``xi (B, m)`` projected exactly onto ``{u : a_i.u <= b_i} ∩ U``.

    ``U`` is everything, the ball ``|u| <= u_bound`` or the box ``u_box = (lo, hi)``.

    - no ``U``: ``u = xi - max(a.xi - b, 0) a / |a|^2``;
    - ball: if the ball projection lies in the halfspace, or the halfspace projection in
      the ball, that point; otherwise both are active and the answer lies on the sphere
      ``{a.u = b, |u| = R}`` (centre ``c = b a/|a|^2``, radius ``sqrt(R^2 - |c|^2)`` in
      the hyperplane): ``u = c + r w/|w|`` with ``w`` the part of ``xi`` orthogonal to ``a``;
    - box: an interval for one input; for several, the exact KKT multiplier search of
      :func:`_halfspace_box`.

    Where the set is empty (``b_i < min_{u in U} a_i.u``) row ``i`` gets the point of
    ``U`` minimising ``a_i.u`` (the steepest decrease of ``V``) and is flagged.

    Returns
    -------
    u : ndarray, shape (B, m)
    empty : ndarray of bool, shape (B,)
    """
    a, b, xi = np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(xi, dtype=float)
    aa = np.einsum("bm,bm->b", a, a)
    flat = aa <= _A_ZERO
    if u_bound is None and u_box is None:  # the hot path of the predictions
        excess = np.maximum(np.einsum("bm,bm->b", xi, a) - b, 0.0)
        step = np.divide(excess, aa, out=np.zeros_like(aa), where=~flat)
        return xi - step[:, None] * a, flat & (b < 0.0)
    safe = np.where(flat, 1.0, aa)
    empty = b < _min_over_u_rows(a, u_bound, u_box) - 1e-12 * (1.0 + np.abs(b))
    if xi.shape[1] == 1:  # one input: a ball is an interval too
        lo, hi = u_box if u_box is not None else (np.array([-u_bound]), np.array([u_bound]))
        out = _halfspace_interval(a[:, 0], b, xi[:, 0], lo, hi)[:, None]
    elif u_bound is not None:
        out = _halfspace_ball(a, b, aa, safe, xi, u_bound)
    else:
        out = np.stack([_halfspace_box(ar, br, xr, *u_box) if not (e or f)
                        else np.clip(xr, *u_box)
                        for ar, br, xr, e, f in zip(a, b, xi, empty, flat, strict=True)])
    if np.any(empty):
        out[empty] = _steepest(a[empty], xi[empty], u_bound, u_box)
    return out, empty


def _min_over_u(a: np.ndarray, u_bound: float | None, u_box) -> float:
    """``min_{u in U} a.u`` for one ``a``."""
    return float(_min_over_u_rows(np.atleast_2d(a), u_bound, u_box)[0])


def _min_over_u_rows(a: np.ndarray, u_bound: float | None, u_box) -> np.ndarray:
    """``min_{u in U} a_i.u`` per row (``-inf`` without ``U`` unless ``a_i = 0``)."""
    if u_bound is not None:
        return -u_bound * np.sqrt(np.sum(a * a, axis=1))
    if u_box is not None:
        return np.sum(np.minimum(a * u_box[0], a * u_box[1]), axis=1)
    return np.where(np.sum(a * a, axis=1) <= _A_ZERO, 0.0, -np.inf)


def _steepest(a: np.ndarray, xi: np.ndarray, u_bound: float | None, u_box) -> np.ndarray:
    """``argmin_{u in U} a_i.u`` per row for a ball or a box ``U`` (``xi`` projected onto
    ``U`` where ``a_i = 0``)."""
    norm = np.sqrt(np.sum(a * a, axis=1, keepdims=True))
    if u_bound is not None:
        return np.where(norm > 0, -u_bound * a / np.where(norm > 0, norm, 1.0),
                        _into_ball(xi, u_bound))
    return np.where(a > 0, u_box[0], np.where(a < 0, u_box[1], np.clip(xi, *u_box)))


def _into_ball(u: np.ndarray, radius: float) -> np.ndarray:
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    return u * np.minimum(1.0, radius / np.maximum(norm, 1e-300))


def _halfspace_ball(a: np.ndarray, b: np.ndarray, aa: np.ndarray, safe: np.ndarray,
                    xi: np.ndarray, radius: float) -> np.ndarray:
    """Rows of ``xi`` onto ``{a_i.u <= b_i} ∩ {|u| <= radius}`` (nonempty rows)."""
    ball = _into_ball(xi, radius)
    excess = np.maximum(np.sum(xi * a, axis=1) - b, 0.0)
    half = xi - np.where(aa > _A_ZERO, excess / safe, 0.0)[:, None] * a
    ball_ok = np.sum(ball * a, axis=1) <= b
    out = np.where(ball_ok[:, None], ball, half)
    both = ~ball_ok & (np.linalg.norm(half, axis=1) > radius)
    if np.any(both):
        ab, bb, sb, xb = a[both], b[both], safe[both], xi[both]
        centre = (bb / sb)[:, None] * ab
        r = np.sqrt(np.maximum(radius**2 - bb * bb / sb, 0.0))
        w = xb - (np.sum(xb * ab, axis=1) / sb)[:, None] * ab
        wn = np.linalg.norm(w, axis=1)
        small = wn <= 1e-12 * np.maximum(np.linalg.norm(xb, axis=1), 1.0)
        if np.any(small):
            w[small] = [_orthogonal_unit(row) for row in ab[small]]
            wn[small] = 1.0
        out[both] = centre + r[:, None] * w / wn[:, None]
    return out


def _halfspace_interval(a: np.ndarray, b: np.ndarray, xi: np.ndarray, lo: np.ndarray,
                        hi: np.ndarray) -> np.ndarray:
    """One input: ``xi`` clipped to ``[lo, hi] ∩ {a u <= b}`` (an interval) per row."""
    with np.errstate(divide="ignore", invalid="ignore"):
        edge = b / a
    upper = np.where(a > 0, np.minimum(hi[0], edge), hi[0])
    lower = np.where(a < 0, np.maximum(lo[0], edge), lo[0])
    return np.clip(xi, lower, np.maximum(lower, upper))


def _halfspace_box(a: np.ndarray, b: float, xi: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray) -> np.ndarray:
    """``xi`` projected onto ``{a.u <= b} ∩ [lo, hi]`` (a nonempty set).

    KKT: ``u(lam) = clip(xi - lam a, lo, hi)`` with the halfspace multiplier
    ``lam >= 0``; ``phi(lam) = a.u(lam)`` is nonincreasing and piecewise linear with
    breakpoints where a coordinate reaches a bound, so the root of ``phi(lam) = b``
    is found exactly by evaluating ``phi`` at the sorted breakpoints and solving the
    linear piece that brackets ``b``.
    """
    u0 = np.clip(xi, lo, hi)
    if a @ u0 <= b:
        return u0
    nz = a != 0
    breaks = np.concatenate([(xi[nz] - lo[nz]) / a[nz], (xi[nz] - hi[nz]) / a[nz]])
    breaks = np.unique(np.concatenate([[0.0], breaks[breaks > 0]]))
    u = np.clip(xi[None, :] - breaks[:, None] * a[None, :], lo, hi)
    phi = u @ a
    k = int(np.searchsorted(-phi, -b, side="left"))  # first breakpoint with phi <= b
    if k == breaks.size:  # b equals the box minimum up to the emptiness tolerance
        return u[-1]
    l0, l1, p0, p1 = breaks[k - 1], breaks[k], phi[k - 1], phi[k]
    lam = l1 if p0 == p1 else l0 + (p0 - b) * (l1 - l0) / (p0 - p1)
    return np.clip(xi - lam * a, lo, hi)


def _orthogonal_unit(a: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to ``a`` (needs ``a.size >= 2``)."""
    basis = np.eye(a.size)[np.argmin(np.abs(a))]
    w = basis - (basis @ a) / (a @ a) * a
    return w / np.linalg.norm(w)
