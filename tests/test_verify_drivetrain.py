"""Backlash and a nonlinear spring table in a study's time-domain stage
(sea_opt.verify_drivetrain): the study path against `sea-opt simulate`, a dead zone's
describing function, the linear limits (zero backlash, a linear table); verdicts against
verify.substeps: tests/test_verify_drivetrain_verdict.py."""

import csv
import math

import numpy as np
import pytest

from sea_opt import verify
from sea_opt.cli import main
from sea_opt.study import load_config
from sea_opt.study import setup as study_setup

from .test_study_config import BASE, run_bad

# One pair, one k_s: the smallest study whose rollouts are those of one design.
ONE = BASE.replace("leads_mm = [2, 5]", "leads_mm = [5]").replace(
    "k_s_min_N_per_m = 1e4\nk_s_max_N_per_m = 1e7\nk_s_count = 8",
    "k_s_min_N_per_m = 1e5\nk_s_max_N_per_m = 1e5\nk_s_count = 1").replace(
    "omega_c_hz = [20, 35]", "omega_c_hz = [20]")
STEP = ("[verify]\nscenarios = [\"step\"]\nsample_rate_hz = 1000\nstep_horizon_s = 0.05\n"
        "motor_envelope = \"symmetric\"\nstiction_N = 5\ncoulomb_N = 3\n")


def setup_of(tmp_path, text, name="study.toml"):
    p = tmp_path / name
    p.write_text(text)
    return study_setup.setup(load_config(p), p)


def _columns(s):
    return verify.plant_columns(s, np.zeros(1, np.int64), s.space.k_s[:1], s.space.g1[:1],
                                s.space.g2[:1])


def test_study_backlash_rollout_equals_simulate(tmp_path):
    s = setup_of(tmp_path, ONE + STEP + "backlash_mm = 0.2\n")
    vs = s.verify
    cols = _columns(s)
    assert cols["backlash_SI"][0] == 0.2e-3
    _, _, trajs = verify.rollout_columns(vs, cols, np.zeros(1, np.uint32), keep_trajectory=True,
                                         dtype=np.float64, with_radius=False)
    out = tmp_path / "traj.csv"
    flags = {"--m-m-kg": cols["m_m"][0], "--b-m-N-s-per-m": cols["b_m"][0],
             "--k-s-N-per-m": cols["k_s"][0], "--F-sat-N": cols["F_sat"][0],
             "--V-sat-m-per-s": cols["V_sat"][0], "--K-p": cols["K_p"][0],
             "--K-d-s": cols["K_d"][0], "--stiction-N": 5.0, "--coulomb-N": 3.0,
             "--sample-rate-hz": 1000.0, "--substeps": vs.controller.substeps,
             "--amplitude-N": vs.step.amplitude_N, "--duration-s": vs.step.horizon_s,
             "--backlash-mm": 0.2}
    argv = ["simulate", "--scenario", "step", "--out", str(out), "--quiet"]
    for k, v in flags.items():
        argv += [k, repr(float(v)) if not isinstance(v, int) else str(v)]
    if math.isfinite(vs.spring_travel):
        argv += ["--spring-travel-m", repr(vs.spring_travel)]
    assert main(argv) == 0
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    f_sim = np.array([float(r["F_l"]) for r in rows])
    x_sim = np.array([float(r["x_m"]) for r in rows])
    f_study = trajs["step"].F_l[0]
    assert f_sim.size == f_study.size and np.ptp(f_sim) > 100.0  # a real step was followed
    # Same float64 arithmetic through two jitted programs (batched vs single): agreement to
    # rounding, a few ulps of the 300 N step (format_float writes repr: exact round trip).
    np.testing.assert_allclose(f_study, f_sim, rtol=0, atol=1e-9 * vs.step.amplitude_N)
    np.testing.assert_allclose(trajs["step"].x_m[0], x_sim, rtol=1e-12, atol=1e-15)


def _dead_zone_gain(k, half_gap, amplitude):
    """Describing function of a dead zone of half width d on a spring k, sine amplitude A:
    k [1 − (2/π)(asin(d/A) + (d/A)√(1 − (d/A)²))] (first harmonic over amplitude)."""
    r = half_gap / amplitude
    return k * (1.0 - 2.0 / math.pi * (math.asin(r) + r * math.sqrt(1.0 - r * r)))


@pytest.mark.parametrize("table", [False, True])
def test_impedance_with_backlash_is_the_dead_zone_describing_function(tmp_path, table):
    # The motor held by a stiction no spring force reaches (1e6 N): the spring's end sees
    # x_m − x_l = −A sin ωt exactly, so F_l is the dead zone of the spring itself and the
    # impedance metric (F_l's fundamental over A) is the describing function above. With a
    # linear table of slope 3e4 N/m the rollout's spring is the table's, not k_s = 1e5 N/m.
    k_table = 3e4
    text = ONE + ("[verify]\nscenarios = [\"impedance\"]\nsample_rate_hz = 1000\n"
                  "impedance_frequency_hz = 1\nimpedance_periods = 2\n"
                  "impedance_amplitude_mm = 1\nstiction_N = 1e6\nbacklash_mm = 0.8\n")
    if table:
        (tmp_path / "spring.csv").write_text(
            f"deflection_m,force_N\n-0.01,{-k_table * 0.01!r}\n0.01,{k_table * 0.01!r}\n")
        text += "spring_table = \"spring.csv\"\n"
    s = setup_of(tmp_path, text)
    cols = _columns(s)
    roll, radius, _ = verify.rollout_columns(s.verify, cols, np.zeros(1, np.uint32),
                                             dtype=np.float64)
    z = roll["impedance"]["amplitude_N"][0] / 1e-3
    k = k_table if table else cols["k_s"][0]
    # 1000 samples per period: the dead zone's harmonics alias into the projection at
    # order ~1/1000² of the force; 1e-5 relative covers it.
    np.testing.assert_allclose(z, _dead_zone_gain(k, 0.4e-3, 1e-3), rtol=1e-5)
    # The linear checks keep the plant's k_s: the spectral radius is that of the linear loop.
    s0 = setup_of(tmp_path, ONE + "[verify]\nscenarios = [\"impedance\"]\n", "plain.toml")
    np.testing.assert_array_equal(radius, verify.sampled_radius(s0.verify, _columns(s0)))


def test_zero_backlash_and_linear_table_reproduce_the_linear_spring(tmp_path):
    plain = setup_of(tmp_path, ONE + STEP, "plain.toml")
    zero = setup_of(tmp_path, ONE + STEP + "backlash_mm = 0\n", "zero.toml")
    assert zero.verify.drivetrain is None  # no deadband: the linear program itself
    k = float(plain.space.k_s[0])  # ballscrew from leads_mm: a rigid transmission, k_eff = k_s
    (tmp_path / "lin.csv").write_text(
        f"deflection_m,force_N\n-0.1,{-k * 0.1!r}\n0.1,{k * 0.1!r}\n")
    lin = setup_of(tmp_path, ONE + STEP + "spring_table = \"lin.csv\"\n", "lin.toml")

    def metrics(s):
        roll, _, _ = verify.rollout_columns(s.verify, _columns(s), np.zeros(1, np.uint32),
                                            dtype=np.float64, with_radius=False)
        return roll["step"]

    a, b, c = metrics(plain), metrics(zero), metrics(lin)
    for f in ("overshoot", "rise_time_s", "rms_error_N", "peak_motor_force_N"):
        assert a[f].tobytes() == b[f].tobytes()
        # The table's own piecewise path: the same map up to rounding (float64).
        np.testing.assert_allclose(c[f], a[f], rtol=1e-9)


def test_bad_backlash_and_table_keys_name_the_file_and_key(tmp_path, capsys):
    err = run_bad(tmp_path, capsys, BASE + "[verify]\nbacklash = \"catalog\"\n")
    assert "verify.backlash" in err and "backlash_mm" in err
    err = run_bad(tmp_path, capsys, BASE + "[verify]\nbacklash = \"catalog\"\nbacklash_mm = 1\n")
    assert "give one" in err
    err = run_bad(tmp_path, capsys, BASE + "[verify]\nbacklash_arcmin = 1\n")
    assert "verify.backlash_arcmin" in err
    err = run_bad(tmp_path, capsys, BASE + "[verify]\nspring_table = \"none.csv\"\n")
    assert "none.csv" in err
    (tmp_path / "bad.csv").write_text("deflection_m,force_N\n-0.01,-5\n0.01,-6\n")
    err = run_bad(tmp_path, capsys, BASE + "[verify]\nspring_table = \"bad.csv\"\n")
    assert "bad.csv" in err and "force_N" in err and "row 3" in err


ROTARY = """
[study]
name = "gearhead"
actuator = "rotary"
[parts]
motors = ["maxon-ec-i-40-100w-48v"]
[transmission]
gearboxes = {boxes}
efficiency_assumed = 0.75
[spring]
k_s_min_N_m_per_rad = 50
k_s_max_N_m_per_rad = 2e3
k_s_count = 2
[gains]
omega_c_hz = [5]
zeta_c = [0.7]
[requirements]
torque_required_N_m = 5
operational_bandwidth_hz = 2
[objectives]
names = ["actuator_mass", "large_force_bandwidth"]
[outputs]
plots = false
[verify]
backlash = "catalog"
"""


def test_catalog_backlash_is_each_gearboxs_column_at_its_output(tmp_path, capsys):
    from sea_opt import catalog
    from sea_opt.rollout import backlash_at_output

    boxes = ["maxon-gp42c-203115", "maxon-gp42c-203122"]
    s = setup_of(tmp_path, ROTARY.format(boxes=boxes))
    rows = catalog.load_gearboxes()
    want = [backlash_at_output(rows[b].ratings["backlash_arcmin"]) for b in boxes]
    assert want[0] != want[1]  # 48 and 60 arcmin in the catalog
    np.testing.assert_array_equal(s.verify.drivetrain.backlash_by_combo, want)
    ic = s.space.unravel(np.arange(s.space.size))[0]
    cols = verify.plant_columns(s, ic, s.space.k_s[np.zeros_like(ic)], s.space.g1[:1].repeat(
        ic.size), s.space.g2[:1].repeat(ic.size))
    np.testing.assert_array_equal(cols["backlash_SI"], np.asarray(want)[ic])
    # A Harmonic Drive unit prints no backlash: the key names it and the way out.
    err = run_bad(tmp_path, capsys, ROTARY.format(boxes=["harmonic-csg-25-80-2uh"]))
    assert "harmonic-csg-25-80-2uh" in err and "verify.backlash_arcmin" in err
