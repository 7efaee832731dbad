"""The seasize peer case (sea_opt.seasize_case) against a separate plain-numpy computation of
the peer's model, and the committed results/seasize-case/ against a fresh run."""

from __future__ import annotations

import csv
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sea_opt import seasize_case

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "studies/seasize-case.toml"
DATA = ROOT / "studies/data/seasize-case"


def numpy_peer(n_ratio: float, k: float) -> dict[str, float]:
    """The peer's sizing arithmetic written out: θ_m = N(θ + τ/K), its derivatives from the
    profile's own columns, τ_m = J α_m + τ/N (η = 1), limits from motor.toml."""
    with open(DATA / "profile_filtered.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    col = {c: np.array([float(r[c]) for r in rows]) for c in rows[0]}
    motor = tomllib.loads((DATA / "motor.toml").read_text())["motor"]
    c = 0.0 if math.isinf(k) else 1.0 / k
    speed = n_ratio * (col["anglevel_rad_s"] + c * col["loadvel_Nm_s"])
    accel = n_ratio * (col["angleaccel_rad_s2"] + c * col["loadaccel_Nm_s2"])
    torque = motor["INERTIAkgm"] * accel + col["load_Nm"] / n_ratio
    rpm = 2 * math.pi / 60
    w0, wn = motor["NOLOADSPEEDrpm"] * rpm, motor["NOMINALSPEEDrpm"] * rpm
    tn, ts = motor["NOMINALTORQUENm"], motor["STALLTORQUENm"]
    w = np.abs(speed)
    env = np.where(w <= w0, np.maximum.reduce([tn * (w0 - w) / (w0 - wn),
                                               ts + (tn - ts) * w / wn, 0 * w]), 0.0)
    rms = float(np.sqrt(np.mean(torque**2)))
    peak = float(np.max(np.abs(torque)))
    return {"torque_rms_N_m": rms, "torque_peak_N_m": peak,
            "speed_peak_rad_s": float(w.max()),
            "mech_power_peak_W": float(np.max(np.abs(torque * speed))),
            "feasible": bool(rms <= tn * motor["overloadfactor"]
                             and peak <= tn * motor["peakfactor"]
                             and w.max() <= w0 and np.all(np.abs(torque) <= env))}


@pytest.fixture(scope="module")
def case():
    return seasize_case.load(CASE)


def test_points_match_a_plain_numpy_computation(case):
    n = np.array([50.0, 81.0, 100.0, 140.0, 81.0])
    k = np.array([math.inf, 100.0, 150.0, 300.0, 200.0])
    got = seasize_case.evaluate(case, n, k, fuller=False)
    for i in range(n.size):
        want = numpy_peer(n[i], k[i])
        for key in ("torque_rms_N_m", "torque_peak_N_m", "speed_peak_rad_s",
                    "mech_power_peak_W"):
            # Same arithmetic in another order: float64 rounding only.
            assert got[key][i] == pytest.approx(want[key], rel=1e-12), (key, n[i], k[i])
        assert bool(got["feasible"][i]) == want["feasible"]


def test_committed_results_are_a_fresh_run(case):
    rigid = seasize_case.gear_range(case, math.inf, False)["feasible_N"]
    # The feasible range from the peer's N scan, checked against the numpy model at the
    # scan values on either side of each end.
    scan = np.linspace(1.0, 200.0, 500)
    lo, hi = rigid[0][0], rigid[-1][1]
    i_lo, i_hi = int(np.argmin(abs(scan - lo))), int(np.argmin(abs(scan - hi)))
    assert numpy_peer(scan[i_lo], math.inf)["feasible"]
    assert not numpy_peer(scan[i_lo - 1], math.inf)["feasible"]
    assert numpy_peer(scan[i_hi], math.inf)["feasible"]
    assert not numpy_peer(scan[i_hi + 1], math.inf)["feasible"]
    with open(ROOT / "results/seasize-case/points_peer_model.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    n, k = seasize_case.points(case, {"feasible_N": rigid})
    assert [float(r["N"]) for r in rows] == pytest.approx(list(n), rel=1e-15)
    for r, ni, ki in zip(rows, n, k, strict=True):
        want = numpy_peer(ni, ki)
        assert float(r["torque_rms_N_m"]) == pytest.approx(want["torque_rms_N_m"], rel=1e-12)
        assert (r["feasible"] == "true") == want["feasible"]
