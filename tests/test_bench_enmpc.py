"""bench.enmpc: the symbolic (CasADi) ENMPC criterion, built from the same batch-first
models evaluated on CasADi symbols, equals ENMPC.horizon_cost."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from plantlab.bench import enmpc as bench
from plantlab.controllers.clf import project_rows
from plantlab.studies import omni_enmpc as omni_study
from plantlab.studies import pendulum_enmpc as pendulum_study


def _cases():
    x0 = pendulum_study.X0
    return [
        (pendulum_study.enmpc(1.5, 1), np.array(x0[0]), 30.0),
        (pendulum_study.enmpc(1.5, 2), np.array(x0[1]), 30.0),
        (omni_study.enmpc(), np.array(omni_study.TABLE4[7][0], float), 10.0),
    ]


@pytest.mark.parametrize("case", range(3))
def test_symbolic_criterion_equals_horizon_cost(case):
    controller, x0, scale = _cases()[case]
    criterion = bench.symbolic_criterion(controller)
    rng = np.random.default_rng(case)
    thetas = rng.uniform(-scale, scale, (12, controller.p))
    thetas[0] = 0.0  # the PMN warm start: xi = 0
    controller.theta = rng.uniform(-scale, scale, controller.p)
    expected = controller.horizon_cost(x0, thetas)
    got = [float(criterion(th, x0, controller.theta)) for th in thetas]
    assert np.all(np.isfinite(expected))
    np.testing.assert_allclose(got, expected, rtol=1e-10)


def _projection_samples(m: int, count: int = 400, seed: int = 0):
    """Random ``(a, b, xi)`` with every branch: free, ball, halfspace, both, empty, a = 0."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(count, m)) * rng.choice([0.1, 1.0, 10.0], (count, 1))
    a[:5] = 0.0
    b = rng.normal(0.0, 30.0, count)
    xi = rng.normal(size=(count, m)) * rng.choice([1.0, 10.0, 40.0], (count, 1))
    xi[5:10] = 3.0 * a[5:10]  # xi parallel to a
    return a, b, xi


@pytest.mark.parametrize("radius", [None, 20.0])
def test_symbolic_projection_equals_project_rows(radius):
    m = 1 if radius is None else 3
    a, b, xi = _projection_samples(m)
    sa, sb, sxi = ca.SX.sym("a", m), ca.SX.sym("b"), ca.SX.sym("xi", m)
    project = bench.halfspace_sx if radius is None else bench.ball_sx(radius)
    fun = ca.Function("p", [sa, sb, sxi], [project(sa, sb, sxi)])
    expected, empty = project_rows(a, b, xi, radius)
    got = np.array([np.asarray(fun(*args)).ravel() for args in zip(a, b, xi, strict=True)])
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
    if radius is not None:
        assert 0 < empty.sum() < len(b)


def test_family_rows_smoke():
    family = bench.pendulum_family(1, 2)
    rows = {r["name"]: r for r in bench.family_rows(family)}
    base = "enmpc/pendulum_T1.5_k1"
    for name in ("ga_50x50/ms_median", "cma_es/cost_gap_vs_ga", "casadi_ipopt/ms_p99",
                 "casadi_ipopt/failures", "casadi_ipopt/at_warm_start"):
        assert f"{base}/{name}" in rows
    # IPOPT solves every problem; from the first instant's warm start (theta = 0, where the
    # projection is active and the criterion flat) it stays put and ends above the GA
    assert rows[f"{base}/casadi_ipopt/failures"]["value"] == 0
    assert rows[f"{base}/casadi_ipopt/at_warm_start"]["value"] >= 1
    assert rows[f"{base}/casadi_ipopt/cost_gap_vs_ga"]["value"] > 0
