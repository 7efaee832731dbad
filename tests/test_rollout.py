"""Rollouts against outside truth: closed forms (eqs 5, 6, 16, 23), python-control's ZOH
discretization, scipy's solve_ivp and scipy.stats."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.stats

from sea_opt import model
from sea_opt import rollout as ro
from sea_opt import rollout_noise as rn
from sea_opt import scenarios as sc
from sea_opt.errors import UserError
from sea_opt.hardware import Plant

# Table I's actuator: m_m 128 kg, k_s 315 kN/m (ω_n = 7.9 Hz), B = 0.1, F_sat 1350 N,
# V_sat 0.25 m/s.
M, K, F_SAT, V_SAT = 128.0, 315e3, 1350.0, 0.25
B_M = 0.1 * K / math.sqrt(K / M)
PLANT = Plant(M, B_M, K, F_SAT, V_SAT)
LINEAR = ro.Limits(saturation=False)


def batch(n: int, plant: Plant = PLANT) -> Plant:
    return Plant(*(np.full(n, float(getattr(plant, f))) for f in ("m_m", "b_m", "k_s", "F_sat",
                                                                   "V_sat")))


def gains_at(omega_c_hz, zeta_c, n=1):
    g = model.gains_for(batch(n), np.full(n, 2 * np.pi * omega_c_hz), zeta_c)
    return model.Gains(np.asarray(g.K_p), np.asarray(g.K_d))


def scalar(g: model.Gains, i=0) -> model.Gains:
    return model.Gains(float(g.K_p[i]), float(g.K_d[i]))


def test_step_matches_analytic_second_order():
    g = gains_at(35.0, 0.5)
    errs = []
    for fs in (20e3, 40e3):
        m, tr = ro.rollout(batch(1), g, sc.Step(100.0, horizon_s=0.2), ro.Controller(fs, 2),
                           limits=LINEAR, keep_trajectory=True)
        t = np.asarray(tr.t[0])
        # Eq 5 as (a1 s + w²)/(s² + 2ζw s + w²): y = 1 − e^{−σt}(cos ω_d t + (σ − a1)/ω_d sin ω_d t)
        w = math.sqrt(K * (g.K_p[0] + 1) / M)
        sigma = (B_M + K * g.K_d[0]) / (2 * M)
        wd = math.sqrt(w * w - sigma * sigma)
        a1 = g.K_d[0] * K / M
        y = 1 - np.exp(-sigma * t) * (np.cos(wd * t) + (sigma - a1) / wd * np.sin(wd * t))
        errs.append(np.max(np.abs(np.asarray(tr.F_l[0]) / 100.0 - y)))
        # Sampling delays the response by about one period T (hold + backward difference), so
        # the error is bounded by T·max|y'| with y' ≤ a1 + w (its initial slope and the
        # oscillation's); at 20 kHz that is 1.3e-2.
        assert errs[-1] < (a1 + w) / fs
        # Overshoot of the analytic solution (dense oracle) within the same sampling error.
        assert float(m.overshoot[0]) == pytest.approx(y.max() - 1, abs=(a1 + w) / fs)
    # First-order convergence in T: halving T halves the error (within 15 %).
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.15)


def test_sine_amplitude_matches_closed_loop_over_two_decades():
    g = gains_at(35.0, 0.7)
    ctl = ro.Controller(100e3, 1)
    for f_hz in (3.5, 11.0, 35.0, 110.0, 350.0):
        m, _ = ro.rollout(batch(1), g, sc.Sine(10.0, f_hz, horizon_s=0.45, settle_s=0.1), ctl,
                          limits=LINEAR)
        ref = model.closed_loop(2j * np.pi * f_hz, PLANT, scalar(g))
        # 1 % (the bound); the sampled loop's own error is first order in T,
        # 0.36 % at 100 Hz and 100 kHz (measured), so 1 % holds with margin.
        assert float(m.amplitude_N[0]) / 10.0 == pytest.approx(abs(complex(ref)), rel=0.01)
        assert float(m.phase_rad[0]) == pytest.approx(np.angle(complex(ref)),
                                                      abs=2 * np.pi * f_hz * 2e-5 + 1e-3)


def test_impedance_amplitude_matches_eq6():
    g = gains_at(35.0, 0.7)
    ctl = ro.Controller(100e3, 1)
    for f_hz in (1.0, 3.5, 10.0, 35.0, 100.0):
        x = 1e-4
        scen = sc.LoadMotion(x, f_hz, horizon_s=1.1, settle_s=0.1)
        m, _ = ro.rollout(batch(1), g, scen, ctl, limits=LINEAR)
        ref = abs(complex(model.impedance(2j * np.pi * f_hz, PLANT, scalar(g))))
        # 1 %, as for the closed loop: same sampling error.
        assert float(m.amplitude_N[0]) / x == pytest.approx(ref, rel=0.01)


def test_linear_rollout_equals_python_control_zoh_loop():
    """No nonlinearity: the rollout IS the ZOH-sampled loop, at any sub-step count."""
    g = gains_at(20.0, 0.7)
    fs, d, fc = 1000.0, 1, 150.0
    ctl = ro.Controller(fs, 3, derivative_cutoff_hz=fc, delay_samples=d)
    n = 200
    _, tr = ro.rollout(batch(1), g, sc.Step(50.0, horizon_s=n / fs), ctl, limits=LINEAR,
                       keep_trajectory=True)
    T = 1 / fs
    plant_d = control.c2d(control.tf([1.0], [M / K, B_M / K, 1.0]), T, method="zoh")
    tau = 1 / (2 * np.pi * fc)
    kp, kd = float(g.K_p[0]), float(g.K_d[0])
    # D = K_d (1 − z⁻¹)/(τ + T − τ z⁻¹) on the error; u = F_d + K_p e + D; motor sees z^-d u.
    ctrl_d = control.tf([kp * (tau + T) + kd, -kp * tau - kd], [tau + T, -tau], T)
    delay = control.tf([1.0], [1.0, 0.0], T)
    loop = control.feedback(plant_d * delay * ctrl_d, 1)
    ff = control.feedback(plant_d * delay, ctrl_d)  # F_d feed-forward path through the delay
    t = np.arange(n) * T
    y = (control.forced_response(loop + ff, t, np.full(n, 50.0)).outputs)
    # Exact up to float64 rounding and the 4×4 matrix exponential (1e-9 relative).
    np.testing.assert_allclose(np.asarray(tr.F_l[0]), y, rtol=0, atol=1e-9 * 50)


def test_substeps_converge_first_order_to_solve_ivp_under_saturation():
    """Open loop (K_p = K_d = 0, so the command is F_d), saturated by eq 12: sub-stepped
    rollout vs a tight solve_ivp of the same model; the error falls ~1/substeps."""
    g = model.Gains(np.zeros(1), np.zeros(1))
    fs, horizon = 200.0, 0.15
    cmd = 3000.0
    def rhs(_t, s):
        x, v = s
        lim = F_SAT * max(1 - abs(v) / V_SAT, 0.0)
        return [v, (np.clip(cmd, -lim, lim) - B_M * v - K * x) / M]
    t_eval = np.arange(int(horizon * fs)) / fs
    ref = scipy.integrate.solve_ivp(rhs, (0, horizon), [0.0, 0.0], t_eval=t_eval, rtol=1e-11,
                                    atol=1e-13, max_step=1e-4).y[0] * K
    errs = []
    for n_sub in (8, 16, 32):
        _, tr = ro.rollout(batch(1), g, sc.Step(cmd, horizon_s=horizon),
                           ro.Controller(fs, n_sub), keep_trajectory=True)
        errs.append(np.max(np.abs(np.asarray(tr.F_l[0]) - ref)))
    # First order: each doubling of the sub-steps roughly halves the error (1.6-2.4 allows for
    # the kink of the limit at changing speed); the finest is within 1 % of F_sat.
    assert 1.6 < errs[0] / errs[1] < 2.4
    assert 1.6 < errs[1] / errs[2] < 2.4
    assert errs[2] < 0.01 * F_SAT


def test_stiction_error_follows_eq23_for_omega_1_to_6():
    omega = np.arange(1.0, 7.0)
    wn = math.sqrt(K / M)
    p = batch(len(omega))
    g = model.gains_for(p, omega * wn, 0.3)
    f_s = 100.0
    m, _ = ro.rollout(p, model.Gains(np.asarray(g.K_p), np.asarray(g.K_d)),
                      sc.Ramp(20.0, horizon_s=8.0), ro.Controller(2000.0, 5),
                      friction=ro.Friction(50.0, f_s), limits=LINEAR)
    # 10 % (the bound). The slow ramp (20 N/s) adds K_d·rate ≤ 1.4 N to the breakaway
    # condition, the only departure from eq 23 (measured: under 1.5 %).
    np.testing.assert_allclose(np.asarray(m.max_error_N), f_s / omega**2, rtol=0.10)


def test_saturation_holdable_amplitude_follows_eq16():
    g = gains_at(35.0, 0.7)
    wn = math.sqrt(K / M)
    b_emf = float(model.groups(PLANT, scalar(g)).B_emf)
    ctl = ro.Controller(20e3, 2)
    for w_ratio in (0.3, 0.6, 1.0, 1.5, 2.0, 3.0):
        f_hz = w_ratio * wn / (2 * np.pi)
        predicted = F_SAT * float(model.lfb_ratio(w_ratio, b_emf))
        # Command half the predicted limit: the run stays linear, so the ratio scales with it.
        g_cl = abs(complex(model.closed_loop(2j * np.pi * f_hz, PLANT, scalar(g))))
        scen = sc.Sine(0.5 * predicted / g_cl, f_hz, horizon_s=1.5, settle_s=0.5)
        m, _ = ro.rollout(batch(1), g, scen, ctl)
        assert float(m.saturation_ratio_max[0]) < 1.0
        held = float(m.amplitude_N[0]) / float(m.saturation_ratio_max[0])
        # 10 % (the bound); measured within 0.1 %: for a sinusoidal F_l the pointwise
        # limit |F_m| + F_sat|v|/V_sat ≤ F_sat of eq 12 gives exactly eq 16's amplitude.
        assert held == pytest.approx(predicted, rel=0.10)
    # The amplitude really is the limit: above it the rollout saturates and falls short.
    f_hz = 1.5 * wn / (2 * np.pi)
    g_cl = abs(complex(model.closed_loop(2j * np.pi * f_hz, PLANT, scalar(g))))
    a_hold = F_SAT * float(model.lfb_ratio(1.5, b_emf)) / g_cl
    for factor, saturates in ((0.9, False), (1.5, True)):
        scen = sc.Sine(factor * a_hold, f_hz, horizon_s=1.0, settle_s=0.5)
        m, _ = ro.rollout(batch(1), g, scen, ctl)
        # In the steady-state window: the limit engages only above the held amplitude (the
        # start-up transient may touch it either way, so whole-horizon time is not used).
        assert (float(m.saturation_ratio_max[0]) > 1.0) == saturates
        linear = factor * a_hold * g_cl
        shortfall = 1 - float(m.amplitude_N[0]) / linear
        if saturates:
            assert shortfall > 0.02
        else:
            assert abs(shortfall) < 0.01


def test_spectral_radius_matches_python_control_poles():
    g = gains_at(35.0, 0.7, n=1)
    for fs, d, fc in ((2000.0, 0, math.inf), (500.0, 2, 100.0), (300.0, 1, math.inf)):
        ctl = ro.Controller(fs, 1, derivative_cutoff_hz=fc, delay_samples=d)
        radius = float(ro.sampled_spectral_radius(batch(1), g, ctl)[0])
        T = 1 / fs
        plant_d = control.c2d(control.tf([1.0], [M / K, B_M / K, 1.0]), T, method="zoh")
        tau = 0.0 if fc == math.inf else 1 / (2 * np.pi * fc)
        kp, kd = float(g.K_p[0]), float(g.K_d[0])
        ctrl_d = control.tf([kp * (tau + T) + kd, -kp * tau - kd], [tau + T, -tau], T)
        delay = control.tf([1.0], [1.0] + [0.0] * d, T) if d else 1
        poles = control.poles(control.feedback(plant_d * delay * ctrl_d, 1))
        # Same poles up to eigen-solver rounding (1e-8).
        assert radius == pytest.approx(np.max(np.abs(poles)), rel=1e-8)


def test_unstable_sampled_loop_is_flagged_and_diverges():
    g = gains_at(35.0, 0.7)
    stable = ro.Controller(5000.0, 2)
    unstable = ro.Controller(150.0, 2, delay_samples=1)
    assert bool(ro.sampled_loop_stable(batch(1), g, stable)[0])
    assert not bool(ro.sampled_loop_stable(batch(1), g, unstable)[0])
    ok, _ = ro.rollout(batch(1), g, sc.Step(10.0, horizon_s=1.0), stable, limits=LINEAR)
    bad, _ = ro.rollout(batch(1), g, sc.Step(10.0, horizon_s=1.0), unstable, limits=LINEAR)
    assert int(ok.status[0]) == 0
    assert int(bad.status[0]) & ro.STATUS_SAMPLED_UNSTABLE
    assert "sampled loop unstable" in ro.describe_status(int(bad.status[0]))
    # The rollout itself grows without bound where the eigenvalue test says so.
    assert float(bad.max_error_N[0]) > 1e3 * float(ok.max_error_N[0])


def test_stiction_really_sticks():
    g = gains_at(20.0, 0.7)
    # F_s = 200 N: the ramp's error stays below F_s/(K_p+1) for the first ~seconds.
    breakaway = 200.0 / (float(g.K_p[0]) + 1)
    horizon = 0.5 * breakaway / 20.0
    _, tr = ro.rollout(batch(1), g, sc.Ramp(20.0, horizon_s=horizon), ro.Controller(1000.0, 4),
                       friction=ro.Friction(100.0, 200.0), limits=LINEAR, keep_trajectory=True)
    assert np.all(np.asarray(tr.x_m) == 0.0)
    assert np.all(np.asarray(tr.v_m) == 0.0)


def test_hard_stop_limits_deflection():
    g = gains_at(20.0, 0.7)
    travel = 1e-3
    m, tr = ro.rollout(batch(1), g, sc.Step(1300.0, horizon_s=0.3), ro.Controller(1000.0, 10),
                       limits=ro.Limits(True, travel), keep_trajectory=True)
    assert bool(m.spring_limit_hit[0])
    assert np.max(np.abs(np.asarray(tr.x_m))) <= travel * (1 + 1e-12)
    free, _ = ro.rollout(batch(1), g, sc.Step(300.0, horizon_s=0.3), ro.Controller(1000.0, 10),
                         limits=ro.Limits(True, travel))
    assert not bool(free.spring_limit_hit[0])  # 300 N / 315 kN/m ≈ 0.95 mm < 1 mm


def test_sensor_noise_is_gaussian_seeded_and_quantized():
    g = model.Gains(np.zeros(1), np.zeros(1))
    scen = sc.Step(1.0, horizon_s=5.0)
    sensor = ro.Sensor(noise_std_N=2.0)
    _, a = ro.rollout(batch(1), g, scen, ro.Controller(1000.0, 1), sensor=sensor, limits=LINEAR,
                      seed=3, keep_trajectory=True)
    _, b = ro.rollout(batch(1), g, scen, ro.Controller(1000.0, 1), sensor=sensor, limits=LINEAR,
                      seed=3, keep_trajectory=True)
    _, c = ro.rollout(batch(1), g, scen, ro.Controller(1000.0, 1), sensor=sensor, limits=LINEAR,
                      seed=4, keep_trajectory=True)
    noise = np.asarray(a.F_l_meas[0]) - np.asarray(a.F_l[0])
    assert np.array_equal(np.asarray(a.F_l_meas), np.asarray(b.F_l_meas))
    assert not np.array_equal(np.asarray(a.F_l_meas), np.asarray(c.F_l_meas))
    # 5000 draws: KS test against N(0, 2²) at the 1 % level (fails 1 % of seeds; seed fixed).
    assert scipy.stats.kstest(noise / 2.0, "norm").pvalue > 0.01
    # Lag-1 autocorrelation of white noise: |r| < 3/√n.
    r = np.corrcoef(noise[:-1], noise[1:])[0, 1]
    assert abs(r) < 3 / math.sqrt(noise.size)
    _, q = ro.rollout(batch(1), g, scen, ro.Controller(1000.0, 1),
                      sensor=ro.Sensor(noise_std_N=2.0, quantization_N=2.5), limits=LINEAR,
                      keep_trajectory=True)
    steps = np.asarray(q.F_l_meas[0]) / 2.5
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)


def test_float32_agrees_with_float64():
    g = gains_at(35.0, 0.7)
    scen = sc.Sine(200.0, 5.0, horizon_s=0.6, settle_s=0.2)
    kw = dict(friction=ro.Friction(10.0, 20.0), sensor=ro.Sensor(0.5, 2.5))
    m64, _ = ro.rollout(batch(1), g, scen, ro.Controller(1000.0, 10), **kw)
    p32 = Plant(*(np.asarray(getattr(batch(1), f), np.float32)
                  for f in ("m_m", "b_m", "k_s", "F_sat", "V_sat")))
    g32 = model.Gains(np.asarray(g.K_p, np.float32), np.asarray(g.K_d, np.float32))
    m32, _ = ro.rollout(p32, g32, scen, ro.Controller(1000.0, 10), **kw)
    assert m32.amplitude_N.dtype == np.float32
    # float32 carries ~1e-7 relative; over 600 steps with quantization the amplitude
    # stays within 0.5 %.
    assert float(m32.amplitude_N[0]) == pytest.approx(float(m64.amplitude_N[0]), rel=5e-3)


@pytest.mark.parametrize("kwargs, field", [
    (dict(sample_rate_hz=-1.0), "sample_rate_hz"),
    (dict(substeps=0), "substeps"),
    (dict(delay_samples=-1), "delay_samples"),
    (dict(derivative_cutoff_hz=0.0), "derivative_cutoff_hz"),
])
def test_controller_validation_names_field(kwargs, field):
    with pytest.raises(ValueError, match=f"Controller.{field}"):
        ro.Controller(**kwargs)


def test_record_validation_names_field():
    with pytest.raises(ValueError, match="unknown scenario 'square'"):
        sc.make_scenario("square", amplitude_N=1.0, horizon_s=1.0)
    with pytest.raises(ValueError, match="Sine.frequency_hz"):
        sc.Sine(1.0, -2.0, horizon_s=1.0)
    with pytest.raises(ValueError, match="Friction.stiction_N"):
        ro.Friction(coulomb_N=5.0, stiction_N=2.0)
    with pytest.raises(ValueError, match="Recorded.t_s must be strictly increasing"):
        sc.Recorded(t_s=np.array([0.0, 1.0, 1.0]), F_d_N=np.zeros(3))


def test_trajectory_csv_errors_name_file_and_column(tmp_path):
    p = tmp_path / "cmd.csv"
    p.write_text("time,F_d\n0,1\n1,2\n")
    with pytest.raises(UserError, match="missing column 't'"):
        sc.read_trajectory_csv(p)
    p.write_text("t,F_d\n0,1\n0.5,2\n0.4,3\n")
    with pytest.raises(UserError, match=r"cmd.csv: column 't' must be strictly increasing; row 4"):
        sc.read_trajectory_csv(p)
    p.write_text("t,F_d\n0,1\n1,2\n2,0\n")
    rec = sc.read_trajectory_csv(p)
    assert rec.horizon_s == 2.0
    g = gains_at(20.0, 0.7)
    _, tr = ro.rollout(batch(1), g, rec, ro.Controller(100.0, 2), limits=LINEAR,
                       keep_trajectory=True)
    np.testing.assert_allclose(np.asarray(tr.F_d[0])[[0, 50, 100, 150]], [1.0, 1.5, 2.0, 1.0])


def test_small_matrix_exponential_matches_scipy(rng):
    """The vmappable expm (Taylor + squaring by elementwise products) against scipy's Padé
    expm, on random matrices and stiff oscillators (squaring counts 0 to ~17). Tolerance 1e-11
    relative to the largest entry (or 1): float64 round-off grows with the squarings."""
    import scipy.linalg

    mats = [rng.normal(size=(4, 4)) * scale / 4 for scale in (1e-3, 0.3, 3.0, 20.0)]
    for omega_h in (1.0, 30.0, 300.0):  # a lightly damped mass-spring over long steps
        mats.append(np.array([[0.0, 1.0], [-omega_h**2, -0.1 * omega_h]]))
    for a in mats:
        got = np.asarray(ro.expm_small(a))
        want = scipy.linalg.expm(a)
        assert np.max(np.abs(got - want)) <= 1e-11 * max(np.max(np.abs(want)), 1.0)


def test_packed_state_keeps_the_flag_and_rounds_half_an_ulp(rng):
    """The plant state rides as one complex array with the hard-stop flag in v's last mantissa
    bit: the flag round-trips exactly, x exactly, and v within one float ulp (the last bit is
    rounded to nearest even, then the flag is stored)."""
    import jax.numpy as jnp

    for dtype in (np.float32, np.float64):
        x = rng.normal(size=1000).astype(dtype)
        v = (rng.normal(size=1000) * 10.0 ** rng.integers(-8, 3, 1000)).astype(dtype)
        flag = rng.random(1000) < 0.5
        x2, v2, f2 = rn.unpack_state(rn.pack_state(jnp.asarray(x), jnp.asarray(v),
                                                     jnp.asarray(flag)))
        assert np.array_equal(np.asarray(f2), flag)
        assert np.array_equal(np.asarray(x2), x)
        ulp = np.spacing(np.abs(v))
        assert np.all(np.abs(np.asarray(v2) - v) <= 2 * ulp)
        # Non-finite velocities stay non-finite (a NaN payload must not round into a number).
        bits = np.array([0x7FFFFFFF, 0xFFFFFFFF, 0x7FC00000], np.uint32)
        if dtype is np.float64:
            bits = np.array([0x7FFFFFFFFFFFFFFF, 0xFFFFFFFFFFFFFFFF, 0x7FF8000000000000],
                            np.uint64)
        bad = np.concatenate([bits.view(dtype), np.array([np.inf, -np.inf], dtype)])
        _, vb, fb = rn.unpack_state(rn.pack_state(jnp.zeros(5, dtype), jnp.asarray(bad),
                                                    jnp.ones(5, bool)))
        vb = np.asarray(vb)
        assert np.all(np.isnan(vb[:3])) and list(vb[3:]) == [np.inf, -np.inf]
        assert np.all(np.asarray(fb))
        # A mass at rest reads exactly zero, flagged or not (Karnopp's test is v == 0).
        _, v0, f0 = rn.unpack_state(rn.pack_state(jnp.zeros(2, dtype), jnp.zeros(2, dtype),
                                                    jnp.asarray([True, False])))
        assert np.all(np.asarray(v0) == 0) and list(np.asarray(f0)) == [True, False]
        # Unflagged values are rounded to nearest even on the coarser grid: no bias.
        err = (np.asarray(v2) - v)[~flag] / ulp[~flag]
        assert abs(err.mean()) < 0.1


def test_polynomial_sincos_matches_numpy():
    """The vectorizable cos/sin of 2πu behind the Box-Muller noise, against numpy's, over
    2×10⁵ points of (0, 1). Tolerances: a few float32 ulps of 1 (the reduction 4u − round(4u)
    rounds once), and float64 rounding."""
    import jax.numpy as jnp

    for dtype, tol in ((np.float32, 3e-7), (np.float64, 2e-15)):
        u = (np.arange(1, 200_001) / 200_001).astype(dtype)
        c, s = rn.sincos_turns(jnp.asarray(u))
        w = 2 * np.pi * u.astype(np.float64)
        assert np.max(np.abs(np.asarray(c) - np.cos(w))) < tol
        assert np.max(np.abs(np.asarray(s) - np.sin(w))) < tol


def test_combined_scenario_gives_each_scenario_its_own_numbers():
    """A [verify] stage runs every scenario as sc.Combined in its longest horizon (one
    compiled program): metrics and trajectory equal the scenario's own rollout. Not bitwise:
    the unused terms are traced zeros, which changes where the compiler fuses a multiply
    and an add (one rounding instead of two), so agreement is to float64 rounding amplified
    along the run (rtol 1e-9: stick-slip and saturation switching are continuous in the
    state here, no quantizing sensor)."""
    g = gains_at(30.0, 0.7, n=2)
    plants = Plant(*(np.array([M, 0.5 * M]) if f == "m_m" else np.full(2, float(getattr(
        PLANT, f))) for f in ("m_m", "b_m", "k_s", "F_sat", "V_sat")))
    ctl = ro.Controller(1000.0, 2, delay_samples=1)
    fric = ro.Friction(coulomb_N=30.0, stiction_N=40.0)
    own = [sc.Step(750.0, horizon_s=0.05), sc.Ramp(400.0, horizon_s=0.1, settle_s=0.02),
           sc.Sine(750.0, 20.0, horizon_s=0.1, settle_s=0.05),
           sc.LoadMotion(1e-3, 20.0, horizon_s=0.1, settle_s=0.05)]
    for s in own:
        a, ta = ro.rollout(plants, g, s, ctl, fric, keep_trajectory=True)
        b, tb = ro.rollout(plants, g, sc.Combined.of(s, 0.1, ctl.sample_rate_hz), ctl, fric,
                           keep_trajectory=True)
        n = ta.t.shape[1]
        assert tb.t.shape[1] == 100 and n == round(s.horizon_s * 1000)
        for f in ta.__dataclass_fields__:
            np.testing.assert_allclose(np.asarray(getattr(tb, f))[:, :n],
                                       np.asarray(getattr(ta, f)), rtol=1e-9, atol=1e-9,
                                       err_msg=f"{type(s).__name__} trajectory {f}")
        for f in a.__dataclass_fields__:
            x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
            if x.dtype == bool or f == "status":
                np.testing.assert_array_equal(y, x, err_msg=f)
            else:  # NaN where the scenario has no such metric, in both
                np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-12,
                                           err_msg=f"{type(s).__name__} {f}")
