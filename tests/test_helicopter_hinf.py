"""The helicopter H-inf GPMN-ENMPC experiment (SPEC §2 Ex. 3), quick run."""

from __future__ import annotations

import json

import numpy as np

from plantlab import plants
from plantlab.cli import main
from plantlab.controllers.feedback_linearization import CHAIN_A, CHAIN_B
from plantlab.studies import helicopter_hinf


def test_chain_gains_place_the_poles_and_the_guide_reproduces_fl():
    np.testing.assert_allclose(np.sort(np.roots(np.r_[1.0, helicopter_hinf.chain_gains(3.0)
                                                        [::-1]]).real), [-3.0] * 4, atol=1e-3)
    plant = plants.make("helicopter-nominal")
    controller = helicopter_hinf.hinf_enmpc(plant)
    enmpc = controller.inner
    z = np.array([0.01, -0.02, 0.3, 0.1, -0.02, 0.01, 0.2, -0.1])
    fl_v = -np.array([helicopter_hinf.chain_gains(helicopter_hinf.FL_POLE) @ z[:4],
                      helicopter_hinf.chain_gains(helicopter_hinf.FL_POLE) @ z[4:]])
    np.testing.assert_allclose(enmpc.guide(z, enmpc.theta), fl_v, rtol=1e-9)


def test_helicopter_hinf_quick(tmp_path):
    assert main(["run", "helicopter-hinf", "--quick", "--out", str(tmp_path / "out")]) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())["metrics"]
    assert (tmp_path / "out" / "response_paper_mode.png").stat().st_size > 0
    rows = {r["case"]: r for r in m["table"]}
    for mode in ("paper_mode", "physics_mode"):
        for label, d in m["details"][mode].items():
            assert np.isfinite(d["index"])
            # the 3 m/s^2 gust displaces the hover by a few centimetres, no more
            assert d["max_position_error_m"] < 0.2, (mode, label)
            assert d["saturated_samples"] == 0
            # the gust's tilt: atan(3 / 9.8) = 0.30 rad in pitch and roll, signs opposite
            assert np.allclose(np.abs(d["final_attitude_rad"]), 0.31, atol=0.03), (mode, label)
        for label in ("hinf_enmpc", "hinf_enmpc_fl_clf"):
            assert m["details"][mode][label]["empty_admissible_set_events"] == 0
        # over the first 3 s (the transient) the H-inf law with the CLF of our FL design
        # beats FL's index and the printed P4 about ties it (measured 0.95 and 1.02-1.03 of
        # FL's; docs/clf-nmpc.md has the 24 s run)
        index = rows["index"][mode]
        assert m["index_below_fl"][mode]["hinf_enmpc_fl_clf"]
        assert index["hinf_enmpc_fl_clf"] / index["fl"] < 0.97
        assert index["hinf_enmpc"] / index["fl"] < 1.06


def _hinf_form(block: np.ndarray, chains) -> np.ndarray:
    """Quadratic form of the H-inf decrease condition under the FL law at the trim:
    ``Acl'P + P Acl + 2 P E E' P / gamma^2 + C'C / 2 + sigma I`` (<= 0: condition met)."""
    a, b = np.kron(np.eye(2), CHAIN_A), np.kron(np.eye(2), CHAIN_B)
    gains = helicopter_hinf.chain_gains(helicopter_hinf.FL_POLE)
    closed = a - b @ np.kron(np.eye(2), gains[None])
    p = np.kron(np.eye(2), block)
    e = chains.disturbance_matrix(np.zeros(8))
    c = np.zeros((2, 8))
    c[0, 0] = c[1, 4] = helicopter_hinf.OUTPUT_GAIN
    return (closed.T @ p + p @ closed + 2 * p @ e @ e.T @ p / helicopter_hinf.GAMMA**2
            + 0.5 * c.T @ c + helicopter_hinf.SIGMA * np.eye(8))


def test_fl_designed_clf_keeps_the_fl_law_and_the_printed_p4_does_not():
    """With P from the FL chain's Lyapunov equation the FL law meets the H-inf decrease
    condition near the trim (negative definite form), so the GPMN law returns it unchanged,
    also along the form's worst direction; with the printed P4 the law is changed."""
    plant = plants.make("helicopter-nominal")
    chains = helicopter_hinf.chains(plant)
    fl_block = helicopter_hinf.fl_clf_block()
    eig, vec = np.linalg.eigh(_hinf_form(fl_block, chains))
    assert eig.max() < 0
    assert np.linalg.eigvalsh(_hinf_form(helicopter_hinf.P4, chains)).max() > 0
    gains = helicopter_hinf.chain_gains(helicopter_hinf.FL_POLE)
    rng = np.random.default_rng(1)
    z = rng.normal(size=(200, 8)) * [0.05, 0.2, 1.0, 3.0, 0.05, 0.2, 1.0, 3.0]
    z = np.vstack([z, 1e-3 * vec[:, -1], 1e-2 * vec[:, -1]])
    v = -np.stack([z[:, :4] @ gains, z[:, 4:] @ gains], axis=1)
    changed = {}
    for name, block in (("fl_clf", fl_block), ("printed", helicopter_hinf.P4)):
        problem = helicopter_hinf.hinf_enmpc(plant, clf_block=block).inner.problem
        u = np.stack([problem.gpmn(zi, vi) for zi, vi in zip(z, v, strict=True)])
        changed[name] = int(np.sum(np.abs(u - v).max(axis=1) > 1e-9 * (1 + np.abs(v).max())))
    assert changed["fl_clf"] == 0
    assert changed["printed"] > 0
