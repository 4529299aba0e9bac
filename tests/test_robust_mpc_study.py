"""The robust-MPC study (SPEC §3): its problems, designs, disturbances and modes; Algorithm 2's
terminal level and admissible gamma; the phase-1 feasibility test; the benchmark's solvers;
the experiment through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_robust_mpc import DT, U_BOX, X_BOX, N, Q, R, double_integrator

from plantlab import plants
from plantlab.bench import robust_mpc as bench
from plantlab.cli import main
from plantlab.controllers.base import ControllerError
from plantlab.controllers.robust_mpc import (
    RobustMPC,
    admissible_gamma,
    lipschitz_constant,
    sampled_map,
    terminal_level,
    tightening_radii,
)
from plantlab.errors import PlantlabError
from plantlab.plants.model_plant import ModelPlant
from plantlab.plants.rollout import rollout
from plantlab.studies import robust_mpc as study


@pytest.fixture(scope="module")
def di():
    model = double_integrator()
    F = sampled_map(model, DT)
    lip = lipschitz_constant(F, X_BOX, U_BOX, samples=500).value
    return model, F, lip


def _controller(model, adm, lip, gamma=None, steps=1):
    gamma = adm.gamma if gamma is None else gamma
    return RobustMPC(model, DT, N, Q, R, X_BOX, U_BOX, adm.terminal,
                     tightening_radii(gamma, lip, N), steps=steps, terminal_level=adm.level)


def test_algorithm2_level_growth_and_gamma(di):
    """``alpha_M`` bounds ``V_f`` after ``M`` samples of ``kappa_f`` from ``Phi`` (sampled
    afresh), ``gamma_max(M)`` meets ``L_v L^(N-M)(L^M-1)/(L-1) gamma = alpha - alpha_M``
    and is at least Algorithm 1's on the double integrator (``kappa_f`` contracts)."""
    model, F, lip = di
    one = admissible_gamma(F, Q, R, X_BOX, U_BOX, lip, N, samples=500)
    three = admissible_gamma(F, Q, R, X_BOX, U_BOX, lip, N, steps=3, samples=500)
    term = three.terminal
    assert three.growth == pytest.approx(lip**(N - 3) * (lip**3 - 1) / (lip - 1))
    assert one.growth == pytest.approx(lip**(N - 1))
    assert three.gamma * term.lipschitz_v * three.growth <= (term.alpha - three.level) * (
        1 + 1e-9)
    assert three.level < term.alpha_v == one.level
    rng = np.random.default_rng(3)
    z = rng.standard_normal((5000, 2))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    root = np.linalg.cholesky(np.linalg.inv(term.p))
    x = np.sqrt(term.alpha) * np.sqrt(rng.uniform(size=(5000, 1))) * z @ root.T
    for _ in range(3):
        x = F(x, -x @ term.k.T)
    assert term.value(x).max() <= three.level
    assert three.level == terminal_level(F, term, 3, samples=500)
    assert three.gamma > one.gamma


def test_algorithm2_recursive_feasibility(di):
    """Algorithm 2 (M = 3) at its own gamma_max: no infeasible FHOCP, no violation, from
    feasible initial states under the outward disturbance."""
    model, F, lip = di
    adm = admissible_gamma(F, Q, R, X_BOX, U_BOX, lip, N, steps=3, samples=500)
    plant = ModelPlant(model, DT, u_min=-1, u_max=1, additive_disturbance=True, name="di")
    loops = 0
    for x0 in X_BOX.sample(10, np.random.default_rng(4)):
        ctrl = _controller(model, adm, lip, steps=3)
        if ctrl.violation(x0) > study.FEASIBLE_TOL:
            continue
        dist = study.Disturbance("outward", adm.gamma, plant, adm.terminal.p)
        traj = rollout(plant, ctrl, None, 2.0, x0, disturbance=dist)
        assert ctrl.infeasible == 0, x0
        assert study.violation_count(X_BOX, traj) == 0
        assert traj.stats["since_reset"][:4].tolist() == [0, 1, 2, 0]
        loops += 1
    assert loops >= 3


def test_phase1_violation_agrees_with_the_fhocp(di):
    """The least-violation NLP is 0 exactly where IPOPT solves the FHOCP itself."""
    model, F, lip = di
    adm = admissible_gamma(F, Q, R, X_BOX, U_BOX, lip, N, samples=500)
    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 7), np.linspace(-1, 1, 7)), -1)
    feasible = 0
    for x0 in grid.reshape(-1, 2):
        ctrl = _controller(model, adm, lip)
        found = ctrl.violation(x0) < study.FEASIBLE_TOL
        ctrl.compute(0.0, x0, np.zeros(2))
        assert found == (ctrl.infeasible == 0), x0
        feasible += found
    assert 5 < feasible < 45  # both kinds of point are on the grid


def test_controllers_share_one_transcription_and_reject_bad_input(di):
    model, F, lip = di
    adm = admissible_gamma(F, Q, R, X_BOX, U_BOX, lip, N, samples=500)
    a, b = _controller(model, adm, lip), _controller(model, adm, lip, gamma=0.0)
    assert a.transcription is b.transcription
    with pytest.raises(ControllerError, match="finite"):
        a.compute(0.0, np.array([np.nan, 0.0]), np.zeros(2))
    with pytest.raises(ControllerError, match="finite"):
        a.violation([np.inf, 0.0])
    with pytest.raises(ControllerError, match="terminal_level"):
        RobustMPC(model, DT, N, Q, R, X_BOX, U_BOX, adm.terminal, np.zeros(N),
                  terminal_level=2 * adm.terminal.alpha)
    with pytest.raises(ControllerError, match="radii"):
        RobustMPC(model, DT, N, Q, R, X_BOX, U_BOX, adm.terminal, np.zeros(N - 1))
    with pytest.raises(ControllerError, match="steps"):
        admissible_gamma(F, Q, R, X_BOX, U_BOX, lip, N, steps=N + 1)


def test_study_problems_and_their_plants():
    assert study.TRACTION == pytest.approx(plants.make("omni").traction_limit(), rel=1e-6)
    with pytest.raises(PlantlabError, match="unknown robust-MPC problem"):
        study.problem("segway")
    prob = study.problem("omni")
    des = study.design(prob, steps=(1,), lipschitz_samples=300, terminal_samples=300)
    with pytest.raises(PlantlabError, match="unknown robust-MPC method"):
        study.controller(des, "algorithm3", des.gamma_max)
    with pytest.raises(PlantlabError, match="M = 1"):
        study.design(prob, steps=(3,))
    # the paper-mode plant is the prediction model: zero disturbance, zero prediction error
    plant = study.paper_plant(des)
    ctrl = study.controller(des, "algorithm1", des.gamma_max)
    x0 = study.feasible_start(ctrl, [0.8, 0, 0.4, 0, 0, 0])
    traj = rollout(plant, ctrl, None, 1.0, x0)
    assert study.prediction_errors(des.F, traj).max() < 1e-12
    assert ctrl.infeasible == 0
    assert study.physics_plant(prob).params.body_mass == prob.mismatch["body_mass"]


def test_cartpole_design_is_certified_on_fresh_samples():
    """On the nonlinear cart-pole every terminal check passes, and 40000 fresh samples of
    Phi (inside and on its shell) confirm alpha_v, invariance and the decrease."""
    des = study.design(study.problem("cartpole"), steps=(1,))
    term = des.algorithms[1].terminal
    assert not term.failed_checks()
    rng = np.random.default_rng(11)
    z = rng.standard_normal((40000, 4))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    z[:20000] *= rng.uniform(size=(20000, 1)) ** 0.25
    x = np.sqrt(term.alpha) * z @ np.linalg.inv(np.linalg.cholesky(term.p))  # x'Px <= alpha
    assert term.value(x).max() <= term.alpha * (1 + 1e-12)
    u = -x @ term.k.T
    nxt = des.F(x, u)
    assert term.value(nxt).max() <= term.alpha_v < term.alpha
    lq = np.einsum("bi,ij,bj->b", x, np.diag(des.problem.q), x) + 1e-3 * u[:, 0] ** 2
    assert np.max(term.value(nxt) - term.value(x) + lq) <= 0
    assert np.abs(u).max() <= 60.0 and np.all(des.problem.x_box.contains(x))
    assert 0 < des.gamma_max < 1e-4


@pytest.mark.parametrize("kind", study.DISTURBANCES)
def test_disturbances_stay_in_the_ball(kind):
    plant = ModelPlant(double_integrator(), DT, additive_disturbance=True, name="di")
    plant.reset([0.3, -0.2])
    p = np.diag([2.0, 1.0])
    draw = study.Disturbance(kind, 0.01, plant, p, seed=2)
    w = np.array([draw(0.1 * k) for k in range(200)])
    assert np.linalg.norm(w, axis=1).max() <= 0.01 * (1 + 1e-12)
    if kind == "outward":  # along grad V_f = 2 P x
        np.testing.assert_allclose(w[0], 0.01 * p @ [0.3, -0.2] / np.linalg.norm(
            p @ [0.3, -0.2]))
    if kind == "bias":
        assert np.ptp(w, axis=0).max() == 0
    if kind == "uniform":
        assert np.linalg.norm(w, axis=1).min() < 0.005  # fills the ball, not its shell
    with pytest.raises(PlantlabError, match="unknown disturbance"):
        study.Disturbance("gust", 0.01, plant, p)
    with pytest.raises(PlantlabError, match="gamma"):
        study.Disturbance(kind, np.nan, plant, p)


def test_bench_slsqp_and_ipopt_agree_on_the_same_problems():
    ctrl, problems = bench.instants("cartpole", 10, 3)
    ipopt, slsqp = bench.ipopt_run(ctrl, problems, duals=False), bench.slsqp_run(ctrl,
                                                                                   problems)
    assert ipopt["ok"].all() and slsqp["ok"].all()
    np.testing.assert_allclose(slsqp["cost"], ipopt["cost"], rtol=1e-6)
    assert slsqp["violation"].max() < 1e-6 and ipopt["violation"].max() < 1e-6


@pytest.mark.parametrize("setting", ["grid=2", "gamma_fractions=2", "beyond=0.5",
                                     "plants=segway", "disturbances=gust"])
def test_robust_mpc_experiment_rejects_bad_settings(tmp_path, setting):
    out = tmp_path / "out"
    assert main(["run", "robust-mpc", "--quick", "--out", str(out), "--set", setting]) == 2
    assert not out.exists()


def test_robust_mpc_experiment_quick(tmp_path):
    out = tmp_path / "out"
    assert main(["run", "robust-mpc", "--quick", "--out", str(out), "--set", "plants=omni",
                 "--set", "horizons=10"]) == 0
    record = json.loads((out / "metrics.json").read_text())
    m = record["metrics"]["omni"]
    for name in ("doa_omni.png", "iss_gain.png", "solve_time.png", "physics_omni.png"):
        assert (out / name).stat().st_size > 0
    design = m["design"]
    assert all(v <= 1e-9 for v in design["M1"]["terminal_checks"].values())
    assert design["M3"]["gamma_max"] >= design["M1"]["gamma_max"] > 0
    for method, levels in m["closed_loops"].items():
        for kinds in levels.values():
            for summary in kinds.values():
                if method != "nominal":  # inside their region, at gamma <= gamma_max
                    assert summary["infeasible_events"] == 0, method
                    assert summary["violating_samples"] == 0, method
    fit = m["iss"]["algorithm1"]["fit_up_to_gamma_max"]
    assert fit["loglog_slope"] == pytest.approx(1.0, abs=0.1)  # a linear ISS gain near 0
    assert m["physics"]["gamma_measured"]["with_pushes"]["max"] > m["design"]["M1"][
        "gamma_max"]
    assert record["settings"]["plants"] == ["omni"] and record["quick"]
