"""The helicopter H-inf GPMN-ENMPC experiment (SPEC §2 Ex. 3), quick run."""

from __future__ import annotations

import json

import numpy as np

import plants
from experiments import helicopter_hinf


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
    result = helicopter_hinf.run(tmp_path, quick=True)
    m = json.loads((tmp_path / "metrics.json").read_text())["metrics"]
    assert m == json.loads(json.dumps(result["metrics"]))
    assert (tmp_path / "response_paper_mode.png").stat().st_size > 0
    rows = {r["case"]: r for r in m["table"]}
    assert rows["index"]["document"] == {"hinf_enmpc": 3280.0, "fl": 5741.0}
    for mode in ("paper_mode", "physics_mode"):
        for label, d in m["details"][mode].items():
            assert np.isfinite(d["index"]) and d["index"] > 0
            # the 3 m/s^2 gust displaces the hover by a few centimetres, no more
            assert d["max_position_error_m"] < 0.2, (mode, label)
            assert d["saturated_samples"] == 0
        assert m["details"][mode]["hinf_enmpc"]["empty_admissible_set_events"] == 0
    assert m["optimiser_ms_median"]["cma_es"] < 1.5 * helicopter_hinf.BUDGET_MS
