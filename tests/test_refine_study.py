"""[refine] in a design study: strict config keys, the merged pareto.csv, summary.json, and
the time-domain stage on refined designs."""

import csv
import json

import numpy as np
import pytest

from sea_opt import model, pareto, refine, sweep, verify
from sea_opt._types import TWO_PI
from sea_opt.cli import main
from sea_opt.hardware import Plant
from sea_opt.study import load_config

from .test_refine import TEXT

BASE = (TEXT.replace('name = "refine-tiny"', 'name = "refine-study"')
        .replace('names = ["large_force_bandwidth", "impedance_max"]',
                 'names = ["actuator_mass", "large_force_bandwidth", "impedance_max"]'))
"""test_refine's one-motor, two-lead study with mass as a third objective."""

REFINE = "[refine]\nenabled = true\nscalarizations = 8\nfocus_scalarizations = 16\ndensify = 4\n"


def write(tmp_path, text):
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("section,needle", [
    ("[refine]\nenabled = true\nsteps_per_round = 3\n", "refine.steps_per_round"),  # unknown
    ("[refine]\nenabled = \"yes\"\n", "refine.enabled"),                              # type
    ("[refine]\nsteps = 2.5\n", "refine.steps"),                                      # type
    ("[refine]\nscalarizations = 0\n", "refine.scalarizations"),                      # value
    ("[refine]\nfocus_scalarizations = -1\n", "refine.focus_scalarizations"),
    ("[refine]\npenalty_growth = 0.5\n", "refine.penalty_growth"),
    ("[refine]\nlearning_rate = -0.1\n", "refine.learning_rate"),
    ("[refine]\ntemperature = 0\n", "refine.temperature"),
    ("[refine]\ndensify = true\n", "refine.densify"),
    ("[refine]\nrounds = \"3\"\n", "refine.rounds"),
    ("[refine]\nstart_k_s_count = 1\n", "refine.start_k_s_count"),
])
def test_bad_refine_key_names_key_and_file(tmp_path, capsys, section, needle):
    p = write(tmp_path, BASE + section)
    out = tmp_path / "out"
    code = main(["run", str(p), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err and str(p) in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_bad_refine_override_flag(tmp_path, capsys):
    p = write(tmp_path, BASE)
    out = tmp_path / "out"
    code = main(["run", str(p), "--out", str(out), "--quiet", "--set", "refine.steps=0"])
    err = capsys.readouterr().err
    assert code == 2 and "refine.steps" in err and not out.exists()


def test_defaults_match_refine_settings():
    # The config keys are RefineSettings' fields with the same defaults (one source of truth
    # for the numbers, two for the schema: this keeps them together).
    from sea_opt.sweep_config import REFINE_KEYS

    want = {k: getattr(refine.RefineSettings(), k)
            for k in refine.RefineSettings.__dataclass_fields__}
    got = {k: v.default for k, v in REFINE_KEYS.items() if k != "enabled"}
    assert got == want
    assert REFINE_KEYS["enabled"].default is False


def read(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def study_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("refine-study")
    p = d / "study.toml"
    p.write_text(BASE + REFINE)
    codes = [main(["run", str(p), "--out", str(d / name), "--quiet"]) for name in ("a", "b")]
    return p, d, codes


def test_merged_pareto_csv(study_run):
    p, d, codes = study_run
    assert codes == [0, 0]
    header, rows = read(d / "a" / "pareto.csv")
    assert header[-1] == "source"
    src = [r[-1] for r in rows]
    assert set(src) <= {"grid", "refined"} and src.count("refined") > 0
    col = {n: i for i, n in enumerate(header)}
    summary = json.loads((d / "a" / "summary.json").read_text())
    rf = summary["refinement"]
    assert rf["front_refined_rows"] == src.count("refined")
    assert rf["front_grid_rows"] == src.count("grid")
    # pair screen (one per pair) + grid + (rounds x steps + 1) per solved problem + 1 per
    # interpolated design; both pairs pass the screen, so the start grid is the study's
    assert rf["pair_screen_evaluations"] == 2 and rf["start_grid_candidates"] == 56
    assert rf["evaluations_per_problem"] == [11, 11, 1]
    assert rf["evaluations"] == 2 + 56 + sum(n * e for n, e in zip(
        rf["problems"], rf["evaluations_per_problem"], strict=True))
    assert rf["hypervolume_merged_front"] > rf["hypervolume_sweep_front"]
    # Refined rows: no grid index; design variables in user units reproduce the row's metrics
    # through sea_opt.model directly (eqs 7-8, 15-16, 19-20): k_s [N/m], omega_c [Hz].
    s = sweep.setup(load_config(p), p)
    req = s.req
    F = []
    for r in rows:
        F.append([float(r[col["actuator_mass_kg"]]), -float(r[col["lfb_hz"]]),
                  float(r[col["impedance_max_N_per_m"]])])
        if r[-1] != "refined":
            continue
        assert r[col["index"]] == ""
        k_s, wc_hz, z = (float(r[col[c]]) for c in ("k_s_N_per_m", "omega_c_hz", "zeta_c"))
        assert 1e4 <= k_s <= 1e7 and 20 <= wc_hz <= 35 and 0.7 <= z <= 1.0
        plant = Plant(m_m=float(r[col["m_m_kg"]]), b_m=float(r[col["b_m_N_s_per_m"]]), k_s=k_s,
                      F_sat=float(r[col["F_sat_N"]]), V_sat=float(r[col["V_sat_m_per_s"]]))
        gains = model.gains_for(plant, TWO_PI * wc_hz, z)
        m = model.metrics(plant, gains, req)
        # same closed forms, same float64 inputs up to the CSV's round-trip repr: 1e-12
        assert float(m.lfb) / TWO_PI == pytest.approx(float(r[col["lfb_hz"]]), rel=1e-12)
        assert float(m.impedance_max) == pytest.approx(float(r[col["impedance_max_N_per_m"]]),
                                                       rel=1e-12)
        assert r[col["status"]] == "ok"
        assert all(float(r[col[c]]) <= 0 for c in header if c.startswith("g_"))
    F = np.array(F)
    assert pareto.non_dominated(F).all()  # the merged front: no row dominates another


def test_refined_study_is_deterministic(study_run):
    _, d, _ = study_run
    assert (d / "a" / "pareto.csv").read_bytes() == (d / "b" / "pareto.csv").read_bytes()


def test_refine_off_by_default(tmp_path):
    p = write(tmp_path, BASE)
    assert main(["run", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    header, _ = read(tmp_path / "out" / "pareto.csv")
    assert "source" not in header
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["refinement"].startswith("not run")
    assert summary["config"]["refine"]["enabled"] is False


def test_verify_designs_matches_the_grid_path(tmp_path):
    # Outside truth for the refined path of the time-domain stage: sea_opt.verify's own
    # rollouts of grid designs. The same designs given as (pair, values) must give the same
    # metrics. Noise off (the noise keys differ by construction), so the runs are identical
    # computations: equality to float32 rounding (1e-6 relative).
    text = BASE + ("[verify]\nsample_rate_hz = 1000\nstep_horizon_s = 0.05\n"
                   "scenarios = [\"step\", \"stiction\"]\n")
    p = write(tmp_path, text)
    s = sweep.setup(load_config(p), p)
    index = np.array([15, 39, 50], dtype=np.int64)
    roll, radius, cols, _ = verify.run_rollouts(s, s.verify, index)
    G, met = verify.margins_and_metrics(s.verify, roll, radius, cols)
    combo, values = refine.grid_values(s.space, index)
    vr = refine.verify_designs(s, s.verify, combo, values)
    for k in ("step_overshoot", "step_settling_time_s", "static_error", "sampled_radius"):
        np.testing.assert_allclose(vr.metrics[k], met[k], rtol=1e-6)
    np.testing.assert_array_equal(vr.passed, np.all(G <= 0, axis=1))
