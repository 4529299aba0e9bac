"""The omni-robot GPMN-ENMPC experiment (paper mode, Table 4 quick subset)."""

from __future__ import annotations

import json

import numpy as np

from experiments import omni_enmpc


def test_ball_projection_matches_clf_problem():
    problem = omni_enmpc.omni_problem()
    rng = np.random.default_rng(0)
    for _ in range(300):
        a = rng.normal(size=3) * rng.choice([0.1, 1.0, 10.0])
        b = rng.normal() * rng.choice([1.0, 10.0, 100.0])
        xi = rng.normal(size=3) * rng.choice([1.0, 10.0, 50.0])
        u, bad = omni_enmpc.project_ball(a[None], np.array([b]), xi[None], 20.0)
        if b < -20.0 * np.linalg.norm(a) * (1 + 1e-12):
            assert bad[0]
            continue
        assert not bad[0]
        np.testing.assert_allclose(u[0], problem.project(a, b, xi), atol=1e-9)


def test_omni_enmpc_quick(tmp_path):
    result = omni_enmpc.run(tmp_path, quick=True)
    m = json.loads((tmp_path / "metrics.json").read_text())["metrics"]
    assert m == json.loads(json.dumps(result["metrics"]))
    assert len(m["table4"]) == 2
    for row, (x0, doc_fl, doc_enmpc) in zip(m["table4"], omni_enmpc.OMNI_TABLE4, strict=False):
        assert row["case"] == list(x0)
        assert row["document"] == {"fl": doc_fl, "enmpc": doc_enmpc}
        assert row["physics_mode"] is None
        # measured: FL 1501.7 on both; ENMPC about 1250 (T = 3, 60 ms CMA-ES)
        assert row["paper_mode"]["enmpc"] < row["paper_mode"]["fl"]
        assert row["paper_mode"]["enmpc"] < 1.1 * doc_enmpc
    assert m["max_input_norm"] <= 20.0 + 1e-9
    assert m["infeasible_steps"] == 0
    assert m["count_enmpc_below_fl"] == 2
