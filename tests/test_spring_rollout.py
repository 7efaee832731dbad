"""A [task] study with [verify] rolls out its designed springs (sea_opt.study.spring_rollout):
each row of nonlinear_spring_rollout.csv against the rollout engine run directly on the same
design (the linear spring as a plain k with backlash, the nonlinear one as the table read
back from nonlinear_spring.csv, in series with the gear)."""

import csv
import json
import re
from pathlib import Path

import numpy as np

from sea_opt import confirm, verify_drivetrain
from sea_opt import rollout as ro
from sea_opt.cli import main
from sea_opt.hardware import Plant
from sea_opt.model import Gains
from sea_opt.spring_table import SpringTable
from sea_opt.study import load_config
from sea_opt.study import setup as study_setup

ROOT = Path(__file__).resolve().parents[1]


def _tiny_ankle(tmp_path) -> Path:
    # The shipped ankle study cut to one pair, 12 k_s, 3 gain targets and the step only.
    t = (ROOT / "studies/ankle-prosthesis.toml").read_text()
    t = re.sub(r"motors = \[[^\]]*\]", 'motors = ["maxon-ec-i-52-634043-48v"]', t, flags=re.S)
    t = re.sub(r"gearboxes = \[[^\]]*\]", 'gearboxes = ["harmonic-csg-25-80-2uh"]', t,
               flags=re.S)
    t = t.replace("k_s_count = 60", "k_s_count = 12").replace("zeta_c = [0.7, 1.0]",
                                                              "zeta_c = [0.7]")
    t = t.replace('"data/gait/', f'"{ROOT}/studies/data/gait/')
    t = t.replace("backlash_arcmin = 1.0",
                  'backlash_arcmin = 1.0\nscenarios = ["step"]\nreference_runs = 2')
    t = t.replace("[outputs]\n", "[outputs]\nplots = false\n")
    p = tmp_path / "ankle.toml"
    p.write_text(t)
    return p


def test_designed_springs_roll_out_as_the_engine_does(tmp_path):
    p = _tiny_ankle(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    with (out / "nonlinear_spring_rollout.csv").open() as fh:
        rows = {r["spring"]: r for r in csv.DictReader(fh)}
    assert set(rows) == {"nonlinear", "linear"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task"]["nonlinear_spring_rollout"]["verdicts"] == {
        k: r["verdict"] for k, r in rows.items()}
    with (out / "nonlinear_spring.csv").open() as fh:
        knots = list(csv.DictReader(fh))
    tau = np.array([float(r["torque_N_m"]) for r in knots])

    s = study_setup.setup(load_config(p), p)
    vs = s.verify
    k_t = float(s.space.combo_arrays["k_t"][0])
    backlash = ro.backlash_at_output(1.0)  # the study's 1 arcmin at the gear output
    ctl, sensor = confirm.reference_settings(vs)
    a = s.space.combo_arrays
    for name, r in rows.items():
        assert float(r["backlash_rad"]) == backlash
        k_small = float(r["k_s_small_signal_N_m_per_rad"])
        k_plant = float(r["k_plant_N_m_per_rad"])
        # the plant of the gains and linear checks: the small-signal spring in series
        assert k_plant == k_small / (1.0 + k_small / k_t)
        plant = Plant(*(np.array([v], float) for v in (
            a["m_m"][0], a["b_m"][0], k_plant, a["F_sat"][0], a["V_sat"][0])))
        gains = Gains(np.array([float(r["K_p"])]), np.array([float(r["K_d_s"])]))
        if name == "linear":
            train = ro.Drivetrain(backlash_m=backlash)  # plain k_plant, its own deadband
        else:
            phi = np.array([float(x["deflection_nonlinear_rad"]) for x in knots])
            phi[tau == 0.0] = 0.0
            table = verify_drivetrain.series_table(SpringTable(phi, tau), k_t)
            train = ro.Drivetrain(backlash_m=backlash, spring=table)
        limits = ro.Limits(saturation=True, spring_travel_m=vs.spring_travel,
                           motor_envelope=vs.motor_envelope)
        m, _ = ro.rollout(plant, gains, vs.step, ctl, vs.friction, sensor, limits,
                          drivetrain=train)
        # No sensor noise or quantization: every confirmation run is this run. The linear
        # row went through the table path, the engine here through a plain k: equal to
        # rounding (1e-9); the nonlinear row through the same table: the same.
        for col, field in (("step_overshoot", "overshoot"),
                           ("step_rise_time_s", "rise_time_s"),
                           ("step_settling_time_s", "settling_time_s")):
            want = float(np.asarray(getattr(m, field))[0])
            got = float(r[col]) if r[col] else float("nan")
            if np.isnan(want):
                assert np.isnan(got)
            else:
                np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
        radius = float(np.asarray(ro.sampled_spectral_radius(plant, gains, ctl))[0])
        np.testing.assert_allclose(float(r["sampled_radius"]), radius, rtol=1e-12)
