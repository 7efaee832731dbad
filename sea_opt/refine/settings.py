"""RefineSettings: how the refinement runs (the [refine] section of a study)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RefineSettings:
    """How the refinement runs.

    scalarizations: weight vectors per (motor, transmission) pair in stage 1 [-]
    focus_scalarizations: weight vectors per pair in stage 2, on average, for the pairs that
        reach the front after stage 1 [-] (shared in proportion to each pair's part of the
        front, `focus_counts`); 0 skips stage 2
    rounds: augmented-Lagrangian rounds [-]; between two rounds the multipliers and the
        penalty are updated (rounds − 1 updates; 1 is a pure penalty)
    steps: adam steps per round [-]
    learning_rate: adam step size in the normalized box [-] (cosine-decayed to 1 % of it)
    penalty: initial μ [-]; penalty_growth: μ factor per round [-]
    temperature: τ of the smooth Chebyshev maximum [-]
    densify: designs interpolated (in the unit box) between neighbouring designs of one pair
        on the final front, per neighbour pair [-], each evaluated exactly once; 0 skips it
    start_k_s_count: k_s values of the grid refinement starts from, a subset of the study's
        k_s grid [-]; 0 takes all of them. A coarse start spends fewer
        evaluations before the first step (the solves then move k_s off the grid); a pair
        with no feasible design in it is started from more values (`start_grid`).
    start_gain_count: values of each gain the start grid takes from the study's [-]; 0
        takes them all. As with k_s, the solves move the gains between grid values.
    """

    scalarizations: int = 16
    focus_scalarizations: int = 192
    rounds: int = 2
    steps: int = 5
    learning_rate: float = 0.03
    penalty: float = 10.0
    penalty_growth: float = 4.0
    temperature: float = 0.01
    densify: int = 0
    start_k_s_count: int = 8
    start_gain_count: int = 3

    def __post_init__(self) -> None:
        for name in ("scalarizations", "rounds", "steps"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"RefineSettings.{name} must be a whole number >= 1, got {v!r}")
        for name in ("learning_rate", "penalty", "temperature"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"RefineSettings.{name} must be a positive finite number, "
                                 f"got {v!r}")
        for name in ("focus_scalarizations", "densify"):
            f = getattr(self, name)
            if not isinstance(f, int) or isinstance(f, bool) or f < 0:
                raise ValueError(f"RefineSettings.{name} must be a whole number >= 0, "
                                 f"got {f!r}")
        for name in ("start_k_s_count", "start_gain_count"):
            c = getattr(self, name)
            if not isinstance(c, int) or isinstance(c, bool) or (c != 0 and c < 2):
                raise ValueError(f"RefineSettings.{name} must be 0 (all of the study's values) "
                                 f"or a whole number >= 2, got {c!r}")
        g = self.penalty_growth
        if not isinstance(g, int | float) or not math.isfinite(g) or g < 1:
            raise ValueError(f"RefineSettings.penalty_growth must be a finite number >= 1, "
                             f"got {g!r}")

    @property
    def total_steps(self) -> int:
        return self.rounds * self.steps


def settings_from_config(section: dict) -> RefineSettings:
    """RefineSettings from a resolved [refine] section (sea_opt.study.stage_keys.REFINE_KEYS)."""
    return RefineSettings(**{k: v for k, v in section.items() if k != "enabled"})
