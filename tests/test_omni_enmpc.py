"""The omni-robot GPMN-ENMPC experiment (paper mode, Table 4 quick subset)."""

from __future__ import annotations

import json

from experiments import omni_enmpc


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
