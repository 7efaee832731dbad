"""[parts] peak_current_A: the amplifier's current limit caps the motor torque behind F_sat."""

import numpy as np
import pytest

from sea_opt import sweep
from sea_opt.study import load_config
from sea_opt.study import setup as study_setup

from .test_study_config import BASE, run_bad, write

MOTOR = "maxon-ec-i-52-634043-48v"  # K_t 115 mN m/A, stall 22900 mN m, nominal 622 mN m
TEXT = BASE.replace('motors = ["kollmorgen-tbm-6025-a"]', f'motors = ["{MOTOR}"]')


def setup(tmp_path, text=TEXT, *overrides):
    p = write(tmp_path, text)
    return study_setup.setup(load_config(p, list(overrides)), p)


def test_cap_sets_f_sat_to_kt_times_current(tmp_path):
    free = setup(tmp_path)
    capped = setup(tmp_path, TEXT, "parts.peak_current_A=15")
    for a, b in zip(free.space.combos, capped.space.combos, strict=True):
        # Outside truth, the closed form F_sat = eta 2pi/lead T: with the same screw and
        # efficiency F_sat scales with the torque, so F_sat(capped) / F_sat(free) must be
        # K_t I_peak / T_stall = 0.115 * 15 / 22.9. Only float rounding separates them.
        assert b.F_sat / a.F_sat == pytest.approx(0.115 * 15 / 22.9, rel=1e-12)
        eta_n = a.F_sat / 22.9  # eta 2pi/lead of this screw [1/m]
        assert b.F_sat == pytest.approx(eta_n * 0.115 * 15, rel=1e-12)
        # The current limit touches torque only: inertia, friction and speed are unchanged.
        assert (b.m_m, b.b_m, b.V_sat) == (a.m_m, a.b_m, a.V_sat)
    m = capped.motors[MOTOR]
    assert m.motor.peak_torque_N_m == pytest.approx(1.725, rel=1e-12)
    assert m.motor.continuous_torque_N_m == pytest.approx(0.622, rel=1e-12)  # below the cap
    assert "15.0 A" in m.peak_torque_basis


def test_cap_below_continuous_torque_caps_it_too(tmp_path):
    # 1 A x 0.115 N m/A = 0.115 N m < the 0.622 N m nominal torque: the amplifier cannot
    # deliver the nominal torque either, so the continuous figure is capped with it.
    m = setup(tmp_path, TEXT, "parts.peak_current_A=1").motors[MOTOR].motor
    assert m.peak_torque_N_m == pytest.approx(0.115, rel=1e-12)
    assert m.continuous_torque_N_m == pytest.approx(0.115, rel=1e-12)


def test_cap_that_does_not_bind_changes_nothing_but_the_hash(tmp_path):
    free = setup(tmp_path)
    loose = setup(tmp_path, TEXT, "parts.peak_current_A=1000")  # 115 N m >> 22.9 N m stall
    assert free.space.combos == loose.space.combos
    assert free.motors[MOTOR] == loose.motors[MOTOR]
    h_free = sweep.design_space_hash(free.space)
    assert sweep.design_space_hash(loose.space, None) == h_free
    # The results record the limit even where it binds nowhere.
    assert sweep.design_space_hash(loose.space, 1000.0) != h_free
    assert sweep.design_space_hash(loose.space, 1000.0) != sweep.design_space_hash(
        loose.space, 999.0)


def test_summary_hash_records_the_current(tmp_path):
    a = setup(tmp_path, TEXT, "parts.peak_current_A=15")
    b = setup(tmp_path, TEXT, "parts.peak_current_A=16")
    assert not np.isclose(a.space.combos[0].F_sat, b.space.combos[0].F_sat)
    assert sweep.design_space_hash(a.space, 15.0) != sweep.design_space_hash(b.space, 16.0)


@pytest.mark.parametrize("value", ["0", "-3", '"ten"', "true", "nan"])
def test_bad_peak_current_names_key_and_file(tmp_path, capsys, value):
    text = TEXT.replace(f'motors = ["{MOTOR}"]',
                        f'motors = ["{MOTOR}"]\npeak_current_A = {value}')
    err = run_bad(tmp_path, capsys, text)
    assert "parts.peak_current_A" in err and "study.toml" in err
    assert "positive number" in err
