"""Model-free Q-learning on MuJoCo physics data vs the LQR of mjd_transitionFD."""

from __future__ import annotations

import json

from plantlab.cli import main


def test_adp_mujoco_learns_the_lqr_gains(tmp_path):
    out = tmp_path / "adp"
    assert main(["run", "adp-mujoco", "--quick", "--out", str(out)]) == 0
    result = json.loads((out / "metrics.json").read_text())["metrics"]
    for name in ("cartpole", "helicopter"):
        m = result[name]
        assert m["k_rel_err"] < 0.1 * m["k0_rel_err"]  # learning improved the rough K0 10x
        assert m["k_rel_err"] < 5e-3
        assert abs(m["cost_ratio"] - 1.0) < 1e-3  # same closed-loop cost as the model's LQR
    assert (out / "cartpole_q_learning.png").exists()
