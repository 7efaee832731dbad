"""The time-domain stage of a study (sea_opt.verify): config errors, design selection,
rollout metrics against python-control and eq 23, summary counts, determinism."""

import dataclasses
import json

import control
import numpy as np
import pytest

from sea_opt import sweep, verify
from sea_opt.cli import main
from sea_opt.study import load_config
from sea_opt.study import setup as study_setup

from .test_study_config import BASE, run_bad

VERIFY = "[verify]\nsample_rate_hz = 1000\ndelay_samples = 1\nquantization_N = 2.5\n" \
         "stiction_N = 40\ncoulomb_N = 30\n"
# 500 Hz with one sample of delay: the stiffer springs' sampled loops go unstable; seeded
# sensor noise on, two confirmation runs per design. The study-level tests share it (and so
# their compiled rollouts).
VERIFY_500 = VERIFY.replace("sample_rate_hz = 1000", "sample_rate_hz = 500") \
    + "noise_std_N = 0.5\nreference_runs = 2\n"
# Exact-regime settings: a fast controller, no sensor effects; friction set per test.
FAST = "[verify]\nsample_rate_hz = 20000\nsubsteps = 1\nsine_amplitude_N = 1\n" \
       "step_amplitude_N = 1\nimpedance_amplitude_mm = 1e-4\nstiction_N = 0\n"


def setup_of(tmp_path, text):
    p = tmp_path / "study.toml"
    p.write_text(text)
    return study_setup.setup(load_config(p), p)


@pytest.mark.parametrize("section,needle", [
    ("[verify]\nsample_rate_hz = -5\n", "verify.sample_rate_hz"),
    ("[verify]\nsampel_rate_hz = 1000\n", "verify.sampel_rate_hz"),
    ("[verify]\nscenarios = [\"step\", \"chirp\"]\n", "verify.scenarios"),
    ("[verify]\nstiction_N = 10\ncoulomb_N = 20\n", "verify.coulomb_N"),
    ("[verify]\nquantization_N = \"fine\"\n", "verify.quantization_N"),
    ("[verify]\nmax_candidates = 0\n", "verify.max_candidates"),
    ("[verify]\nstep_horizon_s = 0.001\n", "verify.step_horizon_s"),
    ("[verify]\nimpedance_amplitude_deg = 1\n", "verify.impedance_amplitude_deg"),
    ("[verify]\nobjectives = [\"rollout_speed\"]\n", "verify.objectives"),
    ("[verify]\nscenarios = [\"step\"]\nobjectives = [\"rollout_static_error\"]\n",
     "verify.objectives"),
    ("[verify]\nobjectives = [\"rollout_static_error\", \"rollout_sine_error\", "
     "\"rollout_impedance\"]\n", "verify.objectives"),
    ("[verify]\nobjectives = [\"rollout_static_error\"]\n[refine]\nenabled = true\n",
     "verify.objectives"),
])
def test_bad_verify_keys_name_file_and_key(tmp_path, capsys, section, needle):
    err = run_bad(tmp_path, capsys, BASE + section)
    assert needle in err and "study.toml" in err


def test_bad_override_of_verify_key(tmp_path, capsys):
    err = run_bad(tmp_path, capsys, BASE + VERIFY, "--set", "verify.delay_samples=-1")
    assert "verify.delay_samples" in err


def test_defaults_follow_the_requirements(tmp_path):
    s = setup_of(tmp_path, BASE.replace("operational_bandwidth_hz = 5",
                                        "operational_bandwidth_hz = 5\nstiction_force_N = 7")
                 + "[verify]\n")
    vs = s.verify
    assert vs.sine.amplitude_N == 300 and vs.sine.frequency_hz == 5  # F_req at f_o
    assert vs.step.amplitude_N == 300
    assert float(vs.friction.stiction_N) == 7 and float(vs.friction.coulomb_N) == 7
    assert vs.controller.sample_rate_hz == 1000 and vs.controller.delay_samples == 0
    assert vs.impedance.frequency_hz == 5  # no impedance band given: f_o
    assert setup_of(tmp_path, BASE).verify is None  # no [verify]: no time-domain stage


def test_neighbourhood_matches_brute_force(tmp_path):
    s = setup_of(tmp_path, BASE + VERIFY)
    ds = s.space
    front = np.array([0, 5, ds.size - 1])
    got = verify.neighbourhood(ds, front, 2)
    grid = np.stack(ds.unravel(np.arange(ds.size)), axis=1)
    want = []
    for i, row in enumerate(grid):
        for f in np.stack(ds.unravel(front), axis=1):
            if row[0] == f[0] and abs(row[1] - f[1]) <= 2 and abs(row[2] - f[2]) <= 1 \
                    and abs(row[3] - f[3]) <= 1:
                want.append(i)
                break
    np.testing.assert_array_equal(got, np.array(sorted(want)))


def test_selection_mode_follows_the_count(tmp_path):
    s = setup_of(tmp_path, BASE + VERIFY)
    res = sweep.run_sweep(s, collect_feasible=s.verify.max_candidates)
    assert res.feasible_index is not None and res.feasible_index.size == res.n_feasible
    idx, mode = verify.select(s, s.verify, res.feasible_index, res.front_index)
    assert mode == "all" and idx.size == res.n_feasible
    few = sweep.run_sweep(s, collect_feasible=1)  # more feasible designs than allowed
    assert few.feasible_index is None
    idx, mode = verify.select(s, s.verify, None, few.front_index)
    assert mode == "neighbourhood" and np.all(np.isin(few.front_index, idx))
    _, _, _, _, feas = verify.closed_form(s, idx)
    assert feas.all()  # only closed-form-feasible neighbours are verified


def _linear_truth(cols, j, s_):
    """|G_cl(jω)| and |Z(jω)| (eqs 5-6) of design j from python-control (outside oracle)."""
    m, b, k = cols["m_m"][j], cols["b_m"][j], cols["k_s"][j]
    kp, kd = cols["K_p"][j], cols["K_d"][j]
    den = [m, b + kd * k, (kp + 1) * k]
    gcl = control.tf([kd * k, (kp + 1) * k], den)
    z = control.tf([k * m, k * b, 0], den)
    return gcl, z


def test_rollout_metrics_agree_with_linear_theory_and_eq23(tmp_path):
    s = setup_of(tmp_path, BASE + FAST)
    vs = s.verify
    res = sweep.run_sweep(s)
    idx = res.front_index[:3]
    roll, radius, cols, _ = verify.run_rollouts(s, vs, idx)
    _, met = verify.margins_and_metrics(vs, roll, radius, cols)
    for j in range(idx.size):
        gcl, z = _linear_truth(cols, j, None)
        w_s = 2 * np.pi * vs.sine.frequency_hz
        w_i = 2 * np.pi * vs.impedance.frequency_hz
        # 20 kHz sampling with one period of hold: amplitude error ~ ω T, below 0.5 % here.
        assert met["sine_amplitude"][j] == pytest.approx(
            abs(gcl(1j * w_s)) * vs.sine.amplitude_N, rel=5e-3)
        assert met["impedance"][j] == pytest.approx(abs(z(1j * w_i)), rel=5e-3)
        info = control.step_info(gcl, SettlingTimeThreshold=0.02)
        # The step error is first order in T (6.7e-3 of the step at 20 kHz, docs/rollout.md).
        assert met["step_overshoot"][j] == pytest.approx(info["Overshoot"] / 100, abs=1e-2)
        assert radius[j] < 1
    # Eq 23 with stiction: the slow ramp's largest error is F_s/(K_p+1) plus the small
    # rate-dependent lag b·rate/(m ω_c²), so within 10 % (docs/rollout.md: 1.35 % at 20 N/s).
    import dataclasses

    from sea_opt.rollout import Friction

    vs2 = dataclasses.replace(vs, friction=Friction(coulomb_N=20.0, stiction_N=20.0),
                              stiction=dataclasses.replace(vs.stiction, rate_N_per_s=200.0),
                              scenarios=("stiction",))
    roll, radius, cols, _ = verify.run_rollouts(s, vs2, idx)
    _, met = verify.margins_and_metrics(vs2, roll, radius, cols)
    np.testing.assert_allclose(met["static_error"], 20.0 / (cols["K_p"] + 1.0), rtol=0.1)


def test_study_rejects_for_time_domain_reasons_and_is_deterministic(tmp_path):
    p = tmp_path / "study.toml"
    p.write_text(BASE + VERIFY_500)
    for out in ("a", "b"):
        assert main(["run", str(p), "--out", str(tmp_path / out), "--quiet"]) == 0
    a = (tmp_path / "a" / "pareto.csv").read_bytes()
    assert a == (tmp_path / "b" / "pareto.csv").read_bytes()  # seeded noise: same bytes
    header = a.decode().splitlines()[0].split(",")
    for col in ("rollout_sine_amplitude_N", "rollout_static_error_N", "rollout_verdict",
                "g_rollout_sampled_stability", "closed_form_lfb_amplitude_N"):
        assert col in header
    t = json.loads((tmp_path / "a" / "summary.json").read_text())["time_domain"]
    assert t["mode"] == "all" and t["verified"] == json.loads(
        (tmp_path / "a" / "summary.json").read_text())["feasible"]
    assert t["rejected"] == sum(t["rejected_by_reason"].values()) > 0
    assert t["rejected_by_reason"].get("rollout_sampled_stability", 0) > 0
    assert "500 Hz" in t["why"]["rollout_sampled_stability"]
    # At most verify.screen_above_designs designs: no float32 screen; every design confirmed
    # but those the exact spectral radius rejects (not rolled out at all), and the summary
    # reports no screen error it never measured.
    c = t["confirmation"]
    assert t["verified"] <= t["settings"]["screen_above_designs"]
    assert c["screened"] is False and c["screened_only"] == 0
    assert c["screen_margin_error_max"] is None and c["screen_band_holds"] is None
    assert c["confirmed"] + c["not_rolled_out"] == t["verified"] and c["confirmed"] > 0
    assert c["not_rolled_out"] <= t["failing_any_margin"]["rollout_sampled_stability"]
    assert set(c["confirmed_by_scenario"].values()) == {c["confirmed"]}
    rejected = (tmp_path / "a" / "time_domain_rejected.csv").read_text().splitlines()
    assert len(rejected) == t["closed_form_front_rejected"] + 1
    assert all(",fail: " in r for r in rejected[1:])
    verdicts = [r.rsplit(",", 1)[1] for r in a.decode().splitlines()[1:]]
    assert verdicts and all(v.startswith("pass") for v in verdicts)  # front passes both stages


def test_rollout_objectives_front_matches_brute_force(tmp_path):
    """With a rollout metric among the objectives, the verified front is exactly the set of
    passing designs not dominated over closed-form and rollout objectives together (brute
    force over every pair), and a rollout objective that is a margin's metric is read from the
    same per-design metrics pareto.csv reports."""
    s = setup_of(tmp_path, BASE + VERIFY_500 + "objectives = [\"rollout_static_error\"]\n")
    res = sweep.run_sweep(s, collect_feasible=s.verify.max_candidates)
    vr = verify.verify(s, s.verify, res.feasible_index, res.front_index)
    front, _ = verify.verified_front(s, vr)
    rows = np.flatnonzero(vr.passed)
    _, _, _, f, feas = verify.closed_form(s, vr.index[rows])
    F = np.concatenate([f, verify.objective_values(vr, rows)], axis=1)[feas]
    idx = vr.index[rows][feas]
    np.testing.assert_array_equal(F[:, -1], vr.metrics["static_error"][rows][feas])
    dominated = np.array([np.any(np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1))
                          for i in range(len(F))])
    np.testing.assert_array_equal(np.sort(front), np.sort(idx[~dominated]))
    # The rollout objective widens the closed-form front: a design non-dominated on the
    # closed-form objectives stays so with one more (no two designs here tie on all of them).
    cf_front, _ = verify.verified_front(
        s, verify.VerifyResult(vr.mode, vr.index, vr.metrics, vr.margins, vr.constraint_names,
                               vr.passed, dataclasses.replace(vr.settings, objectives=()),
                               vr.timings))
    assert set(cf_front) <= set(front) and len(front) > len(cf_front)


def test_infinite_rollout_objective_orders_as_worst(tmp_path):
    """A step that never settles has an infinite settling time: the front keeps working (no
    error from the finite-only Pareto filter) and orders it as the worst value there is."""
    s = setup_of(tmp_path, BASE + VERIFY_500 + "objectives = [\"rollout_step_settling_time\"]\n")
    res = sweep.run_sweep(s, collect_feasible=s.verify.max_candidates)
    vr = verify.verify(s, s.verify, res.feasible_index, res.front_index)
    rows = np.flatnonzero(vr.passed)
    metrics = dict(vr.metrics)
    metrics["step_settling_time_s"] = metrics["step_settling_time_s"].copy()
    metrics["step_settling_time_s"][rows] = np.inf  # every passing design: all tie at +inf
    vr_inf = dataclasses.replace(vr, metrics=metrics)
    front, _ = verify.verified_front(s, vr_inf)
    cf_only, _ = verify.verified_front(
        s, dataclasses.replace(vr, settings=dataclasses.replace(vr.settings, objectives=())))
    np.testing.assert_array_equal(np.sort(front), np.sort(cf_only))
