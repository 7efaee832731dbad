"""Identification round trip: logs simulated by an independent generator (scipy DOP853 at
tight tolerances, sharp Coulomb friction, saturation, delay, gain, offsets, noise and
quantization, irregular sampling) are fitted, and the fit must recover the truth."""

import math
import tomllib

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import signal

from sea_opt.identify import FitSettings, fit, fit_percent, plant_toml, prepare, simulate_batch
from sea_opt.logs import StepLog, SyntheticTruth, synthetic_step_log, synthetic_trajectory

# The paper's prototype (Table I): m_m 128 kg, k_s 315 kN/m, B = 0.1 -> b_m = 635 N s/m,
# F_sat 1350 N, V_sat 0.25 m/s; plus 20 N Coulomb friction, 8.3 ms delay, gain 0.95.
TRUTH = SyntheticTruth(m_m=128.0, b_m=635.0, k_s=315000.0, F_sat=1350.0, V_sat=0.25,
                       F_c=20.0, delay_s=0.0083, command_gain=0.95)
TRUE = {"m_m": 128.0, "b_m": 635.0, "F_sat": 1350.0, "V_sat": 0.25, "F_c": 20.0,
        "delay_s": 0.0083, "command_gain": 0.95}
# steps up at 0.1 s and back down at 0.55 s: two below the force limit, three above it
AMPLITUDES = (300.0, 600.0, 1200.0, 1800.0, 2400.0)
TIMES = np.array([0.0, 0.1, 0.55])
DURATION = 1.0
# realistic noise: sigma 10 N (0.7 % of F_sat, like the real logs' 0.06 N m on 2-10 N m)
# and a 4 N quantum, 2 ms mean sampling
NOISE, QUANTUM = 10.0, 4.0


@pytest.fixture(scope="module")
def trajectories():
    return [synthetic_trajectory(TRUTH, TIMES, np.array([0.0, a, 0.0]), DURATION)
            for a in AMPLITUDES]


def make_logs(trajectories, seed):
    rng = np.random.default_rng(seed)
    return [synthetic_step_log(tr, TRUTH, TIMES, np.array([0.0, a, 0.0]), DURATION, rng,
                               noise_std=NOISE, quantum=QUANTUM, offset=rng.normal(0.0, 5.0),
                               file=f"step-{a:g}N.csv")
            for tr, a in zip(trajectories, AMPLITUDES, strict=True)]


def test_simulator_matches_the_linear_closed_form():
    # eq 4 (fixed load, no saturation or friction) with a delay and a gain, against scipy's
    # exact step response of the same transfer function on an irregular sample grid
    m, b, k, g, d = 2.0, 40.0, 2.0e4, 0.9, 0.0037
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.0005, 0.0015, 400))])
    t0 = t[60]
    cmd = np.where(t >= t0, 50.0, 0.0)
    log = StepLog("x.csv", t, cmd, np.zeros_like(t) + t)
    batch, grid = prepare([log], k, 0.0004, 1e-3)
    theta = jnp.array([m, b, 0.0, d, g, 1e300, 1e300])
    y = np.asarray(simulate_batch(theta, batch, grid)[0])[0, : t.shape[0]]
    # closed-form underdamped step response of k/(m s^2 + b s + k)
    wn = np.sqrt(k / m)
    zeta = b / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - zeta**2)
    tau = np.maximum(t - (t0 + d), 0.0)
    y_ref = 1 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau)
                                             + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * tau))
    expected = g * 50.0 * y_ref
    # and scipy agrees with the closed form on a uniform grid (the oracle checks itself)
    tu = np.linspace(0, 0.2, 201)
    _, y_sc = signal.step(signal.lti([k], [m, b, k]), T=tu)
    tau_u = tu
    y_cf = 1 - np.exp(-zeta * wn * tau_u) * (np.cos(wd * tau_u)
                                              + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * tau_u))
    assert np.max(np.abs(y_sc - y_cf)) < 1e-8
    # the linear part is discretized exactly (zero-order hold), the command change inside a
    # step by a 4th-order series (|A h| ~ 0.04 -> ~1e-8 relative) and the output by cubic
    # Hermite interpolation (error ~ (omega h)^4/384 ~ 1e-8): 1e-6 of the step is generous
    assert np.max(np.abs(y - expected)) < 1e-6 * 50.0


def test_round_trip_recovers_the_plant(trajectories):
    logs = make_logs(trajectories, seed=7)
    result = fit(logs, (), FitSettings(k_s=TRUTH.k_s))
    p = result.parameters
    assert all(p[n].identifiable for n in TRUE)
    rel = {n: abs(p[n].value - TRUE[n]) / TRUE[n] for n in TRUE}
    # the targets
    assert rel["m_m"] < 0.02
    assert rel["b_m"] < 0.10
    assert rel["F_sat"] < 0.02
    assert rel["V_sat"] < 0.10
    # the fit explains the data to the noise: residual rms within 10% of the generator's
    # noise (10 N Gaussian plus 4 N quantization, sqrt(100 + 16/12) = 10.07 N)
    assert abs(result.residuals["rms"] - np.sqrt(NOISE**2 + QUANTUM**2 / 12)) < 1.0
    # fit % in simulation mode is the GUIDE's formula
    g = result.logs[2]
    assert g.fit_percent == pytest.approx(fit_percent(g.measured, g.simulated), abs=1e-12)
    assert g.fit_percent > 95.0
    design = tomllib.loads(plant_toml(result))  # the design file (docs/design-file.md)
    assert "F_sat_N" in design["plant"] and "V_sat_m_per_s" in design["plant"]
    assert design["design"]["units"] == "linear" and "bounds" not in design


def test_confidence_intervals_cover_the_truth(trajectories):
    # 20 seeded repetitions of the same experiment (new noise and sampling each time).
    # Threshold 18/20 (90 %): with a correct 95 % interval, P(X >= 18 | n=20, p=0.95) = 0.92
    # (binomial), so a correct implementation passes for most seed sets (these seeds are
    # fixed, so the outcome is reproducible); an interval that really covers only 80 %
    # passes with probability 0.21 and one covering 70 % with 0.035.
    covered = dict.fromkeys(("m_m", "b_m", "F_sat", "V_sat"), 0)
    worst = dict.fromkeys(covered, 0.0)
    reps = 20
    for seed in range(reps):
        result = fit(make_logs(trajectories, seed=1000 + seed), (), FitSettings(k_s=TRUTH.k_s))
        for name in covered:
            p = result.parameters[name]
            assert p.identifiable, name
            lo, hi = p.ci95
            covered[name] += lo <= TRUE[name] <= hi
            worst[name] = max(worst[name], abs(p.value - TRUE[name]) / TRUE[name])
    for name, count in covered.items():
        assert count >= 18, (name, count)
    # and the accuracy targets hold in every repetition, not only on average
    assert worst["m_m"] < 0.02 and worst["F_sat"] < 0.02
    assert worst["b_m"] < 0.10 and worst["V_sat"] < 0.10


def test_unsaturated_logs_leave_F_sat_and_V_sat_unidentified(trajectories):
    logs = make_logs(trajectories, seed=11)[:2]  # 300 N and 600 N: never force-limited
    result = fit(logs, (), FitSettings(k_s=TRUTH.k_s))
    f_sat, v_sat = result.parameters["F_sat"], result.parameters["V_sat"]
    assert not f_sat.identifiable and not v_sat.identifiable
    assert f_sat.value is None and v_sat.value is None
    # the bound is what the data show: the motor delivered gain*600 N = 570 N unsaturated
    assert f_sat.lower_bound == pytest.approx(0.95 * 600.0, rel=0.02)
    assert f_sat.lower_bound < TRUTH.F_sat and v_sat.lower_bound < TRUTH.V_sat
    assert "exceeds the motor's peak force" in f_sat.note
    # the bound is only claimed after a refit with a force limit was rejected
    assert result.diagnostics["saturation_probe"].startswith("no saturation")
    d = result.to_dict()["parameters"]["F_sat"]
    assert d["identifiable"] is False and "value" not in d and "lower_bound" in d
    text = plant_toml(result)
    design = tomllib.loads(text)
    # absent from [plant], its bound in [bounds], and said so in a comment
    assert "F_sat_N" not in design["plant"] and "F_sat_N_min" in design["bounds"]
    assert "# F_sat not identifiable" in text
    # m_m still comes out of the unsaturated steps (the 2% target)
    assert abs(result.parameters["m_m"].value - TRUTH.m_m) / TRUTH.m_m < 0.02


def test_a_limit_above_every_command_is_a_bound_not_an_estimate():
    # steps of 600-1200 N against F_sat = 1350 N: every command stays below the limit, but
    # eq 12's line (V_sat 0.25 m/s) caps the force while the motor moves, so the fit sees a
    # limit. Its two ends (the force at rest, the speed at no force) lie beyond every force
    # and speed logged: issue 17 asks for F_sat only with force levels on both sides of it,
    # so both are bounds that must hold the truth, and the fitted line is kept and reported
    amplitudes = (600.0, 900.0, 1200.0)
    rng = np.random.default_rng(3)
    logs = [synthetic_step_log(synthetic_trajectory(TRUTH, TIMES, np.array([0.0, a, 0.0]),
                                                    DURATION),
                               TRUTH, TIMES, np.array([0.0, a, 0.0]), DURATION, rng,
                               noise_std=NOISE, quantum=QUANTUM, offset=rng.normal(0.0, 5.0),
                               file=f"step-{a:g}N.csv")
            for a in amplitudes]
    result = fit(logs, (), FitSettings(k_s=TRUTH.k_s, per_log_fits=False))
    p = result.parameters
    assert not p["F_sat"].identifiable and not p["V_sat"].identifiable
    # the bound is the largest commanded force the model delivers, gain 0.95 x 1200 N
    assert p["F_sat"].lower_bound == pytest.approx(0.95 * 1200.0, rel=0.01)
    assert p["F_sat"].lower_bound <= TRUTH.F_sat and p["V_sat"].lower_bound <= TRUTH.V_sat
    line = result.diagnostics["force_limit_extrapolated"]
    # the line itself is well determined here (the generator's model is eq 12): 1 % / 2 %
    assert line["F_sat_at_rest"] == pytest.approx(TRUTH.F_sat, rel=0.01)
    assert line["V_sat_at_no_force"] == pytest.approx(TRUTH.V_sat, rel=0.02)
    assert any(w.startswith("F_sat, V_sat: ") for w in result.consistency["warnings"])
    assert "extrapolation" in p["F_sat"].note


def test_derivatives_that_overflow_end_the_fit_where_they_were_finite(trajectories,
                                                                      monkeypatch):
    # a probe from another start reached a point whose simulation is finite but whose
    # forward-mode JᵀJ is not (np.linalg.eigh then raised inside the fit); the LM must end
    # at the last point with finite derivatives, not converged, and the fit must go on
    from sea_opt.identify import lm

    real = lm.Evaluator.normal_equations
    calls = []

    def overflow_on_the_third(self, layout, q):
        jtj, jtr, ssr = real(self, layout, q)
        calls.append(1)
        return (jtj * np.nan, jtr, ssr) if len(calls) == 3 else (jtj, jtr, ssr)

    from sea_opt.identify import fitting

    runs = []

    def recorded(*args, **kwargs):
        runs.append(fitting_lm(*args, **kwargs))
        return runs[-1]

    fitting_lm = fitting.levenberg_marquardt
    monkeypatch.setattr(lm.Evaluator, "normal_equations", overflow_on_the_third)
    monkeypatch.setattr(fitting, "levenberg_marquardt", recorded)
    result = fit(make_logs(trajectories, seed=5)[:2], (),
                 FitSettings(k_s=TRUTH.k_s, per_log_fits=False))
    joint = runs[0]  # calls 1-2 finite (start, iteration 1), call 3 (iteration 2) overflows
    assert joint.iterations == 2 and not joint.converged
    assert np.all(np.isfinite(joint.jtj))
    assert all(math.isfinite(p.value) and math.isfinite(p.stderr)
               for p in result.parameters.values() if p.identifiable)


def test_an_overflow_in_one_log_stops_only_its_own_fit(trajectories, monkeypatch):
    # the per-log fits are independent groups: a log whose derivatives overflow stops
    # there (not converged), the other logs' fits run on as if it were not there
    from sea_opt.identify import lm

    logs = make_logs(trajectories, seed=5)[:3]

    def per_log_run(overflow_log: int | None):
        real = lm.Evaluator.normal_equations
        calls = []

        def sometimes_overflow(self, layout, q):
            jtj, jtr, ssr = real(self, layout, q)
            if layout.group.max() > 0:  # the per-log fits' layout
                calls.append(1)
                if overflow_log is not None and len(calls) == 3:
                    k = layout.index[overflow_log][layout.index[overflow_log] >= 0]
                    jtj = jtj.copy()
                    jtj[np.ix_(k, k)] = np.nan
            return jtj, jtr, ssr

        monkeypatch.setattr(lm.Evaluator, "normal_equations", sometimes_overflow)
        out = fit(logs, (), FitSettings(k_s=TRUTH.k_s)).consistency["per_log_fits"]
        monkeypatch.setattr(lm.Evaluator, "normal_equations", real)
        return out

    clean, hit = per_log_run(None), per_log_run(0)
    assert hit[1:] == clean[1:]  # the other logs: the same estimates, bit for bit
    assert hit[0] != clean[0]  # the first log stopped early


def test_fit_is_deterministic(trajectories):
    logs = make_logs(trajectories, seed=5)[:2]
    a = fit(logs, (), FitSettings(k_s=TRUTH.k_s)).to_dict()
    b = fit(logs, (), FitSettings(k_s=TRUTH.k_s)).to_dict()
    assert a == b


def test_fit_runs_numpy_on_one_blas_thread_and_restores_it(trajectories):
    # OpenBLAS's idle workers spin after every small numpy call, on the cores XLA's Jacobian
    # passes need (the joint fit of ten real logs: 4.3-4.6 s -> 3.2-3.4 s on 2 cores);
    # fit holds BLAS to one thread while it runs and gives the caller's setting back
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads():  # library file -> its thread count
        return {i["filepath"]: i["num_threads"] for i in threadpool_info()
                if i["user_api"] == "blas"}

    if not blas_threads():
        pytest.skip("numpy's BLAS is not one threadpoolctl can see")
    seen = []
    logs = make_logs(trajectories, seed=5)[:2]
    with threadpool_limits(limits=2, user_api="blas"):  # the caller's setting: 2 threads
        before = blas_threads()
        fit(logs, (), FitSettings(k_s=TRUTH.k_s, per_log_fits=False),
            progress=lambda _msg: seen.append(blas_threads()))
        after = blas_threads()
    assert max(before.values()) == 2  # (a library built single-threaded stays at 1)
    assert seen and all(s[lib] == 1 for s in seen for lib in before)
    assert after == before


def test_probe_finds_saturation_the_convex_stage_missed(trajectories, monkeypatch):
    # blind the convex stage to saturation: the output-error probe must still find the limit
    # (a bound "F_sat >= largest delivered force" would otherwise be claimed falsely)
    import dataclasses
    import math

    from sea_opt.identify import fitting

    original = fitting.convex_start

    def blind(*args, **kwargs):
        s = original(*args, **kwargs)
        theta = s.theta.copy()
        theta[5] = theta[6] = math.inf
        return dataclasses.replace(s, theta=theta, saturating=False, saturated_samples=0)

    monkeypatch.setattr(fitting, "convex_start", blind)
    logs = make_logs(trajectories, seed=7)  # three of the five steps saturate
    result = fit(logs, (), FitSettings(k_s=TRUTH.k_s))
    assert result.diagnostics["saturation_probe"].startswith("saturation found")
    p = result.parameters
    assert abs(p["F_sat"].value / TRUTH.F_sat - 1) < 0.02
    assert abs(p["V_sat"].value / TRUTH.V_sat - 1) < 0.10


def test_two_parts_give_the_numbers_of_one_batch(trajectories):
    """The logs run in parts on two threads; each log's simulation and normal equations are
    its own, so the split (3 + 2, the last part padded at weight 0) must give exactly the
    numbers of one batch of 5 (no tolerance: the same operations on the same values)."""
    from sea_opt.identify.fitting import build_layout
    from sea_opt.identify.lm import Evaluator

    logs = make_logs(trajectories, seed=3)
    batch, grid = prepare(logs, TRUTH.k_s, 0.001, 0.01)
    theta = np.array([130.0, 600.0, 18.0, 0.008, 0.96, 1300.0, 0.26, 0.0, 2.0])
    values = np.tile(theta, (len(logs), 1))
    values[:, 3] += 0.001 * np.arange(len(logs))  # a different delay per log
    whole, parts = Evaluator(batch, grid), Evaluator(batch, grid, rows=3, sim_rows=3)
    assert len(parts.parts) == len(parts.sim_parts) == 2
    for a, b in zip(whole.simulate_all(values), parts.simulate_all(values), strict=True):
        np.testing.assert_array_equal(a, b)
    modes = ["shared"] * 3 + ["per-log"] + ["shared"] * 3 + ["held", "per-log"]
    layout = build_layout(values, modes, np.ones(9), np.full(values.shape, -np.inf),
                          np.full(values.shape, np.inf))
    q = 0.01 * np.arange(layout.n_q)
    for a, b in zip(whole.normal_equations(layout, q), parts.normal_equations(layout, q),
                    strict=True):
        np.testing.assert_array_equal(a, b)


def test_fit_is_the_same_with_and_without_the_two_thread_split(trajectories, monkeypatch):
    """Whether the logs run in two parts depends on the machine's load at the start; the
    report must not (exact equality: each log is computed on its own either way)."""
    from sea_opt.identify import lm

    logs = make_logs(trajectories, seed=7)
    for fitted in (logs[:3], logs[:2]):  # 2 + 2 (padded) parts; two logs are never split
        reports = []
        for free in (0.0, 2.0):
            monkeypatch.setattr(lm, "free_cores", lambda free=free: free)
            r = fit(fitted, logs[3:], FitSettings(k_s=TRUTH.k_s)).to_dict()
            r.pop("elapsed_s", None)
            reports.append(r)
        assert reports[0] == reports[1]
