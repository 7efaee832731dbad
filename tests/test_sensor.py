"""One sensor for every stage ([sensor]): config errors, the per-design force quantum of a
deflection sensor (k_s × step) in the rollouts, and the closed-form dynamic range from it."""

import csv

import numpy as np
import pytest

from sea_opt import rollout as R
from sea_opt import scenarios as S
from sea_opt.cli import main
from sea_opt.hardware import Plant
from sea_opt.model import Gains

from .test_study_config import BASE, run_bad


@pytest.mark.parametrize("section,needle", [
    ("[sensor]\nkind = \"strain\"\n", "sensor.kind"),
    ("[sensor]\nresolution_mm = -1\n", "sensor.resolution_mm"),
    ("[sensor]\nkind = \"load_cell\"\nresolution_mm = 0.01\n", "sensor.resolution_mm"),
    ("[sensor]\nforce_resolution_N = 1\n", "sensor.force_resolution_N"),
    ("[sensor]\nresolution_mm = 0.01\n[verify]\nquantization_N = 2.5\n",
     "verify.quantization_N"),
])
def test_bad_sensor_keys_name_the_key(tmp_path, capsys, section, needle):
    err = run_bad(tmp_path, capsys, BASE + section)
    assert needle in err and "study.toml" in err


def test_sensor_and_legacy_resolution_clash(tmp_path, capsys):
    text = BASE.replace("operational_bandwidth_hz = 5",
                        "operational_bandwidth_hz = 5\nsensor_resolution_mm = 0.01")
    err = run_bad(tmp_path, capsys, text + "[sensor]\nresolution_mm = 0.01\n")
    assert "requirements.sensor_resolution_mm" in err


def test_deflection_sensor_quantum_is_k_s_times_its_step():
    """Two springs, one 1 µm deflection sensor: every reading is a whole multiple of that
    design's own quantum k_s × 1 µm (hand arithmetic: 3 N and 30 N)."""
    k = np.array([3e6, 3e7])
    p = Plant(m_m=np.full(2, 20.0), b_m=np.full(2, 100.0), k_s=k, F_sat=np.full(2, 2000.0),
              V_sat=np.full(2, 1.0))
    g = Gains(K_p=np.full(2, 2.0), K_d=np.full(2, 0.0))
    _, tr = R.rollout(p, g, S.Step(amplitude_N=200.0, horizon_s=0.05),
                      R.Controller(sample_rate_hz=2000.0, substeps=2),
                      sensor=R.Sensor(deflection_resolution_m=1e-6), keep_trajectory=True)
    meas = np.asarray(tr.F_l_meas)
    for j, quantum in enumerate((3.0, 30.0)):
        steps = meas[j] / quantum
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
        assert len(np.unique(np.round(steps))) > 3  # it did move through several steps


def test_one_sensor_sets_the_dynamic_range(tmp_path):
    """pareto.csv's dynamic range is F_sat over the sensor's force resolution: k_s × step for
    a deflection sensor, the load cell's own step otherwise."""
    for section, res in (("[sensor]\nresolution_mm = 0.01\n", lambda k: k * 1e-5),
                         ("[sensor]\nkind = \"load_cell\"\nforce_resolution_N = 4\n",
                          lambda k: 4.0)):
        p = tmp_path / "study.toml"
        p.write_text(BASE + section)
        out = tmp_path / ("o" + str(len(section)))
        assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
        with open(out / "pareto.csv") as fh:
            rows = list(csv.DictReader(fh))
        assert rows
        for r in rows:
            expect = float(r["F_sat_N"]) / res(float(r["k_s_N_per_m"]))
            assert float(r["dynamic_range"]) == pytest.approx(expect, rel=1e-12)
