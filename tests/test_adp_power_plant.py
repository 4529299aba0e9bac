"""The power-plant ADP experiment against scipy's Riccati solutions and the document."""

from __future__ import annotations

import json

import numpy as np

from plantlab.cli import main
from plantlab.studies.adp import DOCUMENT_CT_HDP, care


def test_scipy_care_is_the_documents_ct_hdp_result():
    np.testing.assert_allclose(care(), DOCUMENT_CT_HDP, atol=5e-5)  # printed to 4 digits


def test_adp_power_plant_metrics(tmp_path):
    out = tmp_path / "adp"
    assert main(["run", "adp-power-plant", "--quick", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())["metrics"]
    # 40 updates of 1.5 s (60 s) from P0 = 0 leave P this far from the CARE solution
    # (measured 3.190e-3, as integral RL on exact data in test_adp_continuous)
    assert 3.1e-3 < m["ct_hdp_rel_err"] < 3.3e-3
    assert m["ct_hdp_rel_err"] < 1e-2  # not yet converged at 60 s (document: 4 digits)
    # quick: 120 updates (7.7e-9 measured); the full run goes on to 200 (6.7e-12)
    assert m["ct_hdp_converged_rel_err"] < 1e-7 and m["ct_hdp_updates_to_1e-6"] <= 120
    assert m["ct_hdp_iter39_vs_document"] < 1.5e-4
    assert m["kleinman_iters"] <= 10
    assert m["q_learning_rel_err"] < 1e-10 and m["hinf_rel_err"] < 1e-6
    assert m["dt_adhdp_rel_err"] < 1e-2 and m["dt_adhdp_updates"] == 400
    # the seeds' DT ADHDP matrix: our 400th update is 10x closer to it than the DARE is
    assert m["dt_adhdp_vs_document"] < 2e-3 < m["dare_vs_document_dt_adhdp"]
    # forward-in-time HDP = the backward Riccati recursion (finite-horizon LQ, batch LS)
    assert m["hdp_vs_backward_riccati_max_rel"] < 1e-12
    assert (out / "p_entries.png").exists() and (out / "hdp_vs_riccati.png").exists()
