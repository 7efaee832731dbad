"""[refine] in a design study: strict config keys, the merged pareto.csv, summary.json, and
the time-domain stage on refined designs."""

import csv
import json

import numpy as np
import pytest

from sea_opt import model, pareto, refine, sweep, verify, verify_trajectories
from sea_opt._types import TWO_PI
from sea_opt.cli import main
from sea_opt.hardware import Plant
from sea_opt.study import chosen as chosen_stage
from sea_opt.study import figures, load_config, merge
from sea_opt.study import setup as study_setup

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
    ("[refine]\nstart_gain_count = 1\n", "refine.start_gain_count"),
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
    from sea_opt.study.stage_keys import REFINE_KEYS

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
    # pair screen + grid + (rounds x steps + 1) per solved problem + 1 per interpolated
    # design; the study sets no pair-only limit, so the screen spends nothing and the start
    # grid is the study's
    assert rf["pair_screen_evaluations"] == 0 and rf["start_grid_candidates"] == 56
    assert rf["evaluations_per_problem"] == [11, 11, 1]
    assert rf["evaluations"] == 56 + sum(n * e for n, e in zip(
        rf["problems"], rf["evaluations_per_problem"], strict=True))
    assert rf["hypervolume_merged_front"] > rf["hypervolume_sweep_front"]
    # Refined rows: no grid index; design variables in user units reproduce the row's metrics
    # through sea_opt.model directly (eqs 7-8, 15-16, 19-20): k_s [N/m], omega_c [Hz].
    s = study_setup.setup(load_config(p), p)
    req = s.req
    F = np.array([[float(r[col["actuator_mass_kg"]]), -float(r[col["lfb_hz"]]),
                   float(r[col["impedance_max_N_per_m"]])] for r in rows])
    refined_rows = [r for r in rows if r[-1] == "refined"]
    for r in refined_rows:
        assert r[col["index"]] == ""
        assert r[col["status"]] == "ok"
        assert all(float(r[col[c]]) <= 0 for c in header if c.startswith("g_"))

    def column(name):
        return np.array([float(r[col[name]]) for r in refined_rows])

    k_s, wc_hz, z = column("k_s_N_per_m"), column("omega_c_hz"), column("zeta_c")
    assert np.all((1e4 <= k_s) & (k_s <= 1e7) & (20 <= wc_hz) & (wc_hz <= 35)
                  & (0.7 <= z) & (z <= 1.0))
    # every refined row at once: the closed forms are elementwise in the design
    plant = Plant(m_m=column("m_m_kg"), b_m=column("b_m_N_s_per_m"), k_s=k_s,
                  F_sat=column("F_sat_N"), V_sat=column("V_sat_m_per_s"))
    m = model.metrics(plant, model.gains_for(plant, TWO_PI * wc_hz, z), req)
    # same closed forms, same float64 inputs up to the CSV's round-trip repr: 1e-12
    np.testing.assert_allclose(np.asarray(m.lfb) / TWO_PI, column("lfb_hz"), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(m.impedance_max), column("impedance_max_N_per_m"),
                               rtol=1e-12)
    assert pareto.non_dominated(F).all()  # the merged front: no row dominates another


def test_refined_study_is_deterministic(study_run):
    _, d, _ = study_run
    assert (d / "a" / "pareto.csv").read_bytes() == (d / "b" / "pareto.csv").read_bytes()


def test_refine_off_by_default(tmp_path):
    # Without [refine]: no `source` column, and the chosen designs are grid designs, each
    # equal to its pareto.csv row.
    p = write(tmp_path, BASE)
    assert main(["run", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    header, rows = read(tmp_path / "out" / "pareto.csv")
    assert "source" not in header
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["refinement"].startswith("not run")
    assert summary["config"]["refine"]["enabled"] is False
    assert summary["front_size"] == len(rows)
    by_index = {r[0]: r for r in rows}
    for c in summary["chosen"]:
        assert set(c) == {"label", "index", "row"}  # no `source` key without [refine]
        assert isinstance(c["index"], int)
        assert c["row"] == dict(zip(header, by_index[str(c["index"])], strict=True))


def test_verify_designs_matches_the_grid_path(tmp_path):
    # Outside truth for the refined path of the time-domain stage: sea_opt.verify's own
    # rollouts of grid designs. The same designs given as (pair, values) must give the same
    # metrics. Noise and quantization off (the noise keys differ by construction), so the
    # screens and the float64 confirmations are identical computations: equality to rounding
    # (1e-6 relative).
    text = BASE + ("[verify]\nsample_rate_hz = 1000\nstep_horizon_s = 0.05\n"
                   "scenarios = [\"step\", \"stiction\"]\n")
    p = write(tmp_path, text)
    s = study_setup.setup(load_config(p), p)
    index = np.array([15, 39, 50], dtype=np.int64)
    cols = verify._plants(s, index)
    # Every scenario confirmed, as verify_designs confirms every refined design's.
    st = verify.screen_and_confirm(s.verify, cols, index.astype(np.uint32),
                                   front_rows=lambda G, met, ok: np.arange(len(ok)))
    G, met = st["G"], st["met"]
    combo, values = refine.grid_values(s.space, index)
    vr = merge.verify_designs(s, s.verify, combo, values)
    for k in ("step_overshoot", "step_settling_time_s", "static_error", "sampled_radius"):
        np.testing.assert_allclose(vr.metrics[k], met[k], rtol=1e-6)
    np.testing.assert_array_equal(vr.passed, np.all(G <= 0, axis=1))


# ---------------------------------------------------------------------------------------------
# The chosen designs, summary.json and the plots come from the merged front

VERIFY_FAST = ("[verify]\nsample_rate_hz = 1000\nstep_horizon_s = 0.05\nstiction_horizon_s = 0.05\n"
               "scenarios = [\"step\", \"stiction\"]\nreference_runs = 1\n"
               "quantization_N = 0.5\nnoise_std_N = 0.2\n")
"""A short [verify] stage with sensor noise on (so that the noise key matters): two
scenarios, one confirmation run per design (sea_opt.confirm), so the judged metric of a
design is that one run's."""

CHOSEN = (BASE.replace("plots = false", "plots = true")
          + REFINE.replace("densify = 4", "densify = 1") + VERIFY_FAST)


def objectives_of(header, rows):
    """pareto.csv's objective columns in minimization form (large-force bandwidth negated)."""
    col = {n: i for i, n in enumerate(header)}
    return np.array([[float(r[col["actuator_mass_kg"]]), -float(r[col["lfb_hz"]]),
                      float(r[col["impedance_max_N_per_m"]])] for r in rows])


@pytest.fixture(scope="module")
def chosen_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("refine-chosen")
    p = d / "study.toml"
    p.write_text(CHOSEN)
    codes = [main(["run", str(p), "--out", str(d / name), "--quiet"]) for name in ("a", "b")]
    assert codes == [0, 0]
    summary = json.loads((d / "a" / "summary.json").read_text())
    header, rows = read(d / "a" / "pareto.csv")
    return p, d, summary, header, rows


def test_chosen_knee_is_the_merged_fronts_knee(chosen_run):
    _, _, summary, header, rows = chosen_run
    F = objectives_of(header, rows)
    assert summary["front_size"] == len(rows)
    # Outside the code under test: normalize by the CSV's own extremes, nearest the origin.
    lo, hi = F.min(axis=0), F.max(axis=0)
    Z = (F - lo) / np.where(hi > lo, hi - lo, 1.0)
    knee = int(np.argmin(np.sqrt((Z ** 2).sum(axis=1))))
    chosen = {c["label"]: c for c in summary["chosen"]}
    assert chosen["knee"]["row"] == dict(zip([*header], rows[knee], strict=True))
    assert chosen["knee"]["source"] == rows[knee][-1]
    # best per objective: a row holding the front's extreme value of that objective
    for label, j in (("best actuator mass", 0), ("best large force bandwidth", 1),
                     ("best impedance max", 2)):
        if label in chosen:
            r = chosen[label]["row"]
            assert objectives_of(header, [[r[h] for h in header]])[0, j] == F[:, j].min()
    # The normalization recorded is the merged front's: the CSV's extremes. The objectives
    # are the kernel's values; lfb_hz is the same closed form divided by 2 pi on the host:
    # equal to a few ulps (1e-12 relative).
    np.testing.assert_allclose(summary["normalization"]["ideal"], lo, rtol=1e-12)
    np.testing.assert_allclose(summary["normalization"]["nadir"], hi, rtol=1e-12)
    # Hypervolume against pymoo's exact HV of the same normalized points, reference 1.1:
    # exact both, up to summation order (1e-9 relative).
    from pymoo.indicators.hv import HV

    assert summary["hypervolume"] == pytest.approx(HV(ref_point=np.full(3, 1.1))(Z), rel=1e-9)
    assert summary["hypervolume_method"] == "exact"
    rf = summary["refinement"]
    assert rf["front_size_merged"] == len(rows)
    assert "normalization_sweep_front" in rf and "not merged" not in rf["note"].lower()


def test_refined_chosen_row_reproduces_model(chosen_run):
    p, _, summary, header, rows = chosen_run
    refined = [c for c in summary["chosen"] if c["source"] == "refined"]
    assert refined, "this study's merged front picks at least one refined design"
    s = study_setup.setup(load_config(p), p)
    csv_rows = {tuple(r) for r in rows}
    for c in summary["chosen"]:
        row = c["row"]
        assert tuple(row[h] for h in header) in csv_rows  # the entry is a pareto.csv row
        if c["source"] == "grid":
            assert isinstance(c["index"], int) and row["index"] == str(c["index"])
            continue
        assert c["index"] is None and row["index"] == "" and row["source"] == "refined"
        k_s, wc_hz, z = (float(row[k]) for k in ("k_s_N_per_m", "omega_c_hz", "zeta_c"))
        plant = Plant(m_m=float(row["m_m_kg"]), b_m=float(row["b_m_N_s_per_m"]), k_s=k_s,
                      F_sat=float(row["F_sat_N"]), V_sat=float(row["V_sat_m_per_s"]))
        m = model.metrics(plant, model.gains_for(plant, TWO_PI * wc_hz, z), s.req)
        # same closed forms, same float64 inputs up to the CSV's round-trip repr: 1e-12
        for key, value in (("lfb_hz", float(m.lfb) / TWO_PI),
                           ("cl_bandwidth_hz", float(m.cl_bandwidth) / TWO_PI),
                           ("impedance_max_N_per_m", float(m.impedance_max)),
                           ("stiction_error_N", float(m.stiction_error))):
            assert value == pytest.approx(float(row[key]), rel=1e-12), key
        assert row["status"] == "ok" and row["rollout_verdict"].startswith("pass")


def test_chosen_plots_exist_and_run_is_deterministic(chosen_run):
    _, d, summary, _, _ = chosen_run
    want = {"pareto.png", "ks_intervals.png", "bode.png", "lfb.png", "verify_responses.png"}
    assert want <= set(summary["plots"])
    names = sorted(f.name for f in (d / "a").iterdir())
    assert names == sorted(f.name for f in (d / "b").iterdir())
    for name in names:
        a, b = (d / "a" / name).read_bytes(), (d / "b" / name).read_bytes()
        if name == "summary.json":  # timings differ between runs; nothing else may
            ja, jb = json.loads(a), json.loads(b)
            for j in (ja, jb):
                for block in (j, j["refinement"], j["time_domain"]):
                    block.pop("timings")
            assert ja == jb
        else:
            assert a == b, name
        if name.endswith(".png"):
            assert a[:8] == b"\x89PNG\r\n\x1a\n" and len(a) > 10_000


def test_refined_chosen_trajectory_is_the_one_judged(tmp_path):
    # The drawn rollout of an off-grid chosen design must use the noise key its verdict was
    # computed with: the rollout metrics of the trajectory run equal the judged ones (same
    # float32 computation in another batch size: 1e-6 relative), and another key (sensor
    # noise on) gives another run.
    # One confirmation run per design (VERIFY_FAST), so the judged metric is that run's.
    p = write(tmp_path, CHOSEN)
    s = study_setup.setup(load_config(p), p)
    res = sweep.run_sweep(s, collect_feasible=s.verify.max_candidates)
    vr = verify.verify(s, s.verify, res.feasible_index, res.front_index)
    front_index, front_f = verify.verified_front(s, vr)
    rr = merge.for_study(s, front_index, front_f, vr)
    assert rr.verified.noise_keys.size == rr.combo.size
    assert np.all(rr.verified.noise_keys >= s.space.size)  # keys no grid design uses
    chosen = chosen_stage.chosen_designs(s, rr.front_f, rr.grid_index, rr.combo, rr.values)
    shown = figures._shown_designs(s, vr, chosen, rr)
    off = [q for q, d in enumerate(shown) if d.index < 0]
    assert off
    keys = np.array([shown[q].key for q in off], dtype=np.uint32)
    combo = np.array([shown[q].combo for q in off])
    values = np.array([shown[q].values for q in off])
    judged = chosen.refined_row[off]
    traj = verify_trajectories.design_trajectories(s, s.verify, combo, values, keys)
    got = traj["rollout_metrics"]["stiction"]["max_error_N"]
    np.testing.assert_allclose(got, rr.verified.metrics["static_error"][judged], rtol=1e-6)
    other = verify_trajectories.design_trajectories(s, s.verify, combo, values, keys + 1)
    assert not np.allclose(other["rollout_metrics"]["stiction"]["max_error_N"], got,
                           rtol=1e-6)
    # and the grid entry point is the (pair, values) one at the grid's values and keys
    gi = front_index[:2]
    a = verify_trajectories.trajectories(s, s.verify, gi)
    c, v = chosen_stage.grid_design_values(s.space, gi)
    b = verify_trajectories.design_trajectories(s, s.verify, c, v, gi.astype(np.uint32))
    np.testing.assert_array_equal(a["step"]["F_l"], b["step"]["F_l"])


def test_design_curves_grid_wrapper_matches_pair_values(study_run):
    # design_curves(index) is design_curves_at(pair, values) at the grid's values, and both
    # agree with python-control's frequency response of eq 5 (outside truth; same rational
    # function evaluated two ways: 1e-9 relative).
    import control

    p, _, _ = study_run
    s = study_setup.setup(load_config(p), p)
    index = np.array([3, 17, 40], dtype=np.int64)
    freq = np.geomspace(0.1, 1000.0, 50)
    a = chosen_stage.design_curves(s, index, freq)
    c, v = chosen_stage.grid_design_values(s.space, index)
    b = chosen_stage.design_curves_at(s, c, v, freq)
    for k in ("gcl", "impedance", "lfb_force"):
        np.testing.assert_array_equal(a[k], b[k])
    arr = s.space.combo_arrays
    for q in range(index.size):
        plant = Plant(m_m=arr["m_m"][c[q]], b_m=arr["b_m"][c[q]], k_s=v[q, 0],
                      F_sat=arr["F_sat"][c[q]], V_sat=arr["V_sat"][c[q]])
        g = model.gains_for(plant, v[q, 1], v[q, 2])
        m_m, b_m, k_s = float(plant.m_m), float(plant.b_m), float(plant.k_s)
        K_p, K_d = float(g.K_p), float(g.K_d)
        # eq 3 with unity feed-forward: F_l/F_d = k_s(K_p+1 + K_d s)/(m s² + (b + k_s K_d)s
        # + k_s(K_p+1))
        tf = control.tf([k_s * K_d, k_s * (K_p + 1)], [m_m, b_m + k_s * K_d, k_s * (K_p + 1)])
        mag = np.abs(tf(1j * TWO_PI * freq))
        np.testing.assert_allclose(b["gcl"][q], mag, rtol=1e-9)


def test_chosen_from_merged_front_with_a_gain_grid(tmp_path):
    # K_p / K_d on a grid: the refined values are (k_s, K_p, K_d); a refined chosen design's
    # summary row reproduces its metrics through sea_opt.model with those gains (1e-12: the
    # same closed forms on the CSV's round-trip floats).
    text = BASE.replace("omega_c_hz = [20, 35]\nzeta_c = [0.7, 1.0]",
                        'mode = "grid"\nK_p = [2, 10, 30]\nK_d_s = [0.0005, 0.002]') + REFINE
    p = write(tmp_path, text)
    assert main(["run", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    header, rows = read(tmp_path / "out" / "pareto.csv")
    assert summary["front_size"] == len(rows)
    s = study_setup.setup(load_config(p), p)
    sources = {c["source"] for c in summary["chosen"]}
    assert "refined" in sources
    for c in summary["chosen"]:
        row = c["row"]
        assert [row[h] for h in header] in rows
        plant = Plant(m_m=float(row["m_m_kg"]), b_m=float(row["b_m_N_s_per_m"]),
                      k_s=float(row["k_s_N_per_m"]), F_sat=float(row["F_sat_N"]),
                      V_sat=float(row["V_sat_m_per_s"]))
        gains = model.Gains(K_p=float(row["K_p_grid"]), K_d=float(row["K_d_s_grid"]))
        m = model.metrics(plant, gains, s.req)
        assert float(m.lfb) / TWO_PI == pytest.approx(float(row["lfb_hz"]), rel=1e-12)
        assert float(m.impedance_max) == pytest.approx(float(row["impedance_max_N_per_m"]),
                                                       rel=1e-12)


def test_refined_time_domain_rejections_are_counted(chosen_run):
    # The summary's rejection counts of refined designs: the total, and per reason, each
    # design counted once per margin it fails (a design can fail several). The study has
    # [controller] unset, but a hint is only given when every refined design failed.
    _, _, summary, _, _ = chosen_run
    rf = summary["refinement"]
    rejected = rf["refined_rejected_by_time_domain"]
    by = rf["refined_rejected_by_reason"]
    assert isinstance(rejected, int) and isinstance(by, dict)
    assert all(n.startswith("rollout_") and 0 < c <= rejected for n, c in by.items())
    assert (sum(by.values()) >= rejected) and (rejected == 0) == (not by)
    assert rf["refined_on_closed_form_front"] >= rejected
    everything_failed = rejected == rf["refined_on_closed_form_front"] > 0
    assert (rf["hint"] is not None) == (everything_failed
                                        and by.get("rollout_sampled_stability", 0) > rejected // 2)
    assert rf["dropped_on_recheck"] == 0  # same arithmetic in both kernels for this study


def test_rejected_refined_designs_are_listed(chosen_run):
    # time_domain_rejected.csv with [refine]: pareto.csv's columns (source included), the
    # refined designs the time domain rejected after the grid's, as many as the summary
    # counts, each failing by its own margins (per reason as counted), none in pareto.csv.
    _, d, summary, header, rows = chosen_run
    rf = summary["refinement"]
    got_header, rejected = read(d / "a" / "time_domain_rejected.csv")
    assert got_header == header
    col = {n: i for i, n in enumerate(header)}
    refined = [r for r in rejected if r[-1] == "refined"]
    assert rejected == sorted(rejected, key=lambda r: r[-1] == "refined")  # grid rows first
    assert len(refined) == rf["refined_rejected_by_time_domain"] > 0
    for name, count in rf["refined_rejected_by_reason"].items():
        assert sum(float(r[col[f"g_{name}"]]) > 0 for r in refined) == count
    assert all(r[col["rollout_verdict"]].startswith("fail") and r[col["index"]] == ""
               for r in refined)
    design = [col[n] for n in ("motor", "transmission", "k_s_N_per_m", "omega_c_hz", "zeta_c")]
    on_front = {tuple(r[j] for j in design) for r in rows}
    assert not any(tuple(r[j] for j in design) in on_front for r in refined)
