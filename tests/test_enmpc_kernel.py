"""The compiled ENMPC horizon cost against the numpy reference (issue #15)."""

from __future__ import annotations

import numpy as np
import pytest

from plantlab import plants
from plantlab.controllers.base import ControllerError
from plantlab.controllers.clf import CLFProblem, QuadraticCLF, project_rows
from plantlab.controllers.enmpc import ENMPC
from plantlab.controllers.enmpc_kernel import BALL, BOX, INTERVAL, NONE, project
from plantlab.plants.compiled import symbolic_model
from plantlab.plants.errors import PlantError
from plantlab.plants.nominal import ControlAffineModel
from plantlab.plants.omni import OmniRobot
from plantlab.studies import helicopter_hinf as heli
from plantlab.studies import omni_enmpc as omni
from plantlab.studies import pendulum_enmpc as pendulum


def one_step(controller: ENMPC) -> ENMPC:
    """The same ENMPC with a one-step horizon (every piece of the criterion once)."""
    return ENMPC(controller.problem, controller.guide, controller.stage_cost,
                 T=controller.T_o, T_o=controller.T_o, Z=controller.Z, bound=controller.bound)


def omni_box() -> CLFProblem:
    """The omni problem with a box of +-12 N m per wheel instead of the ball."""
    return CLFProblem(omni.printed_model(), QuadraticCLF(omni.P, omni.SIGMA_SCALE),
                      u_box=(np.full(3, -12.0), np.full(3, 12.0)), on_empty="steepest")


STUDIES = {
    "pendulum k=1": lambda: pendulum.enmpc(1.5, 1),
    "pendulum k=2 printed": lambda: pendulum.enmpc(1.5, 2, printed=True),
    "omni paper (ball)": lambda: omni.enmpc(0),
    "omni physics model (ball)": lambda: omni.enmpc(
        0, clf_problem=omni.problem(OmniRobot().nominal, 20.0), vanish_at_origin=True),
    "omni box": lambda: omni.enmpc(0, clf_problem=omni_box()),
    "helicopter H-inf": lambda: heli.hinf_enmpc(plants.make("helicopter-nominal")).inner,
}


def states(controller: ENMPC, rng: np.random.Generator, size: int) -> np.ndarray:
    """Random model states (the helicopter's chain coordinates inside the valid attitudes)."""
    return rng.uniform(-1.5, 1.5, (size, controller.n)) * (0.3 if controller.n == 8 else 1.0)


@pytest.mark.parametrize("name", STUDIES)
def test_one_prediction_step_equals_numpy_to_1e12(name):
    """Model, CLF halfspace, guide, projection (ball, box, interval, empty sets), stage
    cost, Euler step and smoothing: one step of the criterion, random states and
    parameters as wide as the bounds."""
    controller = one_step(STUDIES[name]())
    assert controller.kernel_reason == "numba"
    rng = np.random.default_rng(3)
    worst = 0.0
    for x0 in states(controller, rng, 20):
        thetas = rng.uniform(-controller.bound, controller.bound, (64, controller.p))
        ours, ref = controller.horizon_cost(x0, thetas), controller.reference_horizon_cost(
            x0, thetas)
        worst = max(worst, float(np.max(np.abs(ours - ref) / np.abs(ref))))
    assert worst < 1e-12


@pytest.mark.parametrize("name", ["pendulum k=1", "pendulum k=2 printed"])
def test_pendulum_horizon_cost_equals_numpy_to_1e12(name):
    """The whole 1.5 s horizon on candidates as CMA-ES draws them around its warm start."""
    controller = STUDIES[name]()
    rng = np.random.default_rng(4)
    for x0 in ([0.5, -1.0], [-1.0, 2.0], [1.0, 0.0]):
        thetas = controller.theta + rng.normal(0.0, 20.0, (128, controller.p))
        np.testing.assert_allclose(controller.horizon_cost(x0, thetas),
                                   controller.reference_horizon_cost(x0, thetas), rtol=1e-12)


def test_helicopter_horizon_cost_equals_numpy_to_1e10():
    """100 steps of the chains, the H-infinity tightening (disturbance matrix and output
    traced from the study's own functions) and eq. 55's index through T^-1: rounding
    accumulates to about 6e-12 (measured) over the horizon."""
    controller = STUDIES["helicopter H-inf"]()
    rng = np.random.default_rng(7)
    z0 = np.array([0.5, 0.1, 0.2, -0.1, -0.4, 0.0, 0.3, 0.1])
    thetas = controller.theta + rng.normal(0.0, 20.0, (64, controller.p))
    np.testing.assert_allclose(controller.horizon_cost(z0, thetas),
                               controller.reference_horizon_cost(z0, thetas), rtol=1e-10)


def test_omni_horizon_cost_agrees_as_far_as_the_prediction_is_conditioned():
    """Over the omni's 30 steps the GPMN prediction amplifies a rounding difference about
    3x per step (the projection onto the ball's rim), so two correct implementations agree
    to about 1e-8 (measured); the numpy reference moves as much under a 1e-15 relative
    change of the initial state."""
    controller = omni.enmpc(0)
    rng = np.random.default_rng(5)
    x0 = np.array([1.0, 0.0, -1.0, 0.5, 0.3, 0.0])
    thetas = controller.theta + rng.normal(0.0, 10.0, (128, controller.p))
    ref = controller.reference_horizon_cost(x0, thetas)
    gap = np.max(np.abs(controller.horizon_cost(x0, thetas) - ref) / ref)
    itself = np.max(np.abs(controller.reference_horizon_cost(x0 * (1 + 1e-15), thetas) - ref)
                    / ref)
    assert gap < 1e-6 and itself > 1e-11


@pytest.mark.parametrize("kind", [NONE, "interval (ball)", "interval (box)", BALL, BOX])
def test_the_projection_equals_project_rows(kind):
    rng = np.random.default_rng(6)
    m = 1 if isinstance(kind, str) else 3
    a = rng.normal(size=(3000, m)) * 10
    a[::50] = 0.0                                        # flat rows
    b, xi = rng.normal(size=3000) * 300, rng.normal(size=(3000, m)) * 30
    radius, lo, hi = 20.0, np.full(m, -12.0), np.full(m, 12.0)
    u_bound = radius if kind in (BALL, "interval (ball)") else None
    u_box = (lo, hi) if kind in (BOX, "interval (box)") else None
    if kind == "interval (ball)":
        lo, hi = np.full(m, -radius), np.full(m, radius)
    kind = INTERVAL if isinstance(kind, str) else kind
    ref, empty = project_rows(a, b, xi, u_bound, u_box)
    assert kind == NONE or empty.sum() > 100                    # empty sets are exercised
    out, w = np.empty(m), np.empty(m)
    for row, want in zip(zip(a, b, xi, strict=True), ref, strict=True):
        project(*row, kind, radius if u_bound else 0.0, lo, hi, out, w)
        np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)


def test_kernel_choice_and_fallback():
    reference = pendulum.enmpc(0.6)
    parts = (reference.problem, reference.guide)
    numpy_cost = ENMPC(*parts, lambda x, u: np.einsum("...i,...i->...", x, x), T=0.6)
    assert numpy_cost.kernel_reason.startswith("numpy (the CLF condition or stage cost")
    with pytest.raises(ControllerError, match="no compiled horizon cost"):
        ENMPC(*parts, lambda x, u: np.einsum("...i,...i->...", x, x), T=0.6, kernel="numba")
    with pytest.raises(ControllerError, match="kernel must be"):
        ENMPC(*parts, reference.stage_cost, T=0.6, kernel="jax")
    numpy_only = ENMPC(*parts, reference.stage_cost, T=0.6, kernel="numpy")
    assert numpy_only.kernel_reason == "numpy (asked for)"
    assert numpy_only.describe()["kernel"] == "numpy (asked for)"
    # batch-first indexing that a CasADi column reads differently: refused by shape
    batch_only = ENMPC(*parts, lambda x, u: x[:, 0] ** 2 + u[:, 0] ** 2, T=0.6)
    assert batch_only.kernel_reason.startswith("numpy (the traced criterion has the wrong")

    class Tightened(CLFProblem):  # a numpy tightening without its symbolic form
        def tightening(self, x):
            return 0.1 * np.sum(x * x, axis=-1)

    tightened = Tightened(reference.problem.model, reference.problem.clf)
    other = ENMPC(tightened, reference.guide, reference.stage_cost, T=0.6)
    assert other.kernel_reason.startswith("numpy (Tightened overrides tightening")
    compiled = pendulum.enmpc(0.6)
    with pytest.raises(ControllerError, match="need x0 of shape"):
        compiled.horizon_cost(np.zeros(1), np.zeros((2, compiled.p)))


def test_a_numpy_only_model_is_refused_with_a_clear_error():
    model = ControlAffineModel(lambda x: np.asarray(x) * 1.0, lambda x: np.ones((2, 1)),
                               ("a", "b"), ("u",), description="numpy-only")
    with pytest.raises(PlantError, match="does not take CasADi symbols"):
        symbolic_model(model)
