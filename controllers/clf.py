"""Control Lyapunov functions and the (generalised) pointwise min-norm laws (SPEC §2).

For ``x' = f(x) + g(x) u`` and a CLF ``V`` with rate ``sigma(x) > 0`` the admissible set

    ``K_V(x) = {u : V_x (f + g u) <= -sigma(x)} = {u : a.u <= b}``,
    ``a = V_x g``, ``b = -sigma(x) - V_x f``,

is a halfspace. Every law here returns a point of ``K_V(x) ∩ U`` (``U`` the input set:
everything, a Euclidean ball ``|u| <= u_bound`` or a box), so each is stabilising:

- PMN: the min-norm point of ``K_V ∩ U``;
- GPMN: the point of ``K_V ∩ U`` nearest to a guide value ``xi(x, theta)``;
- H-infinity GPMN (the document's eq. 33-35): the same projection onto the smaller
  halfspace of the H-infinity CLF condition (see :meth:`CLFProblem.hinf_constraint`).

The projections are exact closed forms (halfspace ∩ ball) or an exact piecewise-linear
multiplier search (halfspace ∩ box).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from controllers.base import ControllerError, as_matrix, as_vector
from plants.nominal import ControlAffineModel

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
        return 2.0 * np.asarray(x, dtype=float) @ self.p

    def sigma(self, x: np.ndarray) -> np.ndarray:
        """Rate ``sigma(x) = sigma_scale |x|^2``, shape ``(...)``."""
        x = np.asarray(x, dtype=float)
        return self.sigma_scale * np.sum(x * x, axis=-1)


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
    """

    def __init__(
        self,
        model: ControlAffineModel,
        clf: QuadraticCLF,
        u_bound: float | None = None,
        u_box: tuple[Any, Any] | None = None,
    ) -> None:
        self.model = model
        self.clf = clf
        self.m = len(model.input_names)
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
        """``K_V(x) = {u : a.u <= b}``, ``a = V_x g`` (shape ``(m,)``), ``b = -sigma - V_x f``."""
        x = np.asarray(x, dtype=float)
        vx = self.clf.gradient(x)
        a = vx @ np.asarray(self.model.g(x), dtype=float)
        b = -float(self.clf.sigma(x)) - float(vx @ np.asarray(self.model.f(x), dtype=float))
        return a, b

    def hinf_constraint(
        self,
        x: np.ndarray,
        gamma: float,
        e: Callable[[np.ndarray], np.ndarray] | np.ndarray,
        h: Callable[[np.ndarray], np.ndarray] | None = None,
        d_known: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        """H-infinity CLF condition (document eq. 34) for ``x' = f + g u + e(x) (d_known + w)``.

        ``K_V^H(x) = {u : V_x (f + e d_known + g u) + |V_x e|^2 / (2 gamma^2) + |h|^2 / 2
        <= -sigma(x)}``: the unknown part ``w`` is attenuated with gain ``gamma`` from ``w``
        to the output ``y = h(x)`` (finite-gain L2 stability, Proposition III); the known
        part ``d_known`` of the disturbance (SPEC §2 Ex. 3: the constant 3 m/s^2) enters as
        drift, which adds the robust compensation for partially known disturbances.

        Parameters
        ----------
        x : array_like, shape (n,)
        gamma : float
            Attenuation level, positive.
        e : callable or array_like
            Disturbance input matrix ``e(x)``, shape ``(n, q)`` (``l(x)`` in the document).
        h : callable, optional
            Penalised output ``h(x)`` (shape ``(p,)``); omitted: ``h = 0``.
        d_known : array_like, optional
            Known part of the disturbance, shape ``(q,)``.

        Returns
        -------
        a : ndarray, shape (m,)
        b : float
        """
        if not gamma > 0:
            raise ControllerError(f"gamma must be positive, got {gamma}")
        x = np.asarray(x, dtype=float)
        a, b = self.constraint(x)
        emat = np.asarray(e(x) if callable(e) else e, dtype=float)
        if emat.ndim != 2 or emat.shape[0] != x.size:
            raise ControllerError(f"e(x) must have shape ({x.size}, q), got {emat.shape}")
        vxe = self.clf.gradient(x) @ emat
        b -= float(vxe @ vxe) / (2.0 * gamma**2)
        if h is not None:
            hx = np.asarray(h(x), dtype=float)
            b -= 0.5 * float(hx @ hx)
        if d_known is not None:
            b -= float(vxe @ as_vector(d_known, emat.shape[1], "d_known"))
        return a, b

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
            If ``{a.u <= b} ∩ U`` is empty.
        """
        a = np.asarray(a, dtype=float)
        xi = np.asarray(xi, dtype=float)
        if xi.shape[-1] != self.m or xi.ndim > 2:
            raise ControllerError(
                f"xi must have shape ({self.m},) or (B, {self.m}), got {xi.shape}"
            )
        batch = np.atleast_2d(xi)
        aa = float(a @ a)
        if aa <= _A_ZERO:
            if b < 0:
                raise ControllerError(
                    f"admissible set K_V(x) ∩ U is empty (V_x g = 0, V_x f + sigma = {-b:.3g} > 0)"
                )
            out = self._project_u(batch)
        elif self.u_box is not None:
            out = np.stack([self._halfspace_box(a, b, row) for row in batch])
        elif self.u_bound is not None:
            out = self._halfspace_ball(a, b, aa, batch)
        else:
            excess = np.maximum(batch @ a - b, 0.0)
            out = batch - np.outer(excess / aa, a)
        return out.reshape(xi.shape)

    def _project_u(self, u: np.ndarray) -> np.ndarray:
        """Projection of the rows of ``u`` onto ``U``."""
        if self.u_box is not None:
            return np.clip(u, *self.u_box)
        if self.u_bound is not None:
            norm = np.linalg.norm(u, axis=-1, keepdims=True)
            return u * np.minimum(1.0, self.u_bound / np.maximum(norm, 1e-300))
        return u.copy()

    def _halfspace_ball(self, a: np.ndarray, b: float, aa: float, xi: np.ndarray) -> np.ndarray:
        """Rows of ``xi`` projected onto ``{a.u <= b} ∩ {|u| <= R}``.

        With ``R = u_bound``: nonempty iff ``b >= -R |a|``. If the ball projection lies in
        the halfspace, or the halfspace projection lies in the ball, that point is the
        answer. Otherwise both constraints are active: the answer lies on the sphere
        ``{a.u = b, |u| = R}`` with centre ``c = b a / |a|^2`` and radius
        ``r = sqrt(R^2 - |c|^2)`` in the hyperplane, and minimising ``|u - xi|`` there means
        maximising ``u.xi``: ``u = c + r w / |w|`` with ``w`` the part of ``xi``
        orthogonal to ``a`` (any unit ``w`` ⊥ ``a`` if that part vanishes).
        """
        radius = self.u_bound
        norm_a = np.sqrt(aa)
        if b < -radius * norm_a * (1.0 + 1e-12):
            raise ControllerError(
                f"admissible set K_V(x) ∩ U is empty: min over |u| <= {radius:g} of "
                f"V_x g u = {-radius * norm_a:.6g} > {b:.6g} = -sigma - V_x f"
            )
        ball = self._project_u(xi)
        half = xi - np.outer(np.maximum(xi @ a - b, 0.0) / aa, a)
        out = np.where((ball @ a <= b)[:, None], ball, half)
        both = (ball @ a > b) & (np.linalg.norm(half, axis=1) > radius)
        if np.any(both):
            centre = (b / aa) * a
            r = np.sqrt(max(radius**2 - b * b / aa, 0.0))
            w = xi[both] - np.outer(xi[both] @ a / aa, a)
            wn = np.linalg.norm(w, axis=1)
            small = wn <= 1e-12 * np.maximum(np.linalg.norm(xi[both], axis=1), 1.0)
            if np.any(small):
                w[small] = _orthogonal_unit(a)
                wn[small] = 1.0
            out[both] = centre + r * w / wn[:, None]
        return out

    def _halfspace_box(self, a: np.ndarray, b: float, xi: np.ndarray) -> np.ndarray:
        """``xi`` projected onto ``{a.u <= b} ∩ [lo, hi]``.

        KKT: ``u(lam) = clip(xi - lam a, lo, hi)`` with the halfspace multiplier
        ``lam >= 0``; ``phi(lam) = a.u(lam)`` is nonincreasing and piecewise linear with
        breakpoints where a coordinate reaches a bound, so the root of ``phi(lam) = b``
        is found exactly by evaluating ``phi`` at the sorted breakpoints and solving the
        linear piece that brackets ``b``.
        """
        lo, hi = self.u_box
        u0 = np.clip(xi, lo, hi)
        if a @ u0 <= b:
            return u0
        if np.sum(np.minimum(a * lo, a * hi)) > b + 1e-12 * (1.0 + abs(b)):
            raise ControllerError(
                "admissible set K_V(x) ∩ U is empty: min over the input box of V_x g u "
                f"= {np.sum(np.minimum(a * lo, a * hi)):.6g} > {b:.6g} = -sigma - V_x f"
            )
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

    def hinf_gpmn(
        self,
        x: np.ndarray,
        xi: np.ndarray,
        gamma: float,
        e: Callable[[np.ndarray], np.ndarray] | np.ndarray,
        h: Callable[[np.ndarray], np.ndarray] | None = None,
        d_known: np.ndarray | None = None,
    ) -> np.ndarray:
        """H-infinity GPMN (document eq. 33-35): ``argmin_{u in K_V^H(x) ∩ U} |u - xi|``.

        Unconstrained closed form (eq. 35), with ``a = V_x g``:

            ``u = xi - [V_x f + |V_x e|^2/(2 gamma^2) + |h|^2/2 + V_x e d_known + a.xi
            + sigma] a' / |a|^2`` if the bracket is positive, else ``u = xi``.

        ``xi`` may be one guide value ``(m,)`` or a batch ``(B, m)``; see
        :meth:`hinf_constraint` for the other arguments.
        """
        a, b = self.hinf_constraint(x, gamma, e, h, d_known)
        return self.project(a, b, xi)

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable description."""
        return {
            "clf_p": self.clf.p.tolist(),
            "sigma_scale": self.clf.sigma_scale,
            "u_bound": self.u_bound,
            "u_box": None if self.u_box is None else [v.tolist() for v in self.u_box],
        }


def _orthogonal_unit(a: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to ``a`` (needs ``a.size >= 2``)."""
    basis = np.eye(a.size)[np.argmin(np.abs(a))]
    w = basis - (basis @ a) / (a @ a) * a
    return w / np.linalg.norm(w)
