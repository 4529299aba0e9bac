"""The pendulum GPMN-ENMPC experiment (quick subset: Table 1 T = 0.8, k = 1, one physics
cell, one row each of Tables 2 and 3)."""

from __future__ import annotations

import json
import math

import pytest

from plantlab.cli import main


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("enmpc") / "out"
    assert main(["run", "pendulum-enmpc", "--quick", "--out", str(out)]) == 0
    return out, json.loads((out / "metrics.json").read_text())["metrics"]


def test_table1_paper_mode_and_pmn(quick):
    _, m = quick
    for row in m["table1"]:  # T = 0.8: SPEC's prototype came within +/-2.2 %
        # both optimisers are seeded and run under evaluation budgets (deterministic);
        # measured: GA +2.2 %/+1.5 %, CMA-ES +2.5 %/+0.8 % (x0 = (-1, 2), (0.5, -1))
        assert abs(row["paper_mode"]["ga_50x50"] / row["document"] - 1) < 0.1
        assert abs(row["paper_mode"]["cma_es"] / row["document"] - 1) < 0.05
    assert 250 < m["pmn_cost_growth_from_(-1,2)"]["J(10 s)"] < 350  # SPEC: 303
    # CMA-ES: at most 128 + 20 x 48 = 1088 evaluations per optimisation (restarts inside
    # the budget; measured median 1072), the GA 2402
    evaluations = m["optimiser_evaluations_median"]
    assert 1000 < evaluations["cma_es"] <= 1088 and evaluations["ga_50x50"] == 2402


def test_physics_mode_is_sane_and_reports_the_cart(quick):
    out, m = quick
    rows = [row for row in m["table1"] if row["physics_mode"]]
    assert rows
    for row in rows:
        for name, cost in row["physics_mode"].items():
            assert math.isfinite(cost)
            assert 2 / 3 < cost / row["paper_mode"][name] < 1.5
    for cart in m["physics_mode_cart"]:
        assert cart["max_abs_cart_position_m"] > 5.0  # beyond the MJCF's 5 m rail
        assert not cart["reached_rail"] and cart["saturated_samples"] == 0
        assert math.isfinite(cart["final_cart_velocity_m_s"])
    assert m["reduced_model_check"]["max_abs_error_rad_s2"] < 1e-8
    assert (out / "fig7.png").stat().st_size > 0
    assert (out / "pendulum_physics.mp4").stat().st_size > 0


def test_tables_2_and_3_rows(quick):
    _, m = quick
    for table in ("table2", "table3"):
        assert m[table]
        for row in m[table]:
            assert {"case", "document", "euler_plant", "physics_mode"} <= set(row)
    # quick runs last 5 s (most of J accrues in the first 3 s). GPMN-ENMPC with the GA
    # 50 x 50: the document's 28.1 (measured 24.2 in paper mode, the document's setting is
    # closer to the Euler plant); Primbs costs more at equal GA effort, as in Table 3
    costs = {row["case"]["method"]: row["paper_mode"]["cost"] for row in m["table3"]}
    assert set(costs) == {"primbs", "enmpc"}
    assert 0.8 < costs["enmpc"] / 28.1 < 1.1
    assert costs["primbs"] > costs["enmpc"]
    assert m["table2"][0]["paper_mode"]["cost"] == costs["enmpc"]  # one shared run
