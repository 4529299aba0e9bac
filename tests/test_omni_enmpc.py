"""The omni-robot GPMN-ENMPC experiment (Table 4 quick subset, paper and physics mode)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plantlab.cli import main
from plantlab.plants.omni import OmniRobot
from plantlab.studies import omni_enmpc as study


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("omni_enmpc") / "out"
    assert main(["run", "omni-enmpc", "--quick", "--out", str(out)]) == 0
    return out, json.loads((out / "metrics.json").read_text())


def test_omni_enmpc_quick_paper(quick):
    out, record = quick
    assert record["settings"]["cma_generations"] == 4 and record["quick"]
    m = record["metrics"]
    assert len(m["table4"]) == 2
    for row, (_, _, doc_enmpc) in zip(m["table4"], study.TABLE4, strict=False):
        # FL is deterministic: 1501.7 from both states (ours; the document's 2661.7 and
        # 3619.5 come from an FL with unknown gains)
        assert row["paper_mode"]["fl"] == pytest.approx(1501.7, rel=1e-3)
        assert row["paper_mode"]["enmpc"] < row["paper_mode"]["fl"]
        assert row["paper_mode"]["enmpc"] < 1.1 * doc_enmpc
    assert m["max_input_norm"] <= 20.0 + 1e-9
    assert m["infeasible_steps"] == 0
    assert m["count_enmpc_below_fl"] == 2


def test_omni_enmpc_quick_physics(quick):
    out, record = quick
    m = record["metrics"]
    first, second = m["table4"]
    assert second["physics_mode"] is None
    diagnostics = m["physics"][str(first["case"])]
    bound = OmniRobot().traction_limit()
    for name in ("fl", "enmpc"):
        d = diagnostics[name]
        assert first["physics_mode"][name] == d["cost"]
        assert all(np.isfinite(v) for v in d.values() if v is not None)
        # both laws brake on the traction ball from Table 4's far-out state
        assert 0.95 * bound < d["max_input_norm"] <= bound * (1 + 1e-9)
        assert d["plant_saturated_samples"] == 0
        # braking within traction: no wheel spin-up, no hopping, coming back
        assert d["max_wheel_speed_ratio"] < 1.2
        assert d["max_base_height_deviation_m"] < 1e-3
        assert d["final_norm"] < 0.5 * d["initial_norm"]
    assert diagnostics["fl"]["infeasible_samples"] == 0
    assert diagnostics["enmpc"]["infeasible_samples"] > 0  # far out: steepest decrease
    assert "physics_probe_ball20" not in m
    for name in ("responses.png", "paths.png", "physics_enmpc.npz"):
        assert (out / name).stat().st_size > 0
    assert not (out / "physics_enmpc.mp4").exists()


def test_models_are_batch_first():
    """The printed and the MJCF-derived models give for a batch what they give per row."""
    rng = np.random.default_rng(3)
    for model in (study.printed_model(), study.printed_model(-1.0), OmniRobot().nominal):
        x = rng.uniform(-5, 5, (4, 6))
        f, g = model.f(x), model.g(x)
        for i, xi in enumerate(x):
            np.testing.assert_allclose(f[i], model.f(xi), rtol=1e-14)
            np.testing.assert_allclose(g[i], model.g(xi), rtol=1e-14)
