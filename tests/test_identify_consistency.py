"""Identification on synthetic logs of known truth with the faults real rigs have: per-log
delays, a sampling gap at the step, a large sensor offset, a spring reading that disagrees
with a reference transducer, a single step that never saturates. Logs come from the
independent scipy generator (sea_opt.logs.synthetic_trajectory, DOP853 at rtol 1e-10)."""

import dataclasses
import math

import numpy as np
import pytest

from sea_opt.identify import FitSettings, fit, random_effects, ringing_frequency_hz
from sea_opt.identify.consistency import sampling_gaps
from sea_opt.logs import StepLog, SyntheticTruth, synthetic_step_log, synthetic_trajectory

# a small plant: omega_n = 100 rad/s (15.9 Hz), zeta = 0.1, far from saturation (F_sat 500 N)
TRUTH = SyntheticTruth(m_m=2.0, b_m=40.0, k_s=2.0e4, F_sat=500.0, V_sat=1.0, F_c=1.0,
                       delay_s=0.004, command_gain=1.0)
# one step up and held, like the real rig's logs (a per-log delay is one number per log: a
# gap that makes one logged change late cannot be told from a later delay of that log)
TIMES = np.array([0.0, 0.05])
DURATION = 0.4
AMPLITUDES = (60.0, 90.0, 120.0)


def make_log(amplitude, seed, truth=TRUTH, offset=0.0, file=None):
    levels = np.array([0.0, amplitude])
    traj = synthetic_trajectory(truth, TIMES, levels, DURATION)
    log = synthetic_step_log(traj, truth, TIMES, levels, DURATION, np.random.default_rng(seed),
                             noise_std=0.5, quantum=0.1, offset=offset,
                             file=file or f"step-{amplitude:g}N.csv")
    return log, traj


def test_per_log_delays_are_fitted_per_log():
    # delays of 4, 16 and 24 ms: they differ by 12-20 ms, like the real rig's host timestamps
    delays = (0.004, 0.016, 0.024)
    logs = [make_log(a, i, dataclasses.replace(TRUTH, delay_s=d))[0]
            for i, (a, d) in enumerate(zip(AMPLITUDES, delays, strict=True))]
    result = fit(logs, (), FitSettings(k_s=TRUTH.k_s))
    fitted = [g.delay_s for g in result.logs]
    # per-log delays within 0.5 ms (a quarter of the 2 ms mean sample spacing: the onset is
    # resolved well below the spacing by the simulated transient)
    assert np.max(np.abs(np.array(fitted) - delays)) < 5e-4, fitted
    m = result.parameters["m_m"]
    # m_m within 2% (the target) and its interval covers the truth
    assert abs(m.value / TRUTH.m_m - 1) < 0.02
    assert m.ci95[0] <= TRUTH.m_m <= m.ci95[1]
    # the logs are of one plant: no parameter flagged, the ringing matches sqrt(k_s/m_m)
    block = result.to_dict()["consistency"]
    assert block["parameters"]["m_m"]["agree"] is True
    assert block["ringing"]["verdict"] == "agree"
    # the reported delay spans the per-log ones: its between-log interval contains each
    lo, hi = result.parameters["delay_s"].ci95
    assert lo <= min(delays) and max(delays) <= hi
    assert not block["parameters"]["delay_s"]["agree"]  # 4 vs 24 ms is flagged, not hidden


def gapped(log, gap_before, gap_after):
    """The log with the samples from the step - gap_before to the step + gap_after removed;
    the logged step then appears at the first sample after the gap (late by ~gap_after)."""
    t_step = TIMES[1]
    keep = (log.t <= t_step - gap_before) | (log.t >= t_step + gap_after)
    t, y = log.t[keep], log.F_l[keep]
    cmd = np.where(t >= t_step + gap_after - 1e-12, log.F_m_cmd.max(), 0.0)
    return StepLog(log.file, t, cmd, y)


def test_a_sampling_gap_at_the_step_is_reported_and_absorbed():
    logs = [make_log(a, 10 + i)[0] for i, a in enumerate(AMPLITUDES)]
    logs[1] = gapped(logs[1], 0.005, 0.010)
    gaps = sampling_gaps(logs[1], 0.005, 0.03)
    # a 15 ms gap (plus up to one sample spacing of the irregular grid on either side)
    assert gaps["at_step"] and 0.015 <= gaps["at_step"][0]["length_s"] < 0.019
    assert gaps["step_time_uncertainty_s"] == pytest.approx(gaps["at_step"][0]["length_s"])
    result = fit(logs, (), FitSettings(k_s=TRUTH.k_s))
    g = result.logs[1]
    assert "sampling gap at the step" in g.flags
    assert any("sampling gap at the step" in w for w in result.consistency["warnings"])
    # the step was logged late (at the first sample after the gap): the per-log delay goes
    # below zero by as much, within 0.5 ms
    log1 = logs[1]
    late = log1.t[np.flatnonzero(log1.F_m_cmd)[0]] - TIMES[1]
    assert abs(g.delay_s - (TRUTH.delay_s - late)) < 5e-4, (g.delay_s, late)
    assert abs(result.parameters["m_m"].value / TRUTH.m_m - 1) < 0.02


def test_a_single_unsaturated_step_claims_no_force_limit():
    # the case: F_sat = 300 N, one 45 N step that never saturates; a step clipped at
    # F_sat is indistinguishable from one scaled by a gain, so F_sat must not be claimed
    truth = dataclasses.replace(TRUTH, F_sat=300.0)
    log, _ = make_log(45.0, 3, truth)
    result = fit([log], (), FitSettings(k_s=TRUTH.k_s))
    p = result.parameters
    assert not p["F_sat"].identifiable and not p["V_sat"].identifiable
    assert p["F_sat"].lower_bound == pytest.approx(45.0, rel=0.03)  # what the motor delivered
    assert p["F_sat"].lower_bound < 300.0
    assert p["command_gain"].identifiable
    assert abs(p["command_gain"].value - 1.0) < 0.02


def test_a_large_offset_is_reported_and_can_be_excluded():
    logs = [make_log(a, 20 + i)[0] for i, a in enumerate(AMPLITUDES)]
    logs[2] = make_log(AMPLITUDES[2], 22, offset=80.0, file="offset.csv")[0]  # 67 % of 120 N
    result = fit(logs, (), FitSettings(k_s=TRUTH.k_s))
    g = result.logs[2]
    assert g.offset == pytest.approx(80.0, abs=1.0)
    assert "large offset" in g.flags and g.offset_check["relative"] > 0.5
    assert not any("large offset" in o.flags for o in result.logs[:2])
    excluded = fit(logs, (), FitSettings(k_s=TRUTH.k_s, exclude_inconsistent=True))
    assert [o.role for o in excluded.logs] == ["fit", "fit", "excluded"]
    assert excluded.consistency["excluded"][0]["file"] == "offset.csv"


def test_output_that_disagrees_with_the_reference_is_flagged_and_excluded():
    logs = []
    for i, a in enumerate(AMPLITUDES):
        log, traj = make_log(a, 30 + i)
        true_force = TRUTH.k_s * traj(log.t)[0]
        reading = log.F_l * (1.6 if i == 2 else 1.0)  # a spring reading 1.6x the truth
        logs.append(StepLog(log.file, log.t, log.F_m_cmd, reading, reference=true_force))
    result = fit(logs, (), FitSettings(k_s=TRUTH.k_s))
    refs = [g.reference for g in result.logs]
    assert refs[0]["agrees"] and refs[1]["agrees"]
    # the step ratio is the sensor's gain error, to the noise (0.5 N on a 120 N step)
    assert not refs[2]["agrees"] and refs[2]["step_ratio"] == pytest.approx(1.6, abs=0.02)
    assert "disagrees with the reference" in result.logs[2].flags
    kept = fit(logs, (), FitSettings(k_s=TRUTH.k_s, exclude_inconsistent=True))
    assert [g.role for g in kept.logs] == ["fit", "fit", "excluded"]
    assert abs(kept.parameters["command_gain"].value - 1.0) < 0.02


def test_ringing_frequency_from_the_log_alone():
    log, _ = make_log(120.0, 40)
    wn = math.sqrt(TRUTH.k_s / TRUTH.m_m)
    zeta = TRUTH.b_m / (2 * math.sqrt(TRUTH.k_s * TRUTH.m_m))
    f_d = wn * math.sqrt(1 - zeta**2) / (2 * math.pi)
    # damped-sinusoid fit over 0.25 s (4 periods) of noisy, irregular samples: within 3 %
    assert ringing_frequency_hz(log) == pytest.approx(f_d, rel=0.03)


def test_random_effects_by_hand():
    # two estimates 0 and 4 with stderr 1: Q = 8, tau^2 = (Q - 1) / (sum w - sum w^2/sum w)
    # = 7, weights 1/8 each, mean 2, se = sqrt(8/2) = 2 (Knapp-Hartung gives the same 2),
    # t(0.975, 1 dof) = 12.706
    re = random_effects(np.array([0.0, 4.0]), np.array([1.0, 1.0]))
    assert re["Q"] == pytest.approx(8.0)
    assert re["between_log_std"] == pytest.approx(math.sqrt(7.0))
    assert re["mean"] == pytest.approx(2.0) and re["stderr"] == pytest.approx(2.0)
    assert re["ci95"][1] == pytest.approx(2.0 + 12.7062 * 2.0, rel=1e-4)
    assert re["agree"] is False  # chi2(1) p for Q = 8 is 0.0047 < 0.01
    same = random_effects(np.array([1.0, 1.0, 1.0]), np.array([0.1, 0.2, 0.1]))
    assert same["between_log_std"] == 0.0 and same["agree"] is True
