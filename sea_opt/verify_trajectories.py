"""Per-sample trajectories of a few designs of the time-domain stage, for the figures and
the report: the run drawn is the first of each design's float64 confirmation runs
(sea_opt.confirm), so the trajectory drawn is the one judged. Units: SI (rotary N m, rad)."""

from __future__ import annotations

import atexit
import threading

import numpy as np

from . import confirm, verify_drivetrain
from .verify import plant_columns, rollout_columns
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


TRAJECTORY_BATCH = 256
"""Designs per batch of `design_trajectories` (padded): one fixed shape, so its programs can
be compiled before the designs are known (`prepare_trajectory_programs`)."""

_preparing: list[threading.Thread] = []


def prepare_trajectory_programs(vs: VerifySettings) -> None:
    """Start compiling `design_trajectories`' programs (every scenario, float64, the
    reference step, TRAJECTORY_BATCH designs) in a background thread: one call on placeholder
    designs fills jax's cache, so the call on the drawn designs only runs. Returns at once;
    `design_trajectories` waits for it. Errors there are left to the real call to raise."""
    ctl, sensor = confirm.reference_settings(vs)
    n = TRAJECTORY_BATCH
    one = np.ones(n)
    cols = {"m_m": one, "b_m": one, "k_s": 1e3 * one, "F_sat": 1e3 * one, "V_sat": one,
            "K_p": one, "K_d": 0.01 * one}
    if vs.drivetrain is not None:  # the same program as the designs': their drive train
        pairs = np.asarray(vs.drivetrain.backlash_by_combo).size
        cols.update(verify_drivetrain.columns(vs.drivetrain, np.full(pairs, np.inf),
                                              np.zeros(n, np.int64)))

    def work():
        try:
            rollout_columns(vs, cols, np.zeros(n, np.uint32), keep_trajectory=True,
                            controller=ctl, dtype=np.float64, sensor=sensor, batch=n)
        except Exception:  # noqa: BLE001  (the real call reports it)
            pass

    th = threading.Thread(target=work, name="sea-opt-trajectory-compile", daemon=True)
    if not _preparing:
        atexit.register(wait_for_trajectory_programs)  # never exit mid-compile
    th.start()
    _preparing.append(th)


def wait_for_trajectory_programs() -> None:
    """Join the threads `prepare_trajectory_programs` started."""
    while _preparing:
        _preparing.pop().join()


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
    wait_for_trajectory_programs()
    roll, radius, trajs = rollout_columns(vs, cols, ref_keys[::vs.reference_runs],
                                          keep_trajectory=True, controller=ctl,
                                          dtype=np.float64, sensor=sensor,
                                          batch=TRAJECTORY_BATCH)
    out = {name: {k: np.asarray(getattr(t, k)) for k in t.__dataclass_fields__}
           for name, t in trajs.items()}
    out["F_sat"] = cols["F_sat"]
    out["V_sat"] = cols["V_sat"]
    out["radius"] = radius
    out["rollout_metrics"] = roll  # scenario → RolloutMetrics field → array, of these runs
    return out
