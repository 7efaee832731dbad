"""Backlash (a deadband between motor and spring) and a nonlinear spring table in the
rollouts, against scipy's solve_ivp of the same piecewise-linear plant with every kink
located as an event, and against the linear rollout they must reduce to."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from sea_opt import model
from sea_opt import rollout as ro
from sea_opt import scenarios as sc
from sea_opt.errors import UserError
from sea_opt.hardware import Plant
from sea_opt.spring_table import SpringTable, read_spring_table_csv, segments_of

M, B, K, F_SAT, V_SAT = 128.0, 635.0, 315e3, 1350.0, 0.25
PLANT = Plant(*(np.asarray([v], float) for v in (M, B, K, F_SAT, V_SAT)))
LINEAR = ro.Limits(saturation=False)


def _gains(f_c=20.0, zeta=0.7):
    g = model.gains_for(PLANT, np.asarray([2 * math.pi * f_c]), zeta)
    return model.Gains(np.asarray(g.K_p), np.asarray(g.K_d))


def _reference(force, kinks, gains, fs, scenario, n):
    """Sampled PD (backward difference, no delay) around the continuous plant
    m ẍ = u − b ẋ − F(x) (load fixed), integrated by solve_ivp between control instants with
    a restart at every kink of F (an event), so each piece is integrated where it is smooth."""
    kp, kd = float(gains.K_p[0]), float(gains.K_d[0])
    T = 1 / fs
    s = np.zeros(2)
    e_prev = 0.0
    out = []
    for k in range(n):
        t = k * T
        f_d = float(scenario.signals(np.float64(t))[0])
        f_l = float(force(s[0]))
        out.append(f_l)
        e = f_d - f_l
        u = f_d + kp * e + kd * (e - e_prev) / T
        e_prev = e

        def rhs(_t, y, u=u):
            return [y[1], (u - B * y[1] - force(y[0])) / M]

        t0, last = 0.0, None
        while t0 < T * (1 - 1e-12):
            events = []
            for j, p in enumerate(kinks):
                if j == last:
                    continue
                def ev(_t, y, p=p):
                    return y[0] - p
                ev.terminal = True
                events.append((j, ev))
            sol = scipy.integrate.solve_ivp(rhs, (t0, T), s, rtol=1e-11, atol=1e-15,
                                            method="DOP853", events=[e for _, e in events])
            hit = [(sol.t_events[i][0], events[i][0]) for i in range(len(events))
                   if sol.t_events[i].size]
            s = sol.y[:, -1]
            if not hit:
                break
            t0, last = min(hit)
            s = sol.y_events[[i for i in range(len(events)) if events[i][0] == last][0]][0]
    return np.array(out)


def _deadband(b):
    def force(x):
        return K * (np.sign(x) * max(abs(x) - b / 2, 0.0))
    return force, (-b / 2, b / 2)


SINE = sc.Sine(200.0, 3.0, horizon_s=0.5, settle_s=1 / 6)
"""A sine force through the backlash; its metric window (settle_s, static) is the window
test's, so both tests run the same compiled rollouts (the trajectory does not depend on it)."""


def test_backlash_converges_with_substeps_to_the_event_located_reference():
    """A sine force through 0.5 mm of backlash (the gap is crossed twice a period): the
    rollout's piece changes sit at sub-step boundaries. The spring force is continuous at a
    kink, so a late switch misses an impulse of about k_s v h² per crossing: second order
    in h. The error falls at least 2x per doubling (first order would be 2, second 4) and is
    below 1e-5 of the amplitude at 64 sub-steps."""
    g = _gains()
    b = 0.5e-3
    force, kinks = _deadband(b)
    n = 500
    ref = _reference(force, kinks, g, 1000.0, SINE, n)
    errs = []
    for n_sub in (8, 16, 32, 64):
        _, tr = ro.rollout(PLANT, g, SINE, ro.Controller(1000.0, n_sub), limits=LINEAR,
                           drivetrain=ro.Drivetrain(b), keep_trajectory=True)
        errs.append(np.max(np.abs(np.asarray(tr.F_l[0]) - ref)))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(ratios > 2.0), (errs, ratios)
    assert errs[-1] < 1e-5 * SINE.amplitude_N
    # and the backlash matters: the linear spring's response (the same reference without
    # the gap) is far from it
    lin = _reference(lambda x: K * x, (), g, 1000.0, SINE, n)
    assert np.max(np.abs(lin - ref)) > 20 * errs[-1]


def test_window_metric_converges_with_substeps():
    """The RMS tracking error (a reported metric) with backlash approaches the reference's
    as the sub-steps increase, within 1e-4 of it at 64."""
    g = _gains()
    b = 0.5e-3
    force, kinks = _deadband(b)
    scen = SINE
    ref = _reference(force, kinks, g, 1000.0, scen, 500)
    t = np.arange(500) / 1000.0
    k_win = 500 - int(round(1.0 / 3.0 * 1000))  # the last whole periods, as _window takes
    ref_rms = np.sqrt(np.mean((200 * np.sin(2 * np.pi * 3 * t) - ref)[k_win:] ** 2))
    rel = []
    for n_sub in (8, 32, 64):
        m, _ = ro.rollout(PLANT, g, scen, ro.Controller(1000.0, n_sub), limits=LINEAR,
                          drivetrain=ro.Drivetrain(b), keep_trajectory=True)
        rel.append(abs(float(m.rms_error_N[0]) - ref_rms) / ref_rms)
    assert rel[0] > rel[1] > rel[2]
    assert rel[2] < 1e-4


def test_zero_backlash_is_the_linear_rollout_exactly():
    """backlash 0: the same program (bytes); the piece path forced on with a zero-width
    deadband agrees with the linear path to rounding."""
    g = _gains()
    fr = ro.Friction(coulomb_N=10.0, stiction_N=20.0)
    sen = ro.Sensor(noise_std_N=1.0, quantization_N=2.5)
    ctl = ro.Controller(1000.0, 6, delay_samples=1)
    scen = sc.Step(300.0, horizon_s=0.2)
    base, tb = ro.rollout(PLANT, g, scen, ctl, fr, sen, seed=4, keep_trajectory=True)
    zero, tz = ro.rollout(PLANT, g, scen, ctl, fr, sen, seed=4, keep_trajectory=True,
                          drivetrain=ro.Drivetrain(0.0))
    for f in ("F_l", "F_m", "x_m", "v_m"):
        assert np.asarray(getattr(tb, f)).tobytes() == np.asarray(getattr(tz, f)).tobytes()
    for f in base.__dataclass_fields__:
        assert np.asarray(getattr(base, f)).tobytes() == np.asarray(getattr(zero, f)).tobytes()
    _, tf = ro.rollout(PLANT, g, scen, ctl, limits=LINEAR, keep_trajectory=True,
                       drivetrain=ro.Drivetrain(0.0, has_backlash=True))
    _, tl = ro.rollout(PLANT, g, scen, ctl, limits=LINEAR, keep_trajectory=True)
    np.testing.assert_allclose(np.asarray(tf.F_l[0]), np.asarray(tl.F_l[0]), rtol=1e-10,
                               atol=1e-9)


def test_backlash_reflection_to_the_output():
    # 12 arcmin at a gearbox output = 12/60 degree; through a 5 mm lead screw: 5 mm × 0.2/360.
    assert ro.backlash_at_output(12.0) == pytest.approx(math.radians(0.2), rel=1e-15)
    assert ro.backlash_at_output(12.0, 5e-3) == pytest.approx(5e-3 * 0.2 / 360, rel=1e-15)
    with pytest.raises(ValueError, match="backlash_m"):
        ro.Drivetrain(-1e-3)


def test_deadband_pieces_match_the_closed_form(rng):
    b = 1e-3
    seg = segments_of(np.float64(K), np.float64(b), None, np.float64)
    x = rng.uniform(-3e-3, 3e-3, 200)
    force, _ = _deadband(b)
    got = np.array([float(seg.force(np.float64(v))) for v in x])
    np.testing.assert_allclose(got, [force(v) for v in x], rtol=1e-12, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Nonlinear spring tables


def test_linear_table_reproduces_the_linear_rollout():
    """A table that is the line k_s δ (with friction, saturation, an imposed load motion):
    the piece path agrees with the linear rollout to rounding."""
    g = _gains()
    fr = ro.Friction(coulomb_N=10.0, stiction_N=20.0)
    ctl = ro.Controller(1000.0, 6, delay_samples=1)
    table = ro.Drivetrain(spring=SpringTable.linear(K, 0.01))
    for scen in (sc.Step(300.0, horizon_s=0.2), sc.LoadMotion(1e-3, 4.0, horizon_s=0.5)):
        m0, t0 = ro.rollout(PLANT, g, scen, ctl, fr, keep_trajectory=True)
        m1, t1 = ro.rollout(PLANT, g, scen, ctl, fr, keep_trajectory=True, drivetrain=table)
        np.testing.assert_allclose(np.asarray(t1.F_l[0]), np.asarray(t0.F_l[0]), rtol=1e-9,
                                   atol=1e-7)
        np.testing.assert_allclose(float(m1.rms_error_N[0]), float(m0.rms_error_N[0]),
                                   rtol=1e-9)


def _hardening():
    d = np.linspace(-3e-3, 3e-3, 25)
    return SpringTable(d, K * d * (1 + (d / 1e-3) ** 2))


def test_hardening_table_matches_solve_ivp():
    """A hardening spring (k_s (1 + (δ/1 mm)²) δ, 25 points, interpolated) under a 300 N step
    and a sine: against solve_ivp of the same interpolated characteristic with a restart at
    each breakpoint."""
    table = _hardening()
    force = table.force
    kinks = tuple(table.deflection_m)
    g = _gains()
    for scen in (sc.Step(300.0, horizon_s=0.3), sc.Sine(300.0, 4.0, horizon_s=0.3)):
        ref = _reference(lambda x: float(force(x)), kinks, g, 1000.0, scen, 300)
        errs, seen = [], []
        for n_sub in (8, 32):
            m, tr = ro.rollout(PLANT, g, scen, ro.Controller(1000.0, n_sub), limits=LINEAR,
                               drivetrain=ro.Drivetrain(spring=table), keep_trajectory=True)
            f_l = np.asarray(tr.F_l[0])
            errs.append(np.max(np.abs(f_l - ref)))
            # what the rollout returned, for the message (this once failed in a full-suite
            # run with F_l all zeros at both sub-steps, and never again)
            seen.append((n_sub, int(np.asarray(m.status)[0]), float(np.max(np.abs(f_l))),
                         f_l.shape))
        # Both are within 2e-7 of the amplitude already (the kinks are small slope changes);
        # finer sub-steps still move closer (the ratio is no longer clean this near the
        # reference's own error).
        assert errs[1] < errs[0], (type(scen).__name__, errs, seen)
        assert errs[1] < 1e-6 * 300.0
        # the hardening matters: the linear spring's response (the same reference with
        # k_s δ) is far from it
        lin = _reference(lambda x: K * x, (), g, 1000.0, scen, 300)
        assert np.max(np.abs(lin - ref)) > 100 * errs[1]


def test_table_with_backlash_is_the_shifted_table(rng):
    table = _hardening()
    b = 0.8e-3
    seg = segments_of(np.float64(K), np.float64(b), table, np.float64)
    x = rng.uniform(-5e-3, 5e-3, 300)

    def closed(v):  # F_b(δ) of sea_opt.spring_table's docstring
        if v >= b / 2:
            return table.force(v - b / 2)
        if v <= -b / 2:
            return table.force(v + b / 2)
        return table.force(0.0)

    got = np.array([float(seg.force(np.float64(v))) for v in x])
    np.testing.assert_allclose(got, [float(closed(v)) for v in x], rtol=1e-12, atol=1e-9)


def test_spring_table_validation_and_zero_point():
    t = SpringTable([-1e-3, 2e-3], [-100.0, 200.0])
    np.testing.assert_allclose(t.deflection_m, [-1e-3, 0.0, 2e-3])
    np.testing.assert_allclose(t.force_N, [-100.0, 0.0, 200.0], atol=1e-12)
    with pytest.raises(ValueError, match="non-decreasing"):
        SpringTable([0.0, 1e-3, 2e-3], [0.0, 5.0, 4.0])
    with pytest.raises(ValueError, match="strictly increasing"):
        SpringTable([0.0, 0.0, 2e-3], [0.0, 5.0, 6.0])


@pytest.mark.parametrize("content, needle", [
    ("deflection_m,force_N\n0,0\n0.001,10\n0.002,5\n", "row 4 (5.0) is below row 3"),
    ("deflection_m,force_N\n0,0\n0,10\n", "column 'deflection_m' must be strictly"),
    ("deflection_m,torque\n0,0\n0.001,10\n", "force_N"),
    ("deflection_m,force_N\n0,0\n0.001,abc\n", "row 3"),
])
def test_spring_table_csv_errors_name_file_row_column(tmp_path, content, needle):
    p = tmp_path / "spring.csv"
    p.write_text(content)
    with pytest.raises(UserError) as exc:
        read_spring_table_csv(p)
    assert "spring.csv" in str(exc.value) and needle in str(exc.value)


def test_simulate_with_spring_table_and_backlash(tmp_path):
    """`sea-opt simulate --spring-table --backlash-mm` runs the library's rollout with that
    drive train (and the [spring]/[transmission] tables of a design file do the same)."""
    from sea_opt.cli import main

    table = _hardening()
    csv = tmp_path / "spring.csv"
    csv.write_text("deflection_m,force_N\n" + "".join(
        f"{float(d)!r},{float(f)!r}\n" for d, f in zip(table.deflection_m, table.force_N,
                                                  strict=True)))
    g = _gains()
    out = tmp_path / "t.csv"
    flags = ["--m-m-kg", "128", "--b-m-N-s-per-m", "635", "--k-s-N-per-m", "315000",
             "--F-sat-N", "1350", "--V-sat-m-per-s", "0.25", "--K-p", repr(float(g.K_p[0])),
             "--K-d-s", repr(float(g.K_d[0])), "--scenario", "step", "--amplitude-N", "300",
             "--duration-s", "0.2", "--substeps", "8"]
    assert main(["simulate", *flags, "--spring-table", str(csv), "--backlash-mm", "0.4",
                 "--out", str(out), "--quiet"]) == 0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    _, tr = ro.rollout(PLANT, g, sc.Step(300.0, horizon_s=0.2), ro.Controller(1000.0, 8),
                       drivetrain=ro.Drivetrain(0.4e-3, read_spring_table_csv(csv)),
                       keep_trajectory=True)
    np.testing.assert_allclose(data[:, 4], np.asarray(tr.F_l[0]), rtol=1e-12, atol=1e-9)
    design = tmp_path / "d.toml"
    design.write_text("[plant]\nm_m_kg = 128.0\nb_m_N_s_per_m = 635.0\nk_s_N_per_m = 315000.0\n"
                      "F_sat_N = 1350.0\nV_sat_m_per_s = 0.25\n[gains]\n"
                      f"K_p = {float(g.K_p[0])!r}\nK_d_s = {float(g.K_d[0])!r}\n"
                      "[spring]\ntable = \"spring.csv\"\n[transmission]\nbacklash_mm = 0.4\n")
    out2 = tmp_path / "t2.csv"
    assert main(["simulate", "--design", str(design), *flags[14:], "--out", str(out2),
                 "--quiet"]) == 0
    assert out2.read_bytes() == out.read_bytes()
