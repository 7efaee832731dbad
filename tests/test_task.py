"""The task model (sea_opt.task): energy per cycle and the thermal node against closed forms,
each task constraint against a design built to violate it, profile reading and config errors."""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sea_opt import task
from sea_opt.errors import ConfigError, UserError
from sea_opt.task_profile import ProfileSpec, load_profile, sinusoid

ROOT = Path(__file__).resolve().parents[1]


def drive(**kw) -> task.Drive:
    base = dict(ratio=50.0, efficiency_forward=1.0, efficiency_backward=1.0, inertia=2e-4,
                viscous=3e-4, coulomb=0.0, torque_constant=0.1, resistance=0.3,
                bus_voltage=48.0, current_limit=60.0, peak_torque=5.0,
                thermal_resistance=1.0, winding_time_constant=30.0, ambient_C=25.0,
                winding_max_C=125.0, max_deflection=0.5)
    base.update(kw)
    return task.Drive(**{k: jnp.asarray(v, dtype=jnp.float64) for k, v in base.items()})


def batch(d: task.Drive, n: int) -> task.Drive:
    return jax.tree_util.tree_map(lambda x: jnp.full(n, x), d)


def closed_form_energy(d: task.Drive, k_s, period, a, t0, phi) -> float:
    """Energy per cycle of θ = a sin ωt, τ = t0 sin(ωt + φ) by phasors: with X the phasor of
    x(t) = Im(X e^{iωt}), Θ_m = N(a + t0 e^{iφ}/k_s), W = iωΘ_m, τ_m phasor
    M = −Jω²Θ_m + b iωΘ_m + t0 e^{iφ}/(N η); mean(τ_m²) = |M|²/2, mean(τ_m ω_m) = Re(M W̄)/2."""
    w = 2 * math.pi / period
    n, j, b = float(d.ratio), float(d.inertia), float(d.viscous)
    kt, r, eta = float(d.torque_constant), float(d.resistance), float(d.efficiency_forward)
    tq = t0 * np.exp(1j * phi)
    theta = n * (a + tq / k_s)
    speed = 1j * w * theta
    m = -j * w * w * theta + b * speed + tq / (n * eta)
    return period * (r / kt**2 * abs(m) ** 2 / 2 + (m * np.conj(speed)).real / 2)


@pytest.mark.parametrize("eta", [1.0, 0.8])
def test_energy_per_cycle_matches_the_sinusoidal_closed_form(eta):
    prof = task.stack_profiles([sinusoid(0.9, 64, 0.3, 80.0, 0.7)])
    d = drive(efficiency_forward=eta, efficiency_backward=eta)
    ks = np.array([150.0, 600.0, 5000.0])
    _, obj, s = task.evaluate(batch(d, ks.size), jnp.asarray(ks), prof, False)
    want = [closed_form_energy(d, k, 0.9, 0.3, 80.0, 0.7) for k in ks]
    # Products of first harmonics are second harmonics: the 64-sample mean is exact up to
    # rounding, so the tolerance is float64 rounding over a few hundred operations.
    np.testing.assert_allclose(np.asarray(obj["task_energy_per_cycle"]), want, rtol=1e-11)
    # Without regeneration the supply never takes energy back: at least the regenerative sum.
    assert np.all(np.asarray(obj["task_energy_per_cycle_no_regen"])
                  >= np.asarray(obj["task_energy_per_cycle"]) - 1e-9)


def test_winding_temperature_matches_a_hand_calculation():
    # Rigid actuator, no inertia or friction, no angle motion: i = τ/(N K_t) = I sin ωt,
    # P_cu = P̄ (1 − cos 2ωt), P̄ = R I²/2; the thermal node's periodic steady state is
    # T_amb + R_th P̄ (1 − cos(2ωt − ψ)/√(1 + x²)), x = 2ωτ_w, ψ = atan x: its largest value
    # over the samples (the continuous peak 212.16 C lies between two of them).
    period, t0, tau_w = 1.0, 100.0, 2.0
    prof = task.stack_profiles([sinusoid(period, 128, 0.0, t0, 0.0)])
    d = drive(inertia=0.0, viscous=0.0, thermal_resistance=3.0, winding_time_constant=tau_w)
    _, _, s = task.evaluate(batch(d, 1), jnp.asarray([jnp.inf]), prof, False)
    current = t0 / (50.0 * 0.1)  # 20 A amplitude
    p_mean = 0.3 * current**2 / 2  # 60 W
    x = 2 * 2 * math.pi / period * tau_w
    t = np.arange(128) * period / 128
    hand = 25.0 + 3.0 * p_mean * np.max(1 - np.cos(x / tau_w * t - math.atan(x))
                                        / math.sqrt(1 + x * x))
    # Exact for a sampled second harmonic (128 samples resolve it): rounding only.
    assert float(s["peak_temperature"][0, 0]) == pytest.approx(hand, rel=1e-12)
    assert float(s["copper_energy"][0, 0]) == pytest.approx(p_mean * period, rel=1e-12)


def test_each_task_constraint_rejects_the_design_built_to_violate_it_and_only_it():
    prof = task.stack_profiles([sinusoid(1.0, 64, 0.3, 60.0, 0.5)])
    k = jnp.asarray(800.0)
    g0, _, s = task.evaluate_one(drive(), k, prof)
    assert np.all(np.asarray(g0) < 0), "the base design must meet every task limit"
    peak = float(s["peak_torque"][0])
    volt = float(s["peak_voltage"][0])
    rise = float(s["peak_temperature"][0]) - 25.0
    defl = float(s["peak_deflection"][0])
    variants = {
        "task_peak_torque": drive(peak_torque=0.9 * peak),
        "task_voltage": drive(bus_voltage=0.9 * volt),
        "task_thermal": drive(winding_max_C=25.0 + 0.9 * rise),
        "task_spring_deflection": drive(max_deflection=0.9 * defl),
    }
    for name, d in variants.items():
        g, _, _ = task.evaluate_one(d, k, prof)
        bad = [n for n, x in zip(task.TASK_CONSTRAINTS, np.asarray(g), strict=True) if x > 0]
        assert bad == [name]


def test_quadrant_efficiency_charges_driving_and_credits_back_driving():
    prof = task.stack_profiles([sinusoid(1.0, 64, 0.3, 60.0, 1.2)])
    k = jnp.asarray(jnp.inf)
    tr_q = task.trajectories(drive(efficiency_forward=0.8, efficiency_backward=0.6), k,
                             prof.angle[0], prof.velocity[0], prof.acceleration[0],
                             prof.torque[0], prof.torque_rate[0], prof.torque_accel[0], True)
    load = np.asarray(prof.torque[0]) / 50.0
    driving = np.asarray(prof.torque[0] * prof.velocity[0]) >= 0
    inertial = np.asarray(tr_q["motor_torque"]) - load * np.where(driving, 1 / 0.8, 0.6)
    expected = 2e-4 * np.asarray(tr_q["motor_acceleration"]) + 3e-4 * np.asarray(
        tr_q["motor_speed"])
    np.testing.assert_allclose(inertial, expected, atol=1e-12)


def test_profile_reading_scales_by_mass_and_period(tmp_path):
    f = ROOT / "studies/data/gait/fukuchi2018_overground_comfortable.csv"
    spec = ProfileSpec("gait_cycle_percent", "ankle_angle_deg", "ankle_moment_N_m_per_kg",
                       torque_sign=-1.0, samples=100)
    p = load_profile(f, spec, 1.1, 75.0)
    raw = np.loadtxt(f, delimiter=",", skiprows=1)
    # 101 rows, the last repeating the first; 100 samples reproduce the rows exactly.
    np.testing.assert_allclose(p.torque, -75.0 * raw[:-1, 2], atol=1e-12)
    np.testing.assert_allclose(p.angle, np.radians(raw[:-1, 1]), atol=1e-14)
    assert p.period_s == 1.1
    bad = ProfileSpec("gait_cycle_percent", "ankle_angle_deg", "ankle_angle_sd_deg")
    with pytest.raises(UserError, match="task.torque_column 'ankle_angle_sd_deg' must end"):
        load_profile(f, bad, 1.1, 75.0)


def test_task_config_errors(tmp_path):
    import tomllib

    from sea_opt.study import setup as study_setup

    text = (ROOT / "studies/ankle-prosthesis.toml").read_text()
    cfg = tomllib.loads(text)
    study = tmp_path / "s.toml"
    cfg["task"]["profile_csv"] = [str(ROOT / "studies" / p) for p in cfg["task"]["profile_csv"]]
    bad = {**cfg, "task": {**cfg["task"], "stride_period_s": [1.0, 1.1]}}
    with pytest.raises(ConfigError, match="stride_period_s has 2 values for 3"):
        study_setup.setup(bad, study)
    no_task = {k: v for k, v in cfg.items() if k != "task"}
    with pytest.raises(ConfigError, match="task_energy_per_cycle need a \\[task\\]"):
        study_setup.setup(no_task, study)
    typo = {**cfg, "task": {**cfg["task"], "body_mass": 70}}
    with pytest.raises(ConfigError, match="task.body_mass"):
        study_setup.setup(typo, study)


def test_bad_task_input_exits_2_and_writes_nothing(tmp_path, capsys):
    from sea_opt.cli import main

    out = tmp_path / "out"
    rc = main(["run", str(ROOT / "studies/ankle-prosthesis.toml"), "--out", str(out), "--quiet",
               "--set", 'task.torque_column="ankle_moment"'])
    assert rc == 2
    err = capsys.readouterr().err
    assert "task.torque_column 'ankle_moment' must end in one of" in err
    assert "fukuchi2018_overground_slow.csv" in err and "Traceback" not in err
    assert not out.exists()
