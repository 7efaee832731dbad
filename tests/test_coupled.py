"""Stability of the sampled loop against the load (sea_opt.coupled) against python-control's
closed-loop poles of the discretized coupled plant, and against the rollout's fixed-load loop."""

import math

import control
import jax.numpy as jnp
import numpy as np
import pytest

from sea_opt import coupled, model
from sea_opt import rollout as R
from sea_opt.hardware import Plant
from sea_opt.model import Gains
from sea_opt.sampled import Controller

M, B, K = 128.0, 635.0, 315e3  # Table I actuator


def _gains(f_c=35.0, zeta=0.7):
    p = Plant(m_m=M, b_m=B, k_s=K, F_sat=1350.0, V_sat=0.25)
    g = model.gains_for(p, 2 * math.pi * f_c, zeta)
    return float(g.K_p), float(g.K_d)


def _poles_control(m_l, k_e, b_e, kp, kd, T, tau, d):
    """Closed-loop poles from python-control: ZOH plant F_m → F_l, discrete PD with the
    backward-Euler filter and d samples of delay, negative feedback (F_d = 0)."""
    if math.isinf(k_e):
        A = [[0, 1], [-K / M, -B / M]]
        Bm, C = [[0], [1 / M]], [[K, 0]]
    elif k_e == 0:  # (δ, v_m, v_l): the load's position feeds nothing back
        A = [[0, 1, -1], [-K / M, -B / M, 0], [K / m_l, 0, -b_e / m_l]]
        Bm, C = [[0], [1 / M], [0]], [[K, 0, 0]]
    else:  # (x_m, v_m, x_l, v_l), written in the plain coordinates
        A = [[0, 1, 0, 0], [-K / M, -B / M, K / M, 0], [0, 0, 0, 1],
             [K / m_l, 0, -(K + k_e) / m_l, -b_e / m_l]]
        Bm, C = [[0], [1 / M], [0], [0]], [[K, 0, -K, 0]]
    P = control.c2d(control.ss(A, Bm, C, 0), T, "zoh")
    alpha, beta = tau / (tau + T), kd / (tau + T)
    # (K_p + β(1 − z⁻¹)/(1 − α z⁻¹)) z^(−d) = ((K_p + β) z − (K_p α + β)) / ((z − α) z^d)
    den = np.polymul([1.0, -alpha], np.r_[1.0, np.zeros(d)])
    ctrl = control.tf([kp + beta, -(kp * alpha + beta)], den, T)
    loop = control.feedback(P * ctrl, 1)
    return np.abs(control.poles(loop)).max()


@pytest.mark.parametrize("m_l,k_e,b_e,fs,d,tau", [
    (0.5, 0.0, 0.0, 1000.0, 1, 0.0),       # light free load, 1 kHz, one sample: unstable
    (5.0, 1e5, 50.0, 1000.0, 1, 0.0),      # environment spring and damper
    (2.0, 2e6, 0.0, 2000.0, 2, 1 / (2 * math.pi * 200)),  # filter, two samples
    (1.0, math.inf, 0.0, 1000.0, 1, 0.0),  # fixed load
    (0.05, 0.0, 1.0, 10000.0, 1, 0.0),     # free load at 10 kHz
])
def test_radius_matches_python_control_poles(m_l, k_e, b_e, fs, d, tau):
    kp, kd = _gains()
    T = 1 / fs
    r = coupled.radius(M, B, K, kp, kd, m_l, k_e, b_e, T, tau, d)
    # Both are eigenvalues of exact ZOH discretizations; 1e-7 covers the transfer-function
    # route's polynomial rounding in python-control.
    assert float(r) == pytest.approx(_poles_control(m_l, k_e, b_e, kp, kd, T, tau, d),
                                     rel=1e-7)


def test_fixed_load_is_the_rollouts_own_loop():
    kp, kd = _gains()
    p = Plant(m_m=M, b_m=B, k_s=K, F_sat=1350.0, V_sat=0.25)
    ctl = R.Controller(sample_rate_hz=1000.0, delay_samples=1)
    own = float(R.sampled_spectral_radius_one(p, model.Gains(kp, kd), ctl))
    r = float(coupled.radius(M, B, K, kp, kd, 1.0, math.inf, 0.0, 1e-3, 0.0, 1))
    assert r == pytest.approx(own, rel=1e-9)
    assert r < 1  # stable on a fixed load ...
    # ... and not on a light free one (the case the fixed-load check misses).
    assert float(coupled.radius(M, B, K, kp, kd, 0.5, 0.0, 0.0, 1e-3, 0.0, 1)) > 1


def test_grid_misses_no_instability_between_its_points():
    """Refining the load grid 8x (mass and stiffness) finds no design unstable that the
    study-sized grid calls stable, over a spread of gains and loads."""
    designs = [_gains(f, z) for f in (20, 35, 50) for z in (0.7, 1.0)]
    cols = {"m_m": np.full(6, M), "b_m": np.full(6, B), "k_s": np.full(6, K),
            "K_p": np.array([g[0] for g in designs]), "K_d": np.array([g[1] for g in designs])}
    coarse = coupled.LoadRange((0.01, 100.0), 24, (0.0, math.inf), 12, (0.0,))
    fine = coupled.LoadRange((0.01, 100.0), 24 * 8, (0.0, math.inf), 12 * 8, (0.0,))
    for fs in (1000.0, 2000.0):
        a = coupled.worst_radius(cols, coarse, 1 / fs, 0.0, 1)[0]
        b = coupled.worst_radius(cols, fine, 1 / fs, 0.0, 1)[0]
        np.testing.assert_array_equal(a < 1, b < 1)
        # and the coarse worst case is within 1 % of the fine one
        np.testing.assert_allclose(a, b, rtol=1e-2)


def test_study_counts_coupled_stability(tmp_path):
    """A [load] section adds the coupled_stability margin to the time-domain stage: counted
    in the summary, its radius in pareto.csv, a light free load at 1 kHz with one sample of
    delay rejecting designs the fixed-load check passes."""
    import csv
    import json

    from sea_opt.cli import main

    from .test_study_config import BASE

    text = (BASE + "[verify]\nsample_rate_hz = 1000\ndelay_samples = 1\n"
            "scenarios = [\"step\"]\nstep_horizon_s = 0.05\nreference_substeps = 4\n"
            "reference_runs = 1\n"
            "[load]\nmass_min_kg = 0.01\nmass_max_kg = 10\nmass_count = 8\n"
            "stiffness_count = 4\n")
    p = tmp_path / "study.toml"
    p.write_text(text)
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    t = json.loads((tmp_path / "o" / "summary.json").read_text())["time_domain"]
    assert "coupled_stability" in t["failing_any_margin"]
    assert t["failing_any_margin"]["coupled_stability"] > 0
    with open(tmp_path / "o" / "pareto.csv") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        assert float(r["coupled_radius"]) < 1 and float(r["rollout_sampled_radius"]) < 1
        assert r["impedance_passive_continuous"] == "1"
    # The sampled loop's passivity column is sea_opt.coupled's exact Re Z_s minimum (checked
    # against solve_ivp's absorbed power below) of the row's own plant: the same float64
    # function of the same (shortest-repr) inputs, so equal to rounding.
    ctl = Controller(sample_rate_hz=1000.0, substeps=1, delay_samples=1)
    plant = Plant(*(jnp.asarray([float(r[c]) for r in rows]) for c in (
        "m_m_kg", "b_m_N_s_per_m", "k_effective_N_per_m", "F_sat_N", "V_sat_m_per_s")))
    gains = Gains(K_p=jnp.asarray([float(r["K_p"]) for r in rows]),
                  K_d=jnp.asarray([float(r["K_d_s"]) for r in rows]))
    low, where = coupled.sampled_passivity_batch(plant, gains, ctl)
    np.testing.assert_allclose([float(r["sampled_passivity_min_N_s_per_m"]) for r in rows],
                               np.asarray(low), rtol=1e-9)
    np.testing.assert_allclose([float(r["sampled_passivity_frequency_hz"]) for r in rows],
                               np.asarray(where), rtol=1e-12)
    # one sample of delay at 1 kHz makes these loops active somewhere below Nyquist
    assert (np.asarray(low) < 0).all() and (np.asarray(where) < 500).all()


def test_bad_load_keys_name_the_key(tmp_path, capsys):
    from .test_study_config import BASE, run_bad

    err = run_bad(tmp_path, capsys, BASE + "[verify]\n[load]\nmass_max_kg = 1\n")
    assert "load.mass_min_kg" in err
    err = run_bad(tmp_path, capsys, BASE + "[verify]\n[load]\nmass_min_kg = 2\nmass_max_kg = 1\n")
    assert "load.mass_min_kg" in err
    err = run_bad(tmp_path, capsys, BASE + "[load]\nmass_min_kg = 1\nmass_max_kg = 2\n")
    assert "[load]" in err and "[verify]" in err


# ---------------------------------------------------------------------------------------------
# Passivity of the output impedance


def _power_brute_force(kp, kd, fs, d, tau, f_hz, X=1e-4, settle=400, periods=10):
    """Mean power the sampled loop absorbs from an imposed x_l = X cos ωt, by solve_ivp of the
    continuous plant between control instants (command held; the rollout's controller written
    out), with the absorbed energy −∫F_l v_l dt as an extra state, over whole periods."""
    import scipy.integrate

    T, w = 1 / fs, 2 * np.pi * f_hz
    per = int(round(fs / f_hz))
    n = settle + periods * per
    s = np.zeros(3)  # x_m, v_m, energy absorbed [J]
    e_prev, D = 0.0, 0.0
    queue = [0.0] * d
    e_start = None
    for k in range(n):
        t0 = k * T
        if k == settle:
            e_start = s[2]
        e = -K * (s[0] - X * np.cos(w * t0))
        D = (tau * D + kd * (e - e_prev)) / (tau + T)
        e_prev = e
        queue.append(kp * e + D)
        cmd = queue.pop(0)

        def rhs(t, y, cmd=cmd):
            x_l, v_l = X * np.cos(w * t), -X * w * np.sin(w * t)
            f_l = K * (y[0] - x_l)
            return [y[1], (cmd - B * y[1] - f_l) / M, -f_l * v_l]

        s = scipy.integrate.solve_ivp(rhs, (t0, t0 + T), s, rtol=1e-11, atol=1e-18,
                                      method="DOP853").y[:, -1]
    return (s[2] - e_start) / (periods * per * T)


@pytest.mark.parametrize("fs,d,tau,f_hz", [
    (1000.0, 1, 0.0, 50.0),
    (1000.0, 1, 0.0, 200.0),      # Re Z_s < 0 here: the delay makes the loop active
    (1000.0, 0, 0.0, 125.0),
    (2000.0, 2, 1 / (2 * math.pi * 300), 100.0),
])
def test_sampled_impedance_real_part_is_the_absorbed_power(fs, d, tau, f_hz):
    kp, kd = _gains()
    p = Plant(m_m=M, b_m=B, k_s=K, F_sat=1350.0, V_sat=0.25)
    ctl = R.Controller(fs, 1, derivative_cutoff_hz=(math.inf if tau == 0 else
                                                    1 / (2 * math.pi * tau)), delay_samples=d)
    z = complex(coupled.sampled_output_impedance(2 * math.pi * f_hz, p, model.Gains(kp, kd),
                                                 ctl))
    X = 1e-4
    power = _power_brute_force(kp, kd, fs, d, tau, f_hz, X)
    # ½ ω² X² Re Z_s; solve_ivp at rtol 1e-11 and the transient left after 400 samples (its
    # radius is at most 0.95 here: < 1e-8 of the response) bound the difference.
    expected = 0.5 * (2 * math.pi * f_hz) ** 2 * X**2 * z.real
    assert power == pytest.approx(expected, rel=1e-6, abs=1e-9 * abs(expected) + 1e-14)


def test_sampled_impedance_tends_to_the_continuous_one_and_that_is_passive_iff_kd_ge_0():
    kp, kd = _gains()
    p = Plant(m_m=M, b_m=B, k_s=K, F_sat=1350.0, V_sat=0.25)
    g = model.Gains(kp, kd)
    w = 2 * math.pi * np.array([1.0, 10.0, 50.0, 200.0])
    zo = np.array([complex(coupled.output_impedance(x, p, g)) for x in w])
    # Re Z_o = (b_m (K_p + 1) + m_m K_d ω²)/|D(jω)|², D = K_p + 1 − m ω²/k + j (b/k + K_d) ω
    D = kp + 1 - M * w**2 / K + 1j * (B / K + kd) * w
    np.testing.assert_allclose(zo.real, (B * (kp + 1) + M * kd * w**2) / np.abs(D) ** 2,
                               rtol=1e-12)
    # sampled → continuous as f_s grows: the difference falls with T (first order: the hold)
    errs = []
    for fs in (1e5, 1e6):
        ctl = R.Controller(fs, 1)
        zs = np.array([complex(coupled.sampled_output_impedance(x, p, g, ctl)) for x in w])
        errs.append(np.max(np.abs(zs - zo) / np.abs(zo)))
    assert errs[1] < 2e-3 and 7 < errs[0] / errs[1] < 13
    assert bool(coupled.passive_continuous(p, g))
    assert not bool(coupled.passive_continuous(p, model.Gains(kp, -1e-4)))
    # ... and a negative K_d is active at high frequency in the closed form too
    assert complex(coupled.output_impedance(2 * math.pi * 500, p, model.Gains(kp, -1e-4))).real < 0


def test_sampled_passivity_minimum_and_its_loss_with_delay():
    """The grid minimum: the 1 kHz loop with one sample of delay is active somewhere below
    Nyquist (Re Z_s < 0); at 20 kHz the same gains are far closer to passive; over a batch of
    candidates it equals the per-candidate call."""
    kp, kd = _gains()
    p = Plant(m_m=M, b_m=B, k_s=K, F_sat=1350.0, V_sat=0.25)
    g = model.Gains(kp, kd)
    lo, f_lo = coupled.sampled_passivity(p, g, R.Controller(1000.0, 1, delay_samples=1))
    hi, _ = coupled.sampled_passivity(p, g, R.Controller(20000.0, 1, delay_samples=1))
    assert lo < 0 and abs(hi) < 0.05 * abs(lo)
    # brute force at the grid's minimum frequency agrees in sign and value
    f = coupled.passivity_frequencies_hz(1000.0)
    ctl = R.Controller(1000.0, 1, delay_samples=1)
    vals = np.array([complex(coupled.sampled_output_impedance(2 * math.pi * x, p, g,
                                                              ctl)).real for x in f])
    assert lo == pytest.approx(min(vals), rel=1e-12)
    assert f_lo == pytest.approx(f[int(np.argmin(vals))], rel=1e-12)
    batch = Plant(*(np.full(3, v) for v in (M, B, K, 1350.0, 0.25)))
    gb = model.Gains(np.array([kp, kp, 0.5 * kp]), np.array([kd, 0.0, kd]))
    got = coupled.sampled_passivity_batch(batch, gb, ctl)[0]
    for i in range(3):
        one = coupled.sampled_passivity(Plant(M, B, K, 1350.0, 0.25),
                                        model.Gains(gb.K_p[i], gb.K_d[i]), ctl)[0]
        assert float(got[i]) == pytest.approx(one, rel=1e-12)


def _z_augmented(w, m, b, k, kp, kd, ctl):
    """Z_s(jω) another way: the plant with the held command and the oscillator as one 4×4
    system (x_m, v_m, u, x_l = e^{jωt}), its exponential and the integral ∫₀ᵀ e^{−jωt} x_m dt
    from one 5×5 augmented exponential (scipy's Padé expm), the loop's steady state by
    numpy's solve."""
    import scipy.linalg

    T, tau, dly = ctl.period_s, ctl.filter_time_constant_s, ctl.delay_samples
    jw = 1j * w
    a = np.array([[0, 1, 0, 0], [-k / m, -b / m, 1 / m, k / m], [0, 0, 0, 0], [0, 0, 0, jw]])
    aug = np.zeros((5, 5), complex)
    aug[:4, :4] = (a - jw * np.eye(4)).T
    aug[0, 4] = 1.0
    x = scipy.linalg.expm(aug * T)
    e = np.exp(jw * T) * x[:4, :4].T
    n = 4 + dly
    eye = np.eye(n)
    alpha, beta = tau / (tau + T), kd / (tau + T)
    e_row = -k * eye[0]
    d_row = beta * e_row - beta * eye[2] + alpha * eye[3]
    u_row = kp * e_row + d_row
    u_in = kp * k + beta * k
    c_row, c_in = (u_row, u_in) if dly == 0 else (eye[4], 0.0)
    rows = [e[0, 0] * eye[0] + e[0, 1] * eye[1] + e[0, 2] * c_row,
            e[1, 0] * eye[0] + e[1, 1] * eye[1] + e[1, 2] * c_row, e_row, d_row]
    ins = [e[0, 2] * c_in + e[0, 3], e[1, 2] * c_in + e[1, 3], k, beta * k]
    for i in range(dly):
        rows.append(eye[5 + i] if i < dly - 1 else u_row)
        ins.append(0.0 if i < dly - 1 else u_in)
    zbar = np.linalg.solve(np.exp(jw * T) * eye - np.array(rows), np.array(ins, complex))
    y0 = np.array([zbar[0], zbar[1], c_row @ zbar + c_in, 1.0])
    return -k * (x[:4, 4] @ y0 - T) / T / jw


@pytest.mark.parametrize("m,b,k,kp,kd,d", [
    (M, B, K, None, None, 1),             # the paper's plant and gains
    (M, B / 40, K, 50.0, 0.127, 1),       # lightly damped (ζ 0.001), a large gain
    (0.0148, 0.75, 2155.4, 0.59, 0.0017, 1),  # the rotary SEA of the shipped logs
    (0.5, 20.0, 2e5, 0.92, 0.0011, 0),    # light and stiff, no delay
])
def test_sampled_impedance_agrees_with_one_augmented_exponential(m, b, k, kp, kd, d):
    """Against a different construction of the same quantity (one 5×5 exponential of the
    plant, held command and oscillator together, by scipy) over the passivity grid. The
    last step subtracts the imposed motion's own integral from x_m's (F_l = k (x_m − x_l)),
    which loses up to ~5 digits where the loop tracks x_l closely: 1e-8 holds that, and
    both sides agree far better elsewhere (measured on the shipped studies' front designs:
    7e-11 at worst against a 40-digit evaluation). Every case is a stable loop (spectral
    radius 0.95-0.99): an unstable one has no meaningful steady state to compare."""
    if kp is None:
        kp, kd = _gains()
    ctl = R.Controller(1000.0, 1, delay_samples=d)
    f = coupled.passivity_frequencies_hz(1000.0)[::8]
    got = coupled.sampled_output_impedance(2 * math.pi * f, Plant(m, b, k, 1.0, 1.0),
                                           model.Gains(kp, kd), ctl)
    want = np.array([_z_augmented(2 * math.pi * x, m, b, k, kp, kd, ctl) for x in f])
    np.testing.assert_allclose(got, want, rtol=1e-8)
