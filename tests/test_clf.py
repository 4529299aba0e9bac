"""CLF laws (PMN, Sontag, GPMN, H-inf GPMN) and Bernstein guide functions (SPEC §2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import block_diag
from scipy.optimize import minimize

from plantlab.controllers.base import ControllerError
from plantlab.controllers.clf import CLFProblem, HInfCLFProblem, QuadraticCLF, project_rows
from plantlab.controllers.guides import BernsteinGuide
from plantlab.plants.cartpole import CartPoleParams, pendulum_model
from plantlab.plants.nominal import linear_model
from plantlab.studies.omni_enmpc import printed_model

P_PENDULUM = [[151.57, 42.36], [42.36, 12.96]]
P_OMNI = block_diag([[1.125, 0.125], [0.125, 0.156]], [[1.125, 0.125], [0.125, 0.156]],
                    [[1.125, 0.125], [0.125, 1.156]])


@pytest.fixture
def pendulum() -> CLFProblem:
    return CLFProblem(pendulum_model(CartPoleParams()), QuadraticCLF(P_PENDULUM))


@pytest.fixture
def omni() -> CLFProblem:
    return CLFProblem(printed_model(), QuadraticCLF(P_OMNI), u_bound=20.0)


def slsqp_projection(a, b, xi, cons) -> np.ndarray:
    constraints = [{"type": "ineq", "fun": lambda u: b - a @ u, "jac": lambda u: -a}] + cons
    res = minimize(lambda u: np.sum((u - xi) ** 2), np.zeros_like(xi),
                   jac=lambda u: 2 * (u - xi), method="SLSQP", constraints=constraints,
                   options={"ftol": 1e-13, "maxiter": 500})
    # SLSQP often ends with "positive directional derivative" at the optimum, its
    # constraints met to ~1e-7 only: check feasibility instead of res.success
    assert all(np.all(c["fun"](res.x) >= -1e-6) for c in constraints), res.message
    return res.x


# ---------------------------------------------------------------- QuadraticCLF
def test_quadratic_clf_values_and_vectorisation():
    clf = QuadraticCLF(P_PENDULUM)
    x = np.array([[-1.0, 2.0], [0.5, -1.0]])
    p = np.array(P_PENDULUM)
    np.testing.assert_allclose(clf.value(x), [xi @ p @ xi for xi in x])
    np.testing.assert_allclose(clf.gradient(x), 2 * x @ p)
    np.testing.assert_allclose(clf.sigma(x), 0.1 * np.sum(x**2, axis=1))


@pytest.mark.parametrize("p", [[[1.0, 2.0], [2.0, 1.0]], [[1.0, 0.5], [0.4, 1.0]],
                               [[1.0, 0.0, 0.0]], [[0.0, 0.0], [0.0, 1.0]]])
def test_bad_p_raises(p):
    with pytest.raises(ControllerError, match="P must be"):
        QuadraticCLF(p)


# ---------------------------------------------------------------- decrease condition
def test_gpmn_satisfies_clf_decrease_pendulum(pendulum):
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = rng.uniform(-1.4, 1.4, 2) * [1.0, 3.0]
        a, b = pendulum.constraint(x)
        xis = rng.normal(0.0, 300.0, (20, 1))
        u = pendulum.gpmn_batch(x, xis)
        assert np.all(u @ a <= b + 1e-9 * (1 + abs(b)))
        vx = pendulum.clf.gradient(x)
        vdot = vx @ pendulum.model(x, u[0])
        assert vdot <= -pendulum.clf.sigma(x) + 1e-9 * (1 + abs(b))
        np.testing.assert_allclose(pendulum.gpmn(x, xis[3]), u[3])


def test_gpmn_closed_form_unconstrained(pendulum):
    x = np.array([-1.0, 2.0])
    a, b = pendulum.constraint(x)
    for xi in (np.array([0.0]), np.array([250.0]), np.array([-250.0])):
        expected = xi if a @ xi <= b else xi - (a @ xi - b) * a / (a @ a)
        np.testing.assert_allclose(pendulum.gpmn(x, xi), expected)


def test_gpmn_satisfies_decrease_and_ball_omni(omni):
    rng = np.random.default_rng(1)
    hits = 0
    for _ in range(200):
        x = rng.uniform(-3.0, 3.0, 6)
        a, b = omni.constraint(x)
        if b < -20.0 * np.linalg.norm(a):
            with pytest.raises(ControllerError, match="empty"):
                omni.gpmn(x, np.zeros(3))
            continue
        hits += 1
        u = omni.gpmn_batch(x, rng.normal(0.0, 30.0, (30, 3)))
        assert np.all(u @ a <= b + 1e-9 * (1 + abs(b)))
        assert np.all(np.linalg.norm(u, axis=1) <= 20.0 * (1 + 1e-12))
    assert hits > 100


# ---------------------------------------------------------------- PMN and Sontag
def test_pmn_and_sontag_closed_forms(pendulum):
    rng = np.random.default_rng(2)
    for _ in range(50):
        x = rng.uniform(-1.0, 1.0, 2)
        a, b = pendulum.constraint(x)
        aa = a @ a
        np.testing.assert_allclose(pendulum.pmn(x), np.zeros(1) if b >= 0 else b * a / aa,
                                   atol=1e-12)
        alpha = -b
        np.testing.assert_allclose(pendulum.sontag(x),
                                   -(alpha + np.sqrt(alpha**2 + aa**2)) / aa * a)
        assert pendulum.sontag(x) @ a <= b
        alpha0 = alpha - pendulum.clf.sigma(x)
        np.testing.assert_allclose(pendulum.sontag(x, with_rate=False),
                                   -(alpha0 + np.sqrt(alpha0**2 + aa**2)) / aa * a)
    np.testing.assert_array_equal(pendulum.sontag(np.zeros(2)), [0.0])
    np.testing.assert_array_equal(pendulum.pmn(np.zeros(2)), [0.0])


def test_pmn_with_ball_is_min_norm(omni):
    x = np.array([1.0, 0.5, -1.0, 0.2, 0.3, 0.1])
    a, b = omni.constraint(x)
    cons = [{"type": "ineq", "fun": lambda u: 400.0 - u @ u, "jac": lambda u: -2 * u}]
    np.testing.assert_allclose(omni.pmn(x), slsqp_projection(a, b, np.zeros(3), cons), atol=1e-6)


# ---------------------------------------------------------------- exact projections
@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_ball_projection_matches_slsqp(m):
    rng = np.random.default_rng(10 + m)
    problem = CLFProblem(linear_model(np.eye(2), rng.normal(size=(2, m))),
                         QuadraticCLF(np.eye(2)), u_bound=2.0)
    cons = [{"type": "ineq", "fun": lambda u: 4.0 - u @ u, "jac": lambda u: -2 * u}]
    both_active = 0
    for _ in range(60):
        a = rng.normal(size=m)
        b = rng.uniform(-1.9, 1.0) * np.linalg.norm(a)
        xi = rng.normal(0.0, 3.0, m)
        u = problem.project(a, b, xi)
        both_active += abs(a @ u - b) < 1e-9 and abs(np.linalg.norm(u) - 2.0) < 1e-9
        np.testing.assert_allclose(u, slsqp_projection(a, b, xi, cons), atol=1e-6)
    assert m == 1 or both_active > 5


@pytest.mark.parametrize("m", [1, 2, 4])
def test_box_projection_matches_slsqp(m):
    rng = np.random.default_rng(20 + m)
    lo, hi = -rng.uniform(0.5, 2.0, m), rng.uniform(0.5, 2.0, m)
    problem = CLFProblem(linear_model(np.eye(2), rng.normal(size=(2, m))),
                         QuadraticCLF(np.eye(2)), u_box=(lo, hi))
    cons = [{"type": "ineq", "fun": lambda u: u - lo, "jac": lambda u: np.eye(m)},
            {"type": "ineq", "fun": lambda u: hi - u, "jac": lambda u: -np.eye(m)}]
    for _ in range(60):
        a = rng.normal(size=m)
        a[rng.random(m) < 0.15] = 0.0
        if not a.any():
            continue
        box_min = np.sum(np.minimum(a * lo, a * hi))
        b = box_min + rng.uniform(0.0, 1.5) * abs(box_min)
        xi = rng.normal(0.0, 3.0, m)
        np.testing.assert_allclose(problem.project(a, b, xi), slsqp_projection(a, b, xi, cons),
                                   atol=1e-6)


def test_empty_admissible_sets():
    problem = CLFProblem(linear_model(np.eye(2), np.ones((2, 2))), QuadraticCLF(np.eye(2)),
                         u_bound=1.0)
    with pytest.raises(ControllerError, match="empty"):
        problem.project(np.array([1.0, 0.0]), -1.5, np.zeros(2))
    box = CLFProblem(linear_model(np.eye(2), np.ones((2, 2))), QuadraticCLF(np.eye(2)),
                     u_box=([-1.0, -1.0], [1.0, 1.0]))
    with pytest.raises(ControllerError, match="empty"):
        box.project(np.array([1.0, 1.0]), -2.5, np.zeros(2))
    free = CLFProblem(linear_model(np.eye(2), np.ones((2, 2))), QuadraticCLF(np.eye(2)))
    with pytest.raises(ControllerError, match="empty"):
        free.project(np.zeros(2), -0.1, np.zeros(2))
    np.testing.assert_array_equal(free.project(np.zeros(2), 0.0, [3.0, 4.0]), [3.0, 4.0])
    np.testing.assert_allclose(problem.project(np.zeros(2), 0.0, [3.0, 4.0]), [0.6, 0.8])
    # V_x g = 0 with V_x f + sigma > 0: x' = x, u cannot act
    stuck = CLFProblem(linear_model(np.eye(2), np.zeros((2, 1))), QuadraticCLF(np.eye(2)))
    with pytest.raises(ControllerError, match="empty"):
        stuck.gpmn(np.array([1.0, 0.0]), np.zeros(1))


@pytest.mark.parametrize("kind", ["free", "ball", "box1", "box3"])
def test_row_projection_matches_single_projection_and_flags_empty_sets(kind):
    """``project_rows`` with a different halfspace per row agrees with the single-row
    projection (checked against SLSQP above, the independent reference); empty rows get
    ``argmin_U a.u``."""
    rng = np.random.default_rng(3)
    m = 1 if kind == "box1" else 3
    limits = {"free": {}, "ball": {"u_bound": 20.0},
              "box1": {"u_box": ([-2.0], [3.0])}, "box3": {"u_box": ([-2.0] * 3, [3.0] * 3)}}
    problem = CLFProblem(linear_model(np.eye(2), np.ones((2, m))), QuadraticCLF(np.eye(2)),
                         **limits[kind])
    a = rng.normal(size=(400, m)) * rng.choice([0.1, 1.0, 10.0], (400, 1))
    b = rng.normal(size=400) * rng.choice([1.0, 10.0, 100.0], 400)
    xi = rng.normal(size=(400, m)) * rng.choice([1.0, 10.0, 50.0], (400, 1))
    u, empty = project_rows(a, b, xi, problem.u_bound, problem.u_box)
    assert (kind == "free") != empty.any()
    for i in range(400):
        if empty[i]:
            assert a[i] @ u[i] > b[i]
            lo, hi = problem.u_box if problem.u_box else (None, None)
            steepest = (-20.0 * a[i] / np.linalg.norm(a[i]) if kind == "ball"
                        else np.where(a[i] > 0, lo, hi))
            np.testing.assert_allclose(u[i], steepest, atol=1e-12)
        else:
            np.testing.assert_allclose(u[i], problem.project(a[i], b[i], xi[i]), atol=1e-9)
    counting = CLFProblem(problem.model, problem.clf, on_empty="steepest", **limits[kind])
    counting.project_rows(a, b, xi)
    assert counting.empty_events == int(empty.sum())


def test_one_input_ball_is_an_interval_and_bad_values_are_refused():
    problem = CLFProblem(linear_model(np.eye(2), np.ones((2, 1))), QuadraticCLF(np.eye(2)),
                         u_bound=1.0, on_empty="steepest")
    # at the emptiness edge both constraints are active: u = -1, not NaN
    u, empty = problem.project_rows(np.array([[1.0]]), np.array([-1.0 - 1e-13]),
                                    np.array([[0.0]]))
    np.testing.assert_allclose(u, [[-1.0]])
    assert not empty[0]
    with pytest.raises(ControllerError, match="finite"):
        problem.project_rows(np.array([[np.nan]]), np.array([0.0]), np.array([[0.0]]))
    with pytest.raises(ControllerError, match="shape"):
        problem.project_rows(np.ones((2, 1)), np.zeros(3), np.zeros((2, 1)))
    with pytest.raises(ControllerError, match="finite"):
        problem.gpmn(np.array([np.inf, 0.0]), np.zeros(1))
    with pytest.raises(ControllerError, match="states"):
        CLFProblem(linear_model(np.eye(2), np.ones((2, 1))), QuadraticCLF(np.eye(3)))


def test_bad_input_sets():
    model = linear_model(np.eye(2), np.ones((2, 2)))
    with pytest.raises(ControllerError):
        CLFProblem(model, QuadraticCLF(np.eye(2)), u_bound=1.0, u_box=([-1, -1], [1, 1]))
    with pytest.raises(ControllerError):
        CLFProblem(model, QuadraticCLF(np.eye(2)), u_bound=-1.0)
    with pytest.raises(ControllerError):
        CLFProblem(model, QuadraticCLF(np.eye(2)), u_box=([1, 1], [-1, -1]))


# ---------------------------------------------------------------- H-inf GPMN
def test_hinf_gpmn_closed_form_and_condition(pendulum):
    rng = np.random.default_rng(3)
    e = np.array([[0.0], [1.0]])
    gamma, d = 2.0, np.array([0.7])

    def h(x):
        return 0.5 * x

    hinf = HInfCLFProblem(pendulum.model, pendulum.clf, gamma, e, h=h, d_known=d)
    for _ in range(50):
        x = rng.uniform(-1.0, 1.0, 2)
        xi = rng.normal(0.0, 50.0, 1)
        vx = pendulum.clf.gradient(x)
        a = vx @ pendulum.model.g(x)
        bracket = (vx @ pendulum.model.f(x) + (vx @ e @ e.T @ vx) / (2 * gamma**2)
                   + 0.5 * h(x) @ h(x) + vx @ e @ d + a @ xi + pendulum.clf.sigma(x))
        expected = xi - bracket * a / (a @ a) if bracket > 0 else xi
        u = hinf.gpmn(x, xi)
        np.testing.assert_allclose(u, expected, rtol=1e-10, atol=1e-10)
        # the H-inf condition implies the nominal one
        a0, b0 = pendulum.constraint(x)
        assert u @ a0 <= b0 + 1e-9
    batched = HInfCLFProblem(pendulum.model, pendulum.clf, gamma,
                             lambda xs: np.broadcast_to(e, (xs.shape[0], 2, 1)), h=h, d_known=d)
    xs = rng.uniform(-1.0, 1.0, (6, 2))
    np.testing.assert_allclose(batched.tightening(xs), hinf.tightening(xs), rtol=1e-12)
    assert hinf.gpmn_batch(x, rng.normal(size=(4, 1))).shape == (4, 1)
    with pytest.raises(ControllerError, match="gamma"):
        HInfCLFProblem(pendulum.model, pendulum.clf, 0.0, e)
    with pytest.raises(ControllerError, match="shape"):
        HInfCLFProblem(pendulum.model, pendulum.clf, 1.0, np.ones(3))


# ---------------------------------------------------------------- Bernstein guides
def test_bernstein_guide_can_vanish_at_the_origin():
    guide = BernsteinGuide(3, 2, 2, bound=5.0, vanish_at_origin=True)
    lo, hi = guide.bounds.T
    theta = np.random.default_rng(0).uniform(lo, hi)
    np.testing.assert_array_equal(guide(np.zeros(3), theta), [0.0, 0.0])
    assert np.sum(hi == 0) == 2 and np.all(hi[hi > 0] == 5.0)


@pytest.mark.parametrize("n,k", [(1, 3), (2, 1), (2, 2), (3, 3), (6, 1)])
def test_bernstein_partition_of_unity(n, k):
    guide = BernsteinGuide(n, k)
    x = np.random.default_rng(4).normal(size=(7, n))
    np.testing.assert_allclose(guide.basis(x).sum(axis=-1), 1.0, rtol=1e-10)
    np.testing.assert_allclose(guide(x, np.ones(guide.n_params)), np.ones((7, 1)), rtol=1e-10)
    from math import comb
    assert guide.n_terms == comb(n + k, k)


def test_bernstein_matches_printed_forms():
    x1, x2 = 0.3, -0.7
    s = 1 - x1 - x2
    g1 = BernsteinGuide(2, 1)
    th00, th10, th01 = 2.0, -3.0, 5.0
    assert g1.exponents.tolist() == [[0, 0], [1, 0], [0, 1]]
    np.testing.assert_allclose(g1([x1, x2], [th00, th10, th01]),
                               [th00 * s + th10 * x1 + th01 * x2])
    g2 = BernsteinGuide(2, 2)
    assert g2.exponents.tolist() == [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    th00, th10, th01, th20, th11, th02 = 1.0, 2.0, -1.5, 0.5, 3.0, -2.0
    printed = (th00 * s**2 + 2 * th01 * x2 * s + 2 * th10 * x1 * s + 2 * th11 * x1 * x2
               + th02 * x2**2 + th20 * x1**2)
    np.testing.assert_allclose(g2([x1, x2], [th00, th10, th01, th20, th11, th02]), [printed])


def test_bernstein_vectorisation_and_bounds():
    rng = np.random.default_rng(5)
    guide = BernsteinGuide(6, 1, m_inputs=3, bound=300.0)
    assert guide.n_params == 21
    assert guide.bounds.shape == (21, 2) and np.all(guide.bounds == [-300.0, 300.0])
    x = rng.normal(size=6)
    thetas = rng.uniform(-300, 300, (9, guide.n_params))
    out = guide.batch(x, thetas)
    assert out.shape == (9, 3)
    for row, theta in zip(out, thetas, strict=True):
        np.testing.assert_allclose(row, guide(x, theta))
        np.testing.assert_allclose(row, theta.reshape(3, 7) @ guide.basis(x))
    xs = rng.normal(size=(4, 5, 6))
    np.testing.assert_allclose(guide(xs, thetas[0])[2, 3], guide(xs[2, 3], thetas[0]))
    with pytest.raises(ControllerError):
        guide(x, thetas[0, :5])
    with pytest.raises(ControllerError):
        BernsteinGuide(2, 1, bound=0.0)
