"""The load-coupled rollout scenarios (a mass on the spring's output) against outside truth:
scipy's solve_ivp of the continuous coupled plant under the same sampled controller, and the
eigenvalues of the coupled sampled loop (sea_opt.coupled, itself checked against
python-control's closed-loop poles in test_coupled.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from sea_opt import coupled, model
from sea_opt import rollout as ro
from sea_opt import scenarios as sc
from sea_opt.hardware import Plant

M, B, K = 128.0, 635.0, 315e3  # Table I actuator
LINEAR = ro.Limits(saturation=False)


def _gains(f_c=35.0, zeta=0.7):
    g = model.gains_for(Plant(M, B, K, 1350.0, 0.25), 2 * math.pi * f_c, zeta)
    return float(g.K_p), float(g.K_d)


def _one(v):
    return np.asarray([v], float)


def _release(m_l, k_e, b_e, kp, kd, fs, d, hold, release_s, horizon, substeps=4):
    plant = Plant(*(_one(v) for v in (M, B, K, 1350.0, 0.25)))
    gains = model.Gains(_one(kp), _one(kd))
    ctl = ro.Controller(fs, substeps, delay_samples=d)
    _, tr = ro.rollout(plant, gains, sc.LoadRelease(hold, release_s, horizon_s=horizon), ctl,
                       limits=LINEAR, load=ro.Load(m_l, k_e, b_e), keep_trajectory=True)
    return np.asarray(tr.F_l[0]), np.asarray(tr.x_l[0])


def _reference(m_l, k_e, b_e, kp, kd, fs, d, hold, release_s, horizon):
    """The same loop written out independently: continuous plant integrated by solve_ivp
    between control instants (command held), the controller of eq 2 with a backward
    difference and a queue of d commands; load clamped before release."""
    T = 1 / fs
    n = int(round(horizon * fs))
    s = np.zeros(4)  # x_m, v_m, x_l, v_l
    queue = [0.0] * d
    e_prev = 0.0
    out = []
    for k in range(n):
        t = k * T
        held = t < release_s
        f_d = hold if held else 0.0
        f_l = K * (s[0] - s[2])
        out.append(f_l)
        e = f_d - f_l
        u = f_d + kp * e + kd * (e - e_prev) / T
        e_prev = e
        queue.append(u)
        cmd = queue.pop(0)

        def rhs(_t, y, cmd=cmd, held=held):
            fs_ = K * (y[0] - y[2])
            acc_l = 0.0 if held else (fs_ - b_e * y[3] - k_e * y[2]) / m_l
            return [y[1], (cmd - B * y[1] - fs_) / M, 0.0 if held else y[3], acc_l]

        s = scipy.integrate.solve_ivp(rhs, (0, T), s, rtol=1e-11, atol=1e-14,
                                      method="DOP853").y[:, -1]
    return np.array(out)


@pytest.mark.parametrize("m_l,k_e,b_e,d", [
    (0.5, 0.0, 0.0, 1),     # light free load: unstable at 1 kHz with one sample of delay
    (5.0, 1e5, 50.0, 1),    # environment spring and damper
    (2.0, 2e6, 10.0, 0),    # stiff environment, no delay
])
def test_release_matches_solve_ivp_of_the_coupled_plant(m_l, k_e, b_e, d):
    kp, kd = _gains()
    args = (m_l, k_e, b_e, kp, kd, 1000.0, d, 100.0, 0.02, 0.12)
    got, _ = _release(*args)
    ref = _reference(*args)
    # Linear: the rollout's 4-state map is exact at any sub-step count; what is left is the
    # matrix exponential and solve_ivp's rtol 1e-11 (relative to the largest force seen).
    scale = np.max(np.abs(ref))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-7 * scale)


def _rate(f, k0, k1, width=200):
    """Per-sample growth factor between two windows of |F| (RMS over whole oscillations)."""
    a = np.sqrt(np.mean(f[k0:k0 + width] ** 2))
    b = np.sqrt(np.mean(f[k1:k1 + width] ** 2))
    return (b / a) ** (1.0 / (k1 - k0))


@pytest.mark.parametrize("m_l,k_e,b_e", [(0.5, 0.0, 0.0), (0.1, 0.0, 0.0), (5.0, 1e5, 50.0)])
def test_released_force_grows_or_decays_at_the_spectral_radius(m_l, k_e, b_e):
    """coupled.radius > 1 (a load the fixed-load check calls safe): the released force grows
    per sample by the radius; < 1: it decays by it."""
    kp, kd = _gains()
    fs, d = 1000.0, 1
    r = float(coupled.radius(M, B, K, kp, kd, m_l, k_e, b_e, 1 / fs, 0.0, d))
    f, _ = _release(m_l, k_e, b_e, kp, kd, fs, d, 100.0, 0.01, 1.0)
    # The dominant pole dominates once the others have decayed (after 200 samples); the
    # window RMS carries a ripple of the pole's oscillation, a few 1e-4 per sample at most.
    rate = _rate(f, 300, 700)
    assert rate == pytest.approx(r, abs=2e-3)
    assert (rate > 1) == (r > 1)
    fixed = float(coupled.radius(M, B, K, kp, kd, m_l, math.inf, 0.0, 1 / fs, 0.0, d))
    assert fixed < 1  # the fixed-load loop of the same design is stable


def test_wall_impact_presses_with_the_commanded_force():
    """A force step onto a wall: the load travels the gap, stops at the wall and the spring
    settles at F_d (PD with feed-forward and no friction has no static error)."""
    kp, kd = _gains(20.0, 1.0)
    plant = Plant(*(_one(v) for v in (M, B, K, 1350.0, 0.25)))
    k_e, gap, amp = 1e6, 2e-3, 200.0
    m, tr = ro.rollout(plant, model.Gains(_one(kp), _one(kd)),
                       sc.WallImpact(amp, gap, horizon_s=2.0), ro.Controller(1000.0, 8),
                       load=ro.Load(2.0, k_e, 50.0), keep_trajectory=True)
    x_l = np.asarray(tr.x_l[0])
    assert float(m.final_force_N[0]) == pytest.approx(amp, rel=1e-3)
    assert x_l[-1] == pytest.approx(gap + amp / k_e, rel=1e-3)
    assert np.all(x_l[:5] < gap)  # it starts off the wall


def test_load_scenario_needs_a_load():
    plant = Plant(*(_one(v) for v in (M, B, K, 1350.0, 0.25)))
    with pytest.raises(ValueError, match="load=Load"):
        ro.rollout(plant, model.Gains(_one(1.0), _one(0.0)),
                   sc.LoadRelease(10.0, 0.01, horizon_s=0.05), ro.Controller(1000.0, 2))
    with pytest.raises(ValueError, match="Load.mass_kg"):
        ro.Load(0.0)
