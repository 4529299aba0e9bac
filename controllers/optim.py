"""Quasi-Newton minimisation for real-time predictive control: BFGS and a soft line search.

:func:`minimize_bfgs` is the quasi-Newton algorithm of Sørensen et al. (1999), section 3:
BFGS on the inverse Hessian, ``B0 = I``, update

``B = (I - s y'/(y's)) B (I - y s'/(y's)) + s s'/(y's)``  (skipped when ``y's <= 0``),

stop when ``|x_{i+1} - x_i|_inf < step_tol`` (the document's test) or when the projected
gradient vanishes, with hard caps on iterations and on criterion evaluations (real-time
safety). Before the first update after a (re)start ``B`` is rescaled to
``(y's / y'y) I`` (Nocedal & Wright, eq. 6.20) so that the unit step of the second
iteration has the right length whatever the units of ``x``; ``scale_initial=False`` keeps the
document's plain ``B = I``.

:func:`soft_line_search` is the document's line search (Madsen 1984): conditions

- (24) ``J(x + l f) <= J(x) + c1 l f'G(x)`` (sufficient decrease) and
- (25) ``f'G(x + l f) >= beta f'G(x)`` (the slope has flattened enough),

step 0 ``l = 1`` on ``[0, 1]``, doubling while (24) holds but (25) fails, otherwise the
minimiser of the quadratic through ``J(a)``, the slope at ``a`` and ``J(b)`` (bisection if it
falls within 10 % of an end of ``[a, b]``), shrinking the interval by (24).

Linear inequality constraints ``A x <= b`` (input magnitude and rate limits) are handled
inside the optimisation by an active-set method, not by clipping: the working set holds the
constraints the iterate sits on; the search direction is the BFGS direction restricted to
their null space, ``f = -(B - B A' (A B A')^-1 A B) G``; the line search never steps past
the first inactive constraint it would cross (that constraint then joins the working set);
a working constraint whose least-squares Lagrange multiplier ``-(A A')^-1 A G`` is negative
is released (Rosen's gradient projection rule, which makes the next direction feasible).
``B`` is reset to a scaled identity whenever the working set changes. With box constraints
the multiplier test reduces to the sign of the gradient entry, and the direction has zero
entries on the active variables (a projected quasi-Newton method).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable

import numpy as np

#: ``fun(x) -> (J, G)``: criterion and gradient at ``x``
Objective = Callable[[np.ndarray], tuple[float, np.ndarray]]

#: interpolation safeguard: the quadratic's minimiser must lie this far inside ``[a, b]``
SAFEGUARD = 0.1


@dataclasses.dataclass(frozen=True)
class LinearConstraints:
    """Linear inequality constraints ``a @ x <= b`` (rows are constraints)."""

    a: np.ndarray
    b: np.ndarray

    @classmethod
    def box(cls, lower: np.ndarray, upper: np.ndarray) -> LinearConstraints:
        """``lower <= x <= upper`` as ``[I; -I] x <= [upper; -lower]``."""
        n = len(lower)
        eye = np.eye(n)
        return cls(np.vstack([eye, -eye]), np.r_[np.asarray(upper, float),
                                                 -np.asarray(lower, float)])

    def violation(self, x: np.ndarray) -> float:
        """Largest ``a x - b`` (<= 0 when ``x`` is feasible)."""
        return float(np.max(self.a @ x - self.b, initial=-np.inf))


@dataclasses.dataclass
class LineSearchResult:
    """Outcome of :func:`soft_line_search`.

    ``status`` is ``"wolfe"`` ((24) and (25) hold), ``"blocked"`` ((24) holds at
    ``max_step``, the step a constraint allows), ``"capped"`` (evaluation cap: the best
    step satisfying (24) so far) or ``"failed"`` (no step satisfying (24) found;
    ``step = 0`` and ``value``/``grad`` are those at ``x``).
    """

    step: float
    value: float
    grad: np.ndarray
    evaluations: int
    status: str


@dataclasses.dataclass
class OptimResult:
    """Outcome of :func:`minimize_bfgs` (``x`` is the best point found, always feasible)."""

    x: np.ndarray
    value: float
    grad: np.ndarray
    iterations: int
    evaluations: int
    status: str
    active: list[int]
    inverse_hessian: np.ndarray

    @property
    def cap_hit(self) -> bool:
        """The iteration or evaluation cap ended the search."""
        return self.status in ("max_iterations", "max_evaluations")


def soft_line_search(
    fun: Objective,
    x: np.ndarray,
    direction: np.ndarray,
    value: float,
    grad: np.ndarray,
    *,
    max_step: float = math.inf,
    c1: float = 1e-4,
    beta: float = 0.9,
    max_evaluations: int = 10,
) -> LineSearchResult:
    """Soft line search along ``direction`` from ``x`` (conditions (24), (25)).

    Parameters
    ----------
    fun : callable
        ``fun(x) -> (J, G)``.
    x, direction : ndarray
        Start and search direction (a descent direction: ``direction @ grad < 0``).
    value, grad : float, ndarray
        ``J(x)`` and ``G(x)``.
    max_step : float
        Largest step allowed (the first constraint crossed); ``inf`` when unconstrained.
    c1 : float
        Sufficient-decrease parameter of (24), in ``(0, 0.5)``.
    beta : float
        Slope parameter of (25), in ``(c1, 1)``.
    max_evaluations : int
        Hard cap on criterion evaluations.

    Returns
    -------
    LineSearchResult
    """
    slope0 = float(direction @ grad)
    failed = LineSearchResult(0.0, value, grad, 0, "failed")
    if not slope0 < 0.0 or max_step <= 0.0:
        return failed
    if max_evaluations < 1:
        failed.status = "capped"
        return failed
    a, value_a, slope_a, grad_a = 0.0, value, slope0, grad
    step = min(1.0, max_step)
    expanding = True
    evaluations = 0
    while True:
        value_l, grad_l = fun(x + step * direction)
        evaluations += 1
        slope_l = float(direction @ grad_l)
        decrease = value_l <= value + c1 * step * slope0  # (24); False for NaN
        if decrease and slope_l >= beta * slope0:  # (25)
            return LineSearchResult(step, value_l, grad_l, evaluations, "wolfe")
        if decrease:
            a, value_a, slope_a, grad_a = step, value_l, slope_l, grad_l
            if expanding and step >= max_step:
                return LineSearchResult(step, value_l, grad_l, evaluations, "blocked")
        else:
            expanding = False
            b, value_b = step, value_l
        if evaluations >= max_evaluations:
            break
        if expanding:
            step = min(2.0 * step, max_step)
            continue
        width = b - a
        if width <= 1e-12 * b:
            break
        curvature = (value_b - value_a - slope_a * width) / width**2
        trial = a - slope_a / (2.0 * curvature) if curvature > 0 else a + 0.5 * width
        if min(trial - a, b - trial) >= SAFEGUARD * width:
            step = trial
        else:
            step = a + 0.5 * width
    if a > 0.0:
        return LineSearchResult(a, value_a, grad_a, evaluations, "capped")
    return LineSearchResult(0.0, value, grad, evaluations, "failed")


class _WorkingSet:
    """Active constraints of :func:`minimize_bfgs` and the projections they define."""

    def __init__(self, constraints: LinearConstraints | None, x: np.ndarray, tol: float) -> None:
        self.constraints = constraints
        self.rows: list[int] = []
        if constraints is not None:
            for i in np.flatnonzero(constraints.b - constraints.a @ x <= tol):
                self.add(int(i))

    def add(self, i: int) -> bool:
        """Add constraint ``i`` unless it is linearly dependent on the working set."""
        row = self.constraints.a[i]
        if self.rows:
            active = self.constraints.a[self.rows]
            coef = np.linalg.lstsq(active.T, row, rcond=None)[0]
            if np.linalg.norm(row - active.T @ coef) <= 1e-10 * np.linalg.norm(row):
                return False
        self.rows.append(i)
        return True

    def multipliers(self, grad: np.ndarray) -> np.ndarray:
        """Least-squares multipliers ``lam`` of ``grad + A' lam = 0`` (``>= 0`` at a KKT point)."""
        active = self.constraints.a[self.rows]
        return np.linalg.solve(active @ active.T, -(active @ grad))

    def direction(self, h: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """Quasi-Newton direction in the null space of the working constraints."""
        hg = h @ grad
        if not self.rows:
            return -hg
        active = self.constraints.a[self.rows]
        ha = h @ active.T
        return -(hg - ha @ np.linalg.solve(active @ ha, active @ hg))

    def max_step(self, x: np.ndarray, direction: np.ndarray) -> tuple[float, int]:
        """Largest step before an inactive constraint is crossed, and that constraint."""
        if self.constraints is None:
            return math.inf, -1
        rate = self.constraints.a @ direction
        rate[self.rows] = 0.0
        blocking = np.flatnonzero(rate > 1e-12 * np.abs(direction).max())
        if blocking.size == 0:
            return math.inf, -1
        slack = np.maximum(self.constraints.b[blocking] - self.constraints.a[blocking] @ x, 0.0)
        steps = slack / rate[blocking]
        j = int(np.argmin(steps))
        return float(steps[j]), int(blocking[j])


def minimize_bfgs(
    fun: Objective,
    x0: np.ndarray,
    *,
    constraints: LinearConstraints | None = None,
    step_tol: float = 1e-4,
    grad_tol: float = 1e-9,
    max_iterations: int = 20,
    max_evaluations: int = 40,
    c1: float = 1e-4,
    beta: float = 0.9,
    line_search_evaluations: int = 10,
    scale_initial: bool = True,
    inverse_hessian: np.ndarray | None = None,
) -> OptimResult:
    """Minimise ``fun`` by BFGS with the soft line search (see the module docstring).

    Parameters
    ----------
    fun : callable
        ``fun(x) -> (J, G)``.
    x0 : ndarray
        Start (the warm start); must satisfy ``constraints`` (to 1e-9).
    constraints : LinearConstraints, optional
        ``A x <= b``, handled by the active-set method of the module docstring.
    step_tol : float
        Stop when a quasi-Newton step has ``|dx|_inf < step_tol`` (the document's test; not
        applied to a step taken with a fresh ``B = gamma I``, whose length only reflects
        the gradient's, nor to a step ended by a constraint).
    grad_tol : float
        Stop when the projected gradient has ``|.|_inf <= grad_tol`` (and no multiplier
        is below ``-grad_tol``).
    max_iterations, max_evaluations : int
        Hard caps on iterations (line searches) and on criterion evaluations (the first
        evaluation at ``x0`` included).
    c1, beta : float
        Line-search parameters of (24) and (25).
    line_search_evaluations : int
        Cap on evaluations within one line search.
    scale_initial : bool
        Rescale ``B`` to ``(y's / y'y) I`` before the first update after a (re)start.
    inverse_hessian : ndarray, optional
        Initial ``B`` (symmetric positive definite), e.g. the previous sample's final one;
        default ``I``. It is not rescaled; a working-set change still resets ``B``.

    Returns
    -------
    OptimResult
        Status ``"converged_step"``, ``"converged_grad"``, ``"line_search_failed"``,
        ``"max_iterations"`` or ``"max_evaluations"``.
    """
    x = np.array(x0, dtype=float)
    n = x.size
    if constraints is not None and constraints.violation(x) > 1e-9:
        raise ValueError("minimize_bfgs: x0 violates the constraints")
    value, grad = fun(x)
    evaluations, iterations = 1, 0
    working = _WorkingSet(constraints, x, 1e-12 * (1.0 + np.abs(x).max(initial=0.0)))
    identity = np.eye(n)
    if inverse_hessian is None:
        h, fresh = identity.copy(), True
    else:
        h, fresh = np.array(inverse_hessian, dtype=float), False
    gamma = 1.0
    status = "max_iterations"
    while iterations < max_iterations:
        lam = working.multipliers(grad) if working.rows else None
        while lam is not None and lam.min() < -grad_tol:
            working.rows.pop(int(np.argmin(lam)))
            h, fresh = gamma * identity, True
            lam = working.multipliers(grad) if working.rows else None
        projected = grad if lam is None else grad + constraints.a[working.rows].T @ lam
        if np.abs(projected).max() <= grad_tol:  # False for NaN
            status = "converged_grad"
            break
        if evaluations >= max_evaluations:
            status = "max_evaluations"
            break
        scaled = not fresh  # a step of a fresh B = gamma I says little about convergence
        direction = working.direction(h, grad)
        max_step, blocking = working.max_step(x, direction)
        if max_step <= 0.0:  # on an inactive constraint: make it active, no step
            iterations += 1
            working.add(blocking)
            h, fresh = gamma * identity, True
            continue
        search = soft_line_search(
            fun, x, direction, value, grad, max_step=max_step, c1=c1, beta=beta,
            max_evaluations=min(line_search_evaluations, max_evaluations - evaluations))
        evaluations += search.evaluations
        if search.step == 0.0:
            if search.status == "capped" or evaluations >= max_evaluations:
                status = "max_evaluations"
                break
            if fresh:
                status = "line_search_failed"
                break
            h, fresh = gamma * identity, True  # retry along the (projected) gradient
            continue
        iterations += 1
        s = search.step * direction
        y = search.grad - grad
        x = x + s
        value, grad = search.value, search.grad
        blocked = blocking >= 0 and search.step >= max_step
        if blocked:
            working.add(blocking)
            h, fresh = gamma * identity, True
        else:
            ys = float(y @ s)
            if ys > 0.0:
                gamma = ys / float(y @ y)
                if fresh and scale_initial:
                    h = gamma * identity
                rho = 1.0 / ys
                hy = h @ y
                # outer products by broadcasting: for n = 2 np.outer's cost is its call
                column = s[:, None]
                h += (rho * rho * float(y @ hy) + rho) * (column * s) \
                    - rho * (column * hy + hy[:, None] * s)
                fresh = False
            if scaled and np.abs(s).max() < step_tol:
                status = "converged_step"
                break
    return OptimResult(x, float(value), grad, iterations, evaluations, status,
                       list(working.rows), h)


#: :func:`minimize_bfgs`'s keyword arguments and their defaults (for its compiled twin,
#: :func:`controllers.nngpc_kernel.solve`)
BFGS_DEFAULTS = {name: p.default for name, p in inspect.signature(minimize_bfgs).parameters.items()
                 if p.kind is inspect.Parameter.KEYWORD_ONLY}
