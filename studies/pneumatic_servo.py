"""SPEC §1: NN generalised predictive control of a pneumatic servo (Sørensen, Nørgaard,
Ravn, Poulsen 1999), the study's part.

Identification as in the study: 3000 samples at 0.1 s for training and as many for
validation, NNARX(4, 4, 1) with 12 hidden units trained by Levenberg-Marquardt (5
restarts), the hidden-unit count chosen by a sweep. The controller is
:class:`plantlab.controllers.nngpc.NNGPC`, whose defaults are the study's tuning (``N1 =
1, N2 = 10, Nu = 2, rho = 0.05``). The reference of Fig. 3: steps of increasing amplitude
up to nearly the full stroke (:data:`LEVELS`, each held :data:`HOLD_S`).
"""

from __future__ import annotations

import numpy as np

from plantlab.controllers.nngpc import NNGPC
from plantlab.identification.nnarx import Lags
from plantlab.plants.references import Reference, steps
from plantlab.plants.trajectory import Trajectory

LAGS = Lags(4, 4, 1)
"""The study's model orders NNARX(n = 4, m = 4, d = 1)."""
HIDDEN = 12
"""Hidden units (the study's choice by a sweep)."""
SAMPLES = 3000
"""Samples per dataset (300 s at 0.1 s)."""
RESTARTS = 5
"""Levenberg-Marquardt restarts (ours)."""
SWEEP = (2, 4, 6, 8, 10, 12, 14, 16)
"""Hidden-unit counts of the structure sweep."""
LEVELS = (0.0, 0.01, -0.01, 0.025, -0.025, 0.05, -0.05, 0.1, -0.1, 0.15, -0.15, 0.22, -0.22)
"""Set-point levels (m): steps of 0.02, 0.05, 0.1, 0.2, 0.3 and 0.44 m, up and down."""
HOLD_S = 5.0
"""Seconds each level is held."""
PAPER = {
    "figure": "Fig. 3: steps of increasing amplitude up to nearly the full stroke",
    "result": "smooth response, little or no overshoot, same behaviour for small and large "
              "steps, u within -5..5",
    "identification": {"hidden": HIDDEN, "lags": list(LAGS.as_tuple()), "samples": SAMPLES,
                       "dt": 0.1},
}
"""The document's result (its tuning is the controller's defaults, recorded with it)."""


class CostComparingNNGPC(NNGPC):
    """NNGPC that also solves each sample's problem the study's way (unconstrained, then
    clipped) and records both optimal costs, outside the timed solve."""

    def compute(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        u = super().compute(t, y, r)
        costs = self.mode_costs()
        self.stats.update(cost_inside=costs["inside"], cost_clip=costs["clip"])
        return u


def step_reference(levels: tuple[float, ...] = LEVELS, hold_s: float = HOLD_S) -> Reference:
    """Piecewise-constant reference through ``levels``, each held ``hold_s`` seconds."""
    return steps(np.arange(len(levels)) * hold_s, list(levels))


def step_overshoots(traj: Trajectory, levels: tuple[float, ...], hold_s: float) -> list[float]:
    """Overshoot (% of the step size) after each step of the reference."""
    n_hold = int(round(hold_s / traj.dt))
    y = traj.output[:, 0]
    out = []
    for i in range(1, len(levels)):
        size = levels[i] - levels[i - 1]
        window = y[i * n_hold : (i + 1) * n_hold]
        beyond = np.sign(size) * (window - levels[i])
        out.append(float(max(0.0, beyond.max()) / abs(size) * 100.0))
    return out
