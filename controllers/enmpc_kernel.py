"""The ENMPC horizon cost as one compiled (numba) kernel.

:meth:`plantlab.controllers.enmpc.ENMPC.reference_horizon_cost` in numpy costs a
millisecond or more per batch whatever its size (numpy's per-call overhead over ``N``
prediction steps); this kernel runs the same criterion candidate by candidate in machine
code. Each prediction step is two generated halves (:func:`step_functions`, traced on
CasADi symbols from the model's, the CLF problem's and the stage cost's own definitions
and compiled by :mod:`plantlab.plants.compiled`): the model, the quadratic CLF's halfspace
``K_V`` (with the H-infinity tightening) and the Bernstein guide; then the Euler step and
the stage cost. Between them, the exact GPMN projection onto ``K_V`` intersected with
nothing, an interval (one input), a ball or a box (the steepest-decrease point where the
set is empty) is written here in numba. The numpy path stays as the reference the tests
compare this with.

Numba was chosen over JAX's ``jit`` by measurement (docs/benchmarks.md): on the pendulum's
64-candidate batch at T = 1.5 s, JAX on this CPU took about 0.23 ms (XLA's per-operation
cost on tiny arrays), a hand-written scalar numba loop about 0.03 ms, this generated one
0.06 ms.

:func:`horizon_kernel` returns the kernel for an :class:`ENMPC` when its pieces have a
compiled form (:func:`unsupported` says why not otherwise).
"""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi
import numba
import numpy as np

from plantlab.controllers.base import ControllerError
from plantlab.controllers.clf import _A_ZERO, CLFProblem, QuadraticCLF
from plantlab.controllers.guides import BernsteinGuide
from plantlab.plants.compiled import HEADER, load_generated, njit_source, symbolic_model
from plantlab.plants.errors import PlantError

NONE, INTERVAL, BALL, BOX = 0, 1, 2, 3
"""Input sets ``U`` of the projection: everything, an interval (one input, a ball or a
box), a Euclidean ball, a box."""

_JIT = {"cache": True, "error_model": "numpy", "inline": "always"}
_CALLED = {"cache": True, "error_model": "numpy"}  # rare paths: linked, not inlined


@numba.njit(**_JIT)
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    out = 0.0
    for i in range(a.shape[0]):
        out += a[i] * b[i]
    return out


@numba.njit(**_JIT)
def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


@numba.njit(**_JIT)
def _box_like(kind: int, radius: float) -> bool:
    """Whether ``U`` is a box (an interval from a box has ``radius = 0``; from a ball,
    its radius): the box's formulas apply, else the ball's."""
    return kind == BOX or (kind == INTERVAL and radius <= 0.0)


@numba.njit(**_CALLED)
def _steepest(a: np.ndarray, xi: np.ndarray, kind: int, radius: float, lo: np.ndarray,
              hi: np.ndarray, u: np.ndarray) -> None:
    """``argmin_{u in U} a.u`` (``xi`` projected onto ``U`` where ``a = 0``)."""
    m = a.shape[0]
    if _box_like(kind, radius):
        for j in range(m):
            u[j] = lo[j] if a[j] > 0 else (hi[j] if a[j] < 0 else _clip(xi[j], lo[j], hi[j]))
        return
    norm = math.sqrt(_dot(a, a))
    if norm > 0:
        for j in range(m):
            u[j] = -radius * a[j] / norm
        return
    scale = min(1.0, radius / max(math.sqrt(_dot(xi, xi)), 1e-300))
    for j in range(m):
        u[j] = xi[j] * scale


@numba.njit(**_JIT)
def _empty(a: np.ndarray, b: float, kind: int, radius: float, lo: np.ndarray,
           hi: np.ndarray) -> bool:
    """Whether ``{a.u <= b} ∩ U`` is empty (``U`` a ball, interval or box)."""
    if _box_like(kind, radius):
        least = 0.0
        for j in range(a.shape[0]):
            least += min(a[j] * lo[j], a[j] * hi[j])
    else:
        least = -radius * math.sqrt(_dot(a, a))
    return b < least - 1e-12 * (1.0 + abs(b))


@numba.njit(**_CALLED)
def _orthogonal_unit(a: np.ndarray, w: np.ndarray) -> None:
    """A unit vector orthogonal to ``a`` into ``w`` (needs ``a.size >= 2``)."""
    k = np.argmin(np.abs(a))
    scale = a[k] / _dot(a, a)
    for j in range(a.shape[0]):
        w[j] = (1.0 if j == k else 0.0) - scale * a[j]
    norm = math.sqrt(_dot(w, w))
    for j in range(a.shape[0]):
        w[j] /= norm


@numba.njit(**_CALLED)
def _halfspace_ball(a: np.ndarray, b: float, xi: np.ndarray, radius: float,
                    u: np.ndarray, w: np.ndarray) -> None:
    m = a.shape[0]
    aa = _dot(a, a)
    safe = 1.0 if aa <= _A_ZERO else aa
    scale = min(1.0, radius / max(math.sqrt(_dot(xi, xi)), 1e-300))
    ball_dot = 0.0
    for j in range(m):
        ball_dot += xi[j] * scale * a[j]
    if ball_dot <= b:
        for j in range(m):
            u[j] = xi[j] * scale
        return
    xa = _dot(xi, a)
    step = max(xa - b, 0.0) / safe if aa > _A_ZERO else 0.0
    for j in range(m):
        u[j] = xi[j] - step * a[j]
    if math.sqrt(_dot(u, u)) <= radius:
        return
    r = math.sqrt(max(radius * radius - b * b / safe, 0.0))
    for j in range(m):
        w[j] = xi[j] - (xa / safe) * a[j]
    wn = math.sqrt(_dot(w, w))
    if wn <= 1e-12 * max(math.sqrt(_dot(xi, xi)), 1.0):
        _orthogonal_unit(a, w)
        wn = 1.0
    for j in range(m):
        u[j] = (b / safe) * a[j] + r * w[j] / wn


@numba.njit(**_CALLED)
def _halfspace_box(a: np.ndarray, b: float, xi: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   u: np.ndarray) -> None:
    """KKT multiplier search of :func:`plantlab.controllers.clf._halfspace_box`."""
    m = a.shape[0]
    for j in range(m):
        u[j] = _clip(xi[j], lo[j], hi[j])
    if _dot(a, u) <= b:
        return
    candidates = [0.0]
    for j in range(m):
        if a[j] != 0:
            for edge in ((xi[j] - lo[j]) / a[j], (xi[j] - hi[j]) / a[j]):
                if edge > 0:
                    candidates.append(edge)
    breaks = np.unique(np.array(candidates))
    phi = np.empty(breaks.shape[0])
    for k in range(breaks.shape[0]):
        total = 0.0
        for j in range(m):
            total += _clip(xi[j] - breaks[k] * a[j], lo[j], hi[j]) * a[j]
        phi[k] = total
    k = np.searchsorted(-phi, -b)
    if k == breaks.shape[0]:
        lam = breaks[-1]
    else:
        l0, l1, p0, p1 = breaks[k - 1], breaks[k], phi[k - 1], phi[k]
        lam = l1 if p0 == p1 else l0 + (p0 - b) * (l1 - l0) / (p0 - p1)
    for j in range(m):
        u[j] = _clip(xi[j] - lam * a[j], lo[j], hi[j])


@numba.njit(**_JIT)
def project(a: np.ndarray, b: float, xi: np.ndarray, kind: int, radius: float,
            lo: np.ndarray, hi: np.ndarray, u: np.ndarray, w: np.ndarray) -> None:
    """:func:`plantlab.controllers.clf.project_rows` for one row into ``u`` (``w (m,)``
    workspace)."""
    m = a.shape[0]
    aa = _dot(a, a)
    flat = aa <= _A_ZERO
    if b != b:  # NaN (a diverged prediction): NaN out, as numpy's projection gives
        for j in range(m):
            u[j] = math.nan
        return
    if kind == NONE:
        step = max(_dot(xi, a) - b, 0.0) / aa if not flat else 0.0
        for j in range(m):
            u[j] = xi[j] - step * a[j]
        return
    if _empty(a, b, kind, radius, lo, hi):
        _steepest(a, xi, kind, radius, lo, hi, u)
    elif kind == INTERVAL:
        upper, lower = hi[0], lo[0]
        if a[0] > 0:
            upper = min(hi[0], b / a[0])
        elif a[0] < 0:
            lower = max(lo[0], b / a[0])
        u[0] = _clip(xi[0], lower, max(lower, upper))
    elif kind == BALL:
        _halfspace_ball(a, b, xi, radius, u, w)
    elif flat:
        for j in range(m):
            u[j] = _clip(xi[j], lo[j], hi[j])
    else:
        _halfspace_box(a, b, xi, lo, hi, u)


# ------------------------------------------------------------ the generated step
def guide_expression(guide: BernsteinGuide, x: casadi.SX, theta: casadi.SX) -> casadi.SX:
    """``xi(x, theta)`` of :meth:`BernsteinGuide.__call__` on CasADi symbols (the powers
    of ``z = [x, 1 - sum x]`` by repeated multiplication, as the numpy basis)."""
    n, terms = guide.n_states, guide.n_terms
    z = [x[j] for j in range(n)] + [1.0 - casadi.sum1(x)]
    powers = [[casadi.SX(1.0)] * (n + 1)]
    for _ in range(guide.order):
        powers.append([p * zj for p, zj in zip(powers[-1], z, strict=True)])
    basis = []
    for e, c, rest in zip(guide.exponents, guide.coefficients, guide._rest, strict=True):
        term = powers[e[0]][0]
        for j in range(1, n):
            term = term * powers[e[j]][j]
        basis.append(float(c) * (term * powers[rest][n]))
    return casadi.vertcat(*[sum((theta[j * terms + t] * basis[t] for t in range(1, terms)),
                                theta[j * terms] * basis[0])
                            for j in range(guide.m_inputs)])


def step_functions(controller: Any) -> tuple[casadi.Function, casadi.Function]:
    """The two generated halves of a prediction step around the projection:

    - ``prepare(x, theta) -> (f, g, a, b, xi)``: the model (``g`` column-major), the
      halfspace ``K_V = {u: a.u <= b}`` of the quadratic CLF and the guide value;
    - ``advance(x, f, g, u) -> (x_next, stage)``: the Euler step and ``T_o l(x, u)``.
    """
    problem, guide = controller.problem, controller.guide
    x, f, g = symbolic_model(controller.model)
    n, m = g.shape
    theta = casadi.SX.sym("theta", guide.n_params)
    fs, gs, u = casadi.SX.sym("f", n), casadi.SX.sym("g", n * m), casadi.SX.sym("u", m)
    try:
        with warnings.catch_warnings():  # CasADi's notice on numpy calls with symbols
            warnings.simplefilter("ignore", FutureWarning)
            a, b = problem.symbolic_halfspace(x, f, g)
            stage = casadi.SX(controller.stage_cost(x, u))
    except Exception as exc:  # numpy-only code raises anything on a CasADi symbol
        raise PlantError(f"the CLF condition or stage cost does not take CasADi symbols: "
                         f"{exc}") from exc
    xi = guide_expression(guide, x, theta)
    shapes = {"a": (casadi.SX(a).shape, (m, 1)), "b": (casadi.SX(b).shape, (1, 1)),
              "stage cost": (stage.shape, (1, 1)), "guide": (xi.shape, (m, 1))}
    wrong = [f"{name} {got}, not {want}" for name, (got, want) in shapes.items() if got != want]
    if wrong:  # e.g. batch-first indexing x[:, i] that a CasADi column reads differently
        raise PlantError(f"the traced criterion has the wrong shapes: {'; '.join(wrong)}")
    prepare = casadi.Function("prepare", [x, theta], [f, casadi.vec(g), casadi.densify(a),
                                                      casadi.densify(casadi.SX(b)), xi])
    t_o = controller.T_o
    x_next = x + t_o * (fs + casadi.mtimes(casadi.reshape(gs, n, m), u))
    advance = casadi.Function("advance", [x, fs, gs, u], [casadi.densify(x_next),
                                                          casadi.densify(t_o * stage)])
    return prepare, advance


_HORIZON = '''

from plantlab.controllers.enmpc_kernel import project


@numba.njit(cache=True, error_model="numpy")
def horizon_costs(x0, thetas, theta_last, z, steps, kind, radius, lo, hi):
    n, m = x0.shape[0], lo.shape[0]
    out = np.empty(thetas.shape[0])
    x, x_next, f, g = np.empty(n), np.empty(n), np.empty(n), np.empty(n * m)
    a, b, xi, u, w, stage = (np.empty(m), np.empty(1), np.empty(m), np.empty(m),
                             np.empty(m), np.empty(1))
    for k in range(thetas.shape[0]):
        theta = thetas[k]
        for i in range(n):
            x[i] = x0[i]
        cost = 0.0
        for _ in range(steps):
            prepare(x, theta, f, g, a, b, xi)
            project(a, b[0], xi, kind, radius, lo, hi, u, w)
            advance(x, f, g, u, x_next, stage)
            cost += stage[0]
            for i in range(n):
                x[i] = x_next[i]
        smooth = 0.0
        for i in range(theta.shape[0]):
            for j in range(theta.shape[0]):
                smooth += (theta[i] - theta_last[i]) * z[i, j] * (theta[j] - theta_last[j])
        cost += smooth
        out[k] = cost if math.isfinite(cost) else math.inf
    return out
'''

_VERSION = (f"# helpers: {hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]}, "
            f"A_ZERO {_A_ZERO!r}\n")
"""Names this file's version (and the threshold it takes from clf.py) in the generated
source: numba's disk cache does not see a change in a callee's file, so a changed helper
must change the generated module's name."""


def unsupported(controller: Any) -> str | None:
    """Why ``controller``'s horizon cost has no compiled form, or ``None`` if its parts
    have one (whether its model, CLF tightening and stage cost take CasADi symbols shows
    when :func:`horizon_kernel` traces them)."""
    problem = controller.problem
    if not isinstance(problem, CLFProblem):
        return f"{type(problem).__name__} (not a CLFProblem)"
    owners = [next(c for c in type(problem).__mro__ if name in vars(c))
              for name in ("tightening", "symbolic_tightening")]
    if owners[0] is not owners[1]:
        return (f"{type(problem).__name__} overrides tightening without "
                "symbolic_tightening")
    if type(controller.problem.clf) is not QuadraticCLF:
        return f"CLF {type(controller.problem.clf).__name__} (only QuadraticCLF is compiled)"
    if type(controller.guide) is not BernsteinGuide:
        return f"guide {type(controller.guide).__name__} (only BernsteinGuide is compiled)"
    return None


def horizon_kernel(controller: Any) -> Callable[[np.ndarray, np.ndarray, np.ndarray],
                                                np.ndarray]:
    """``cost(x0, thetas, theta_last)`` of ``controller`` (an :class:`ENMPC` whose
    :func:`unsupported` is ``None``), compiled: :func:`step_functions` and the horizon
    loop are one generated module (cached on disk), the projection the functions above.

    Raises
    ------
    plantlab.plants.errors.PlantError
        If the model cannot be compiled (see :func:`plantlab.plants.compiled.symbolic_model`).
    """
    problem = controller.problem
    prepare, advance = step_functions(controller)
    source = (HEADER + njit_source("prepare", prepare, ("x", "theta"),
                                   ("f", "g", "a", "b", "xi"))
              + njit_source("advance", advance, ("x", "f", "g", "u"), ("x_next", "stage"))
              + _HORIZON + _VERSION)
    module = load_generated(source, "enmpc")
    m = problem.m
    if problem.u_bound is not None:
        kind, radius = (INTERVAL if m == 1 else BALL), problem.u_bound
        lo, hi = np.full(m, -radius), np.full(m, radius)
    elif problem.u_box is not None:
        kind, radius = (INTERVAL if m == 1 else BOX), 0.0
        lo, hi = problem.u_box
    else:
        kind, radius, lo, hi = NONE, 0.0, np.zeros(m), np.zeros(m)
    fixed = (np.ascontiguousarray(controller.Z, dtype=float), controller.horizon, kind,
             float(radius), np.array(lo, float), np.array(hi, float))

    n, p = controller.n, controller.p

    def cost(x0: np.ndarray, thetas: np.ndarray, theta_last: np.ndarray) -> np.ndarray:
        x0 = np.ascontiguousarray(x0, dtype=float)
        thetas = np.ascontiguousarray(np.atleast_2d(thetas), dtype=float)
        if x0.shape != (n,) or thetas.ndim != 2 or thetas.shape[1] != p:
            raise ControllerError(f"need x0 of shape ({n},) and thetas (B, {p}), got "
                                  f"{x0.shape} and {thetas.shape}")
        return module.horizon_costs(x0, thetas, np.ascontiguousarray(theta_last, dtype=float),
                                    *fixed)
    try:  # numba compiles or loads it now, not in a timed solve
        cost(np.zeros(n), np.zeros((1, p)), np.zeros(p))
    except Exception as exc:  # a numba typing or lowering error: no compiled form
        raise PlantError(f"the generated criterion does not compile: {exc}") from exc
    return cost
