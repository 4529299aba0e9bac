"""The omni-robot GPMN-ENMPC experiment (Table 4 quick subset, paper and physics mode)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plantlab.experiments import omni_enmpc
from plantlab.plants.omni import OmniRobot, printed_model


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("omni_enmpc")
    result = omni_enmpc.run(out, quick=True)
    return out, result


def test_omni_enmpc_quick_paper(quick):
    out, result = quick
    m = json.loads((out / "metrics.json").read_text())["metrics"]
    assert m == json.loads(json.dumps(result["metrics"]))
    assert len(m["table4"]) == 2
    for row, (x0, doc_fl, doc_enmpc) in zip(m["table4"], omni_enmpc.OMNI_TABLE4, strict=False):
        assert row["case"] == list(x0)
        assert row["document"] == {"fl": doc_fl, "enmpc": doc_enmpc}
        # measured: FL 1501.7 on both; ENMPC about 1250 (T = 3, 60 ms CMA-ES)
        assert row["paper_mode"]["enmpc"] < row["paper_mode"]["fl"]
        assert row["paper_mode"]["enmpc"] < 1.1 * doc_enmpc
    assert m["max_input_norm"] <= 20.0 + 1e-9
    assert m["infeasible_steps"] == 0
    assert m["count_enmpc_below_fl"] == 2


def test_omni_enmpc_quick_physics(quick):
    out, result = quick
    m = result["metrics"]
    first, second = m["table4"]
    assert second["physics_mode"] is None
    diagnostics = m["physics"][str(first["case"])]
    bound = OmniRobot().traction_limit()
    for name in ("fl", "enmpc"):
        d = diagnostics[name]
        assert first["physics_mode"][name] == d["cost"]
        assert all(np.isfinite(v) for v in d.values() if v is not None)
        assert d["input_bound"] == bound
        assert d["max_input_norm"] <= bound * (1 + 1e-9)
        assert d["plant_saturated_samples"] == 0
        # braking within traction: no wheel spin-up, no hopping, coming back
        assert d["max_wheel_speed_ratio"] < 1.2
        assert d["max_base_height_deviation_m"] < 1e-3
        assert d["final_norm"] < 0.5 * d["initial_norm"]
    assert diagnostics["fl"]["infeasible_samples"] == 0
    assert diagnostics["enmpc"]["infeasible_samples"] > 0  # far out: steepest decrease
    assert np.isfinite(m["optimiser_ms_median"]["cma_es_physics"])
    assert "physics_probe_ball20" not in m
    for name in ("responses.png", "paths.png", "physics_enmpc.npz"):
        assert (out / name).stat().st_size > 0
    assert not (out / "physics_enmpc.mp4").exists()


def test_omni_batch_dynamics_reads_either_model():
    rng = np.random.default_rng(3)
    for model in (printed_model(), printed_model(-1.0), OmniRobot().nominal):
        dyn = omni_enmpc.omni_batch_dynamics(model)
        x = rng.uniform(-5, 5, (4, 6))
        f, g = dyn(x)
        for i, xi in enumerate(x):
            assert np.allclose(f[i], model.f(xi)) and np.allclose(g[i], model.g(xi))


def test_omni_batch_dynamics_refuses_other_models():
    base = printed_model()
    other = type(base)(lambda x: base.f(x) + x[0] ** 2, base.g, base.state_names,
                       base.input_names)
    with pytest.raises(ValueError, match="not an omni_model"):
        omni_enmpc.omni_batch_dynamics(other)
