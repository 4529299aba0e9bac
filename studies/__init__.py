"""What belongs to one study (like dm_control's Task): one module per study.

Each module holds its study's constants and tables (the document's numbers, each in one
place), CLFs and cost weights, scenarios and initial states, baselines and diagnostics,
and the plants of its modes:

- :mod:`plantlab.studies.pneumatic_servo` (SPEC §1), :mod:`plantlab.studies.pendulum_enmpc`,
  :mod:`plantlab.studies.omni_enmpc`, :mod:`plantlab.studies.helicopter_hinf` (SPEC §2),
  :mod:`plantlab.studies.adp` (SPEC §4), :mod:`plantlab.studies.rehab_arm` (SPEC §5);
  :mod:`plantlab.studies.robot_arms` (ours: the arm controllers on example-robot-data).

A study may declare the default scenario of a plant it owns (its ``SCENARIOS``, by plant
class; subclasses inherit it); :func:`scenario` looks it up and otherwise returns the
plant's own :meth:`plantlab.plants.base.SampledPlant.default_scenario`.
"""

from __future__ import annotations

from typing import Any

from plantlab.plants.rollout import Scenario


def scenario(plant: Any) -> Scenario:
    """The default scenario of ``plant``: its study's, else the plant's own."""
    from plantlab.studies import rehab_arm, robot_arms  # the studies declaring scenarios

    declared = {**rehab_arm.SCENARIOS, **robot_arms.SCENARIOS}
    for cls in type(plant).__mro__:
        if cls in declared:
            return declared[cls](plant)
    return plant.default_scenario()
