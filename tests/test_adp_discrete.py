"""Discrete-time ADP for LQR (SPEC §4) against scipy's DARE solver."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from plantlab.controllers.adp.basis import ADPError
from plantlab.controllers.adp.discrete import (
    ADPResult,
    dhp,
    gain_controller,
    hdp_data,
    linear_step,
    plant_step,
    policy_iteration,
    q_learning,
    value_iteration,
)
from plantlab.plants.linear import LinearPlant
from plantlab.plants.rollout import rollout
from plantlab.studies.adp import power_plant


def dare(a, b, q, r):
    """Exact reference ``(P, K)``."""
    p = scipy.linalg.solve_discrete_are(a, b, q, r)
    return p, np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def rel(x, ref):
    return np.linalg.norm(x - ref) / np.linalg.norm(ref)


def random_system(seed: int, n: int, m: int):
    """A seeded open-loop unstable system (spectral radius 1.2), a pole-placed stabilising K0."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    a *= 1.2 / np.abs(np.linalg.eigvals(a)).max()
    b = rng.standard_normal((n, m))
    k0 = scipy.signal.place_poles(a, b, np.linspace(-0.5, 0.5, n)).gain_matrix
    w = rng.standard_normal((n, n))
    return a, b, w @ w.T / n + 0.1 * np.eye(n), np.diag(rng.uniform(0.5, 2.0, m)), k0


RANDOM = [(seed, n, m) for seed, (n, m) in enumerate([(2, 1), (3, 1), (3, 2), (4, 1), (4, 2)])]


@pytest.fixture(scope="module", params=[0.1, 0.01], ids=["dt0.1", "dt0.01"])
def power(request):
    plant = power_plant(request.param)
    return plant, *dare(plant.ad, plant.bd, np.eye(4), np.eye(1))


MODEL_BASED = {
    "value_iteration": lambda a, b, q, r, k0: value_iteration(a, b, q, r),
    "policy_iteration": lambda a, b, q, r, k0: policy_iteration(a, b, q, r, k0),
    "dhp": lambda a, b, q, r, k0: dhp(a, b, q, r),
}


@pytest.mark.parametrize("name", MODEL_BASED)
def test_model_based_power_plant(power, name):
    plant, p_ref, k_ref = power
    res = MODEL_BASED[name](plant.ad, plant.bd, 1.0, 1.0, None)  # open loop stable: K0 = 0
    assert isinstance(res, ADPResult) and res.converged and res.samples == 0
    assert rel(res.p, p_ref) < 1e-8 and rel(res.k, k_ref) < 1e-8
    assert len(res.history) == res.iterations


@pytest.mark.parametrize("name", MODEL_BASED)
@pytest.mark.parametrize(("seed", "n", "m"), RANDOM)
def test_model_based_random_systems(name, seed, n, m):
    a, b, q, r, k0 = random_system(seed, n, m)
    p_ref, k_ref = dare(a, b, q, r)
    res = MODEL_BASED[name](a, b, q, r, k0)
    assert res.converged and rel(res.p, p_ref) < 1e-8 and rel(res.k, k_ref) < 1e-8


def test_hewer_iterates_monotone_and_stabilising():
    for seed, n, m in RANDOM:
        a, b, q, r, k0 = random_system(seed, n, m)
        res = policy_iteration(a, b, q, r, k0)
        ps = res.history.iterates
        for p_j, p_next in zip(ps[:-1], ps[1:], strict=True):
            assert np.linalg.eigvalsh(p_j - p_next).min() > -1e-9 * np.linalg.norm(p_j)
        gains = [k0] + [np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a) for p in ps]
        assert all(np.abs(np.linalg.eigvals(a - b @ k)).max() < 1 for k in gains)
        assert res.iterations < 15  # quadratic convergence


def test_value_iteration_monotone_from_zero():
    a, b, q, r, _ = random_system(3, 4, 1)
    ps = value_iteration(a, b, q, r).history.iterates
    assert all(np.linalg.eigvalsh(p1 - p0).min() > -1e-9 * np.linalg.norm(p1)
               for p0, p1 in zip(ps[:-1], ps[1:], strict=True))


def test_policy_iteration_refuses_non_stabilising_k0():
    a, b, q, r, _ = random_system(0, 2, 1)
    with pytest.raises(ADPError, match="K0 is not stabilising"):
        policy_iteration(a, b, q, r)


def test_dhp_critic_is_twice_the_value_iterate():
    plant = power_plant(0.1)
    vi = value_iteration(plant.ad, plant.bd, 1.0, 1.0)
    d = dhp(plant.ad, plant.bd, 1.0, 1.0, samples=4)
    assert d.iterations == vi.iterations
    for w, p in zip(d.history.iterates, vi.history.iterates, strict=True):
        assert rel(w, 2 * p) < 1e-9


DATA_BASED = {
    "hdp": lambda step, b, **kw: hdp_data(step, b, 1.0, 1.0, **kw),
    "q-value-batch": lambda step, b, **kw: q_learning(step, *b.shape, 1.0, 1.0, **kw),
    "q-value-rls": lambda step, b, **kw: q_learning(step, *b.shape, 1.0, 1.0, method="rls",
                                                    **kw),
    "q-policy-batch": lambda step, b, **kw: q_learning(step, *b.shape, 1.0, 1.0,
                                                       scheme="policy", **kw),
    "q-policy-rls": lambda step, b, **kw: q_learning(step, *b.shape, 1.0, 1.0,
                                                     scheme="policy", method="rls", **kw),
}


@pytest.mark.parametrize("name", DATA_BASED)
def test_data_based_power_plant(power, name):
    plant, p_ref, k_ref = power
    calls = []

    def step(x, u):
        calls.append(1)
        return plant_step(plant)(x, u)

    res = DATA_BASED[name](step, plant.bd)
    assert res.converged and res.samples == len(calls)
    assert rel(res.p, p_ref) < 1e-6 and rel(res.k, k_ref) < 1e-6


@pytest.mark.parametrize("name", ["hdp", "q-value-batch", "q-policy-batch", "q-policy-rls"])
@pytest.mark.parametrize(("seed", "n", "m"), RANDOM)
def test_data_based_random_systems(name, seed, n, m):
    a, b, _, _, k0 = random_system(seed, n, m)
    p_ref, k_ref = dare(a, b, np.eye(n), np.eye(m))
    kw = {"k0": k0} if "policy" in name else {}
    res = DATA_BASED[name](linear_step(a, b), b, seed=seed, **kw)
    assert res.converged and rel(res.p, p_ref) < 1e-6 and rel(res.k, k_ref) < 1e-6


def test_q_learning_kernel_is_the_analytic_q_function():
    plant = power_plant(0.1)
    a, b = plant.ad, plant.bd
    p, _ = dare(a, b, np.eye(4), np.eye(1))
    h_ref = np.block([[np.eye(4) + a.T @ p @ a, a.T @ p @ b], [b.T @ p @ a, 1 + b.T @ p @ b]])
    res = q_learning(linear_step(a, b), 4, 1, 1.0, 1.0, scheme="policy")
    assert rel(res.h, h_ref) < 1e-10


@pytest.mark.parametrize("scheme", ["value", "policy"])
@pytest.mark.parametrize("method", ["batch", "rls"])
def test_q_learning_without_probing_noise_is_refused(scheme, method):
    step = plant_step(power_plant(0.1))
    with pytest.raises(ADPError, match="not persistently exciting"):
        q_learning(step, 4, 1, 1.0, 1.0, probing=0.0, scheme=scheme, method=method)


def test_rls_agrees_with_batch():
    step = linear_step(power_plant(0.1).ad, power_plant(0.1).bd)
    for scheme in ("value", "policy"):
        batch = q_learning(step, 4, 1, 1.0, 1.0, scheme=scheme, seed=5)
        rls = q_learning(step, 4, 1, 1.0, 1.0, scheme=scheme, seed=5, method="rls")
        assert rls.iterations == batch.iterations and rel(rls.h, batch.h) < 1e-10
        assert max(rel(x, y) for x, y in zip(rls.history.iterates, batch.history.iterates,
                                              strict=True)) < 1e-6


def test_q_learning_deterministic_under_seed():
    step = plant_step(power_plant(0.1))
    one, two = (q_learning(step, 4, 1, 1.0, 1.0, seed=7, max_iter=20) for _ in range(2))
    other = q_learning(step, 4, 1, 1.0, 1.0, seed=8, max_iter=20)
    assert one.iterations == two.iterations == 20 and not one.converged
    assert all(np.array_equal(x, y) for x, y in
               zip(one.history.iterates, two.history.iterates, strict=True))
    assert one.history.residuals == two.history.residuals
    # noise-free data: another seed gives other samples but the same exact iterates
    assert rel(other.h, one.h) < 1e-10


def test_minimal_samples_per_iteration():
    plant = power_plant(0.1)
    p_ref, _ = dare(plant.ad, plant.bd, np.eye(4), np.eye(1))
    res = q_learning(plant_step(plant), 4, 1, 1.0, 1.0, scheme="policy",
                     samples_per_iteration=15)
    assert rel(res.p, p_ref) < 1e-6 and res.samples == 15 * res.iterations
    with pytest.raises(ADPError, match="at least 15"):
        q_learning(plant_step(plant), 4, 1, 1.0, 1.0, samples_per_iteration=14)
    with pytest.raises(ADPError, match="at least 10"):
        hdp_data(plant_step(plant), plant.bd, 1.0, 1.0, samples_per_iteration=9)


def test_gain_controller_regulates_the_plant():
    plant = power_plant(0.1)
    res = value_iteration(plant.ad, plant.bd, 1.0, 1.0)
    ctrl = gain_controller(res.k)
    x = np.array([1.0, -0.5, 0.2, 0.3])
    np.testing.assert_allclose(ctrl.compute(0.0, x, np.zeros(4)), -res.k @ x)
    traj = rollout(plant, res.controller(), duration=30.0, x0=x)
    assert np.linalg.norm(traj.state[-1]) < 1e-3 * np.linalg.norm(x)
    assert ctrl.describe()["K"] == res.k.tolist()


def test_bad_inputs_are_refused():
    a, b = power_plant(0.1).ad, power_plant(0.1).bd
    step = linear_step(a, b)
    with pytest.raises(ADPError, match="rows"):
        value_iteration(a, b[:3], 1.0, 1.0)
    with pytest.raises(ADPError, match="shape"):
        policy_iteration(a, b, np.eye(3), 1.0)
    with pytest.raises(ADPError, match="positive semi-definite"):
        dhp(a, b, -np.eye(4), 1.0)
    with pytest.raises(ADPError, match="positive definite"):
        q_learning(step, 4, 1, 1.0, 0.0)
    with pytest.raises(ADPError, match="K0 must have shape"):
        policy_iteration(a, b, 1.0, 1.0, np.zeros((1, 3)))
    with pytest.raises(ADPError, match="unknown method"):
        q_learning(step, 4, 1, 1.0, 1.0, method="sgd")
    with pytest.raises(ADPError, match="step returned"):
        q_learning(lambda x, u: x[:3], 4, 1, 1.0, 1.0)
    with pytest.raises(ADPError, match="probing"):
        q_learning(step, 4, 1, 1.0, 1.0, probing=-1.0)


def test_linear_plant_and_matrix_steps_agree():
    plant = LinearPlant(np.array([[0.9, 0.1], [0.0, 0.8]]), [[0.0], [1.0]], continuous=False)
    x, u = np.array([1.0, 2.0]), np.array([0.5])
    np.testing.assert_allclose(plant_step(plant)(x, u), linear_step(plant.a, plant.b)(x, u))
