"""The pendulum GPMN-ENMPC experiment (paper mode, Table 1 quick subset)."""

from __future__ import annotations

import json

from experiments.cli import main


def test_pendulum_enmpc_quick(tmp_path):
    out = tmp_path / "enmpc"
    assert main(["run", "pendulum-enmpc", "--quick", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())["metrics"]
    for row in m["table1"]:  # T = 0.8: SPEC's prototype came within +/-2.2 %
        for cost in row["paper_mode"].values():
            assert abs(cost / row["document"] - 1) < 0.1
    assert 250 < m["pmn_cost_growth_from_(-1,2)"]["J(10 s)"] < 350  # SPEC: 303
    assert m["optimiser_ms_median"]["cma_es"] < m["optimiser_ms_median"]["ga_50x50"]
