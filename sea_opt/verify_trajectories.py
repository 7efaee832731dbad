"""Per-sample trajectories of a few designs of the time-domain stage, for the figures and
the report: the run drawn is the first of each design's float64 confirmation runs
(sea_opt.confirm), so the trajectory drawn is the one judged. Units: SI (rotary N m, rad)."""

from __future__ import annotations

import numpy as np

from . import confirm
from .verify import plant_columns, rollout_columns, sampled_radius
from .verify_settings import VerifySettings


def trajectories(s, vs: VerifySettings, index: np.ndarray) -> dict:
    """Per-sample trajectories of a few grid designs (flat indices, which are also their
    noise keys) for every scenario; see `design_trajectories`."""
    if index.size == 0:
        return {}
    ds = s.space
    ic, ik, i1, i2 = ds.unravel(index)
    values = np.stack([ds.k_s[ik], ds.g1[i1], ds.g2[i2]], axis=1)
    keys = np.asarray(index, dtype=np.int64).astype(np.uint32)
    return design_trajectories(s, vs, ic, values, keys)


def design_trajectories(s, vs: VerifySettings, combo: np.ndarray, values: np.ndarray,
                        keys: np.ndarray) -> dict:
    """Per-sample trajectories of a few designs given as (pair index, values = (k_s [N/m or
    N m/rad], g1, g2) in the study's gain mode, SI) for every scenario (numpy arrays, batch
    first), plus the designs' F_sat and V_sat for drawing the saturation limit, the
    sampled-loop spectral radius and (`rollout_metrics`) the rollout metrics of these runs.
    The run drawn is the first of the designs' float64 confirmation runs (sea_opt.confirm;
    its verdict is the mean over verify.reference_runs such runs).
    Design i's sensor noise is seeded from keys[i]: pass the key its verdict
    was computed with (`VerifyResult.noise_keys`, or the flat index of a grid design) so
    that the trajectory drawn is the one judged."""
    if np.asarray(combo).size == 0:
        return {}
    values = np.asarray(values, dtype=np.float64)
    cols = plant_columns(s, np.asarray(combo, dtype=np.int64), values[:, 0], values[:, 1],
                         values[:, 2])
    # The confirmation's first run (sea_opt.confirm): float64, the reference step, the
    # sensor's quantizer phase drawn from the run's key.

    ref_keys = confirm.reference_keys(np.asarray(keys, dtype=np.uint32), vs.reference_runs)
    ctl, sensor = confirm.reference_settings(vs)
    # The confirmation's batch shape and program (sea_opt.confirm.confirmation_batch), so
    # nothing is compiled here that the confirmation compiled already.
    roll, _, trajs = rollout_columns(vs, cols, ref_keys[::vs.reference_runs],
                                     keep_trajectory=True, controller=ctl, dtype=np.float64,
                                     sensor=sensor, batch=confirm.confirmation_batch(vs),
                                     with_radius=False)
    radius = sampled_radius(vs, cols)
    out = {name: {k: np.asarray(getattr(t, k)) for k in t.__dataclass_fields__}
           for name, t in trajs.items()}
    out["F_sat"] = cols["F_sat"]
    out["V_sat"] = cols["V_sat"]
    out["radius"] = radius
    out["rollout_metrics"] = roll  # scenario → RolloutMetrics field → array, of these runs
    return out
