"""Transmission ratings as named constraints, series compliance, the motor envelope from the
bus, and the catalog rows behind them."""

import math

import numpy as np
import pytest

from sea_opt import catalog, space, sweep, transmission
from sea_opt.cli import main
from sea_opt.hardware import Motor, motor_envelope, voltage_limited_torque_N_m
from sea_opt.study import load_config
from sea_opt.study import setup as study_setup

from .test_study_config import BASE

GEAR_COLUMNS = ",".join(catalog.GEARBOX_COLUMNS + catalog.GEARBOX_OPTIONAL_COLUMNS)

ROTARY = """
[study]
name = "ratings"
actuator = "rotary"
[parts]
motors = ["kollmorgen-tbm-6025-a"]
[transmission]
gearboxes = {boxes}
gearboxes_csv = "boxes.csv"
[spring]
k_s_min_N_m_per_rad = 100
k_s_max_N_m_per_rad = 1e4
k_s_count = 3
[gains]
omega_c_hz = [5]
zeta_c = [0.7]
[requirements]
torque_required_N_m = 10
operational_bandwidth_hz = 1
peak_torque_N_m = 40
rms_torque_N_m = 15
task_speed_rad_per_s = 2
average_speed_rad_per_s = 1
[objectives]
names = ["actuator_mass", "large_force_bandwidth"]
[outputs]
plots = false
"""


def _gear_row(name, rep, mom, avg, n_max, n_avg):
    # ratio 50, 80 g cm2, 500 g, efficiency 0.8; TBM 6025-A: F_sat = 0.8 x 2.56 x 50 = 102.4 N m.
    row = dict.fromkeys(GEAR_COLUMNS.split(","), "")
    row.update(name=name, manufacturer="test", part_number=name, ratio="50",
               input_inertia_g_cm2="80", mass_g="500", efficiency="0.8",
               repeated_peak_torque_N_m=str(rep), momentary_peak_torque_N_m=str(mom),
               average_torque_limit_N_m=str(avg), max_input_speed_rpm=str(n_max),
               average_input_speed_limit_rpm=str(n_avg), source="constructed for the test")
    return ",".join(row.values())


def _margins_by_combo(s):
    _, g, status = sweep.evaluate_indices(s, np.arange(s.space.size))
    ic = s.space.unravel(np.arange(s.space.size))[0]
    names = s.constraint_names
    return {n: {s.space.combos[c].transmission for c in np.unique(ic[g[:, j] > 0])}
            for j, n in enumerate(names)}, g, names


def test_each_gear_rating_rejects_only_the_design_that_violates_it(tmp_path):
    # Task: peak 40 N m, RMS 15 N m, 2 rad/s peak (955 rpm at the input of a 50:1 gear) and
    # 1 rad/s mean (477 rpm); the motor can push F_sat = 102.4 N m. Each constructed gear
    # breaks exactly one rating; "ok" breaks none.
    rows = [_gear_row("ok", 100, 200, 50, 5000, 3000),
            _gear_row("rep", 30, 200, 50, 5000, 3000),     # repeated peak 30 < 40
            _gear_row("mom", 80, 90, 50, 5000, 3000),      # momentary 90 < 102.4
            _gear_row("avg", 100, 200, 10, 5000, 3000),    # average 10 < 15
            _gear_row("spd", 100, 200, 50, 900, 3000),     # 900 rpm < 955 rpm
            _gear_row("aspd", 100, 200, 50, 5000, 400)]    # 400 rpm < 477 rpm
    (tmp_path / "boxes.csv").write_text(GEAR_COLUMNS + "\n" + "\n".join(rows) + "\n")
    names = ["ok", "rep", "mom", "avg", "spd", "aspd"]
    p = tmp_path / "study.toml"
    p.write_text(ROTARY.format(boxes=str(names).replace("'", '"')))
    s = study_setup.setup(load_config(p), p)
    failing, g, cnames = _margins_by_combo(s)
    expected = {"transmission_repeated_peak": {"rep"}, "transmission_momentary_peak": {"mom"},
                "transmission_average_load": {"avg"}, "transmission_input_speed": {"spd"},
                "transmission_average_speed": {"aspd"}}
    for name, boxes in expected.items():
        assert failing[name] == boxes, name
    # Hand values of two margins: 40/30 - 1 and F_sat/90 - 1 with F_sat = 0.8 x 2.56 x 50.
    j = cnames.index("transmission_repeated_peak")
    assert g[s.space.size // 6 * 1, j] == pytest.approx(40 / 30 - 1, rel=1e-12)
    j = cnames.index("transmission_momentary_peak")
    assert g[s.space.size // 6 * 2, j] == pytest.approx(0.8 * 2.56 * 50 / 90 - 1, rel=1e-12)


SCREW = BASE.replace("leads_mm = [2, 5]", 'ballscrews = {screws}\nballscrews_csv = "screws.csv"'
                     ).replace("screw_diameter_mm = 12\n", "").replace(
    "operational_bandwidth_hz = 5", """operational_bandwidth_hz = 5
peak_force_N = 1000
task_speed_m_per_s = 0.1
average_speed_m_per_s = 0.05
life_h = 1000
life_mean_force_N = 500""")


def _screw_row(name, dk, ca, c0a, dn):
    # lead 5 mm, 12 mm nominal, 100 g nut; efficiencies blank (the study's 0.9 forward).
    row = dict.fromkeys(catalog.BALLSCREW_COLUMNS, "")
    row.update(name=name, manufacturer="test", part_number=name, lead_mm="5",
               nominal_diameter_mm="12", thread_minor_diameter_mm=str(dk),
               dynamic_load_rating_N=str(ca), static_load_rating_N=str(c0a), nut_mass_g="100",
               DN_limit_mm_rpm=str(dn), source="constructed for the test")
    return ",".join(row.values())


def test_each_screw_rating_rejects_only_the_design_that_violates_it(tmp_path):
    # Task 1000 N peak, 0.1 m/s (1200 rpm at 5 mm/rev), 0.05 m/s mean, 1000 h at F_m = 500 N.
    # TBM 6025-A on 5 mm: F_sat = 0.9 x 2.56 x 2 pi / 0.005 = 2895 N. Shaft 200 mm,
    # fixed-supported.
    rows = [_screw_row("ok", 9.9, 20000, 30000, 70000),
            _screw_row("static", 9.9, 20000, 2000, 70000),   # C0a 2000 < F_sat 2895
            _screw_row("speed", 9.9, 20000, 30000, 5000),    # 5000/12 = 417 rpm < 1200 rpm
            _screw_row("buckle", 3.0, 20000, 30000, 70000),  # Euler 413 N < 1000 N
            _screw_row("life", 9.9, 1000, 30000, 70000)]     # L10 222 h < 1000 h
    (tmp_path / "screws.csv").write_text(",".join(catalog.BALLSCREW_COLUMNS) + "\n"
                                         + "\n".join(rows) + "\n")
    names = ["ok", "static", "speed", "buckle", "life"]
    p = tmp_path / "study.toml"
    p.write_text(SCREW.format(screws=str(names).replace("'", '"')))
    s = study_setup.setup(load_config(p), p)
    failing, g, cnames = _margins_by_combo(s)
    expected = {"transmission_momentary_peak": {"static"}, "transmission_input_speed": {"speed"},
                "screw_buckling": {"buckle"}, "rating_life": {"life"},
                "transmission_repeated_peak": set(), "transmission_average_load": set()}
    for name, screws in expected.items():
        assert failing[name] == screws, name
    # Life by hand (ISO 3408-5): (1000/500)^3 1e6 rev over 0.05 m/s / 5 mm = 36000 rev/h.
    life_h = (1000 / 500) ** 3 * 1e6 / (0.05 / 0.005 * 3600)
    per = s.space.size // len(names)
    assert g[4 * per, cnames.index("rating_life")] == pytest.approx(1000 / life_h - 1, rel=1e-12)
    # Euler load by hand: pi^2 E I / (0.7 L)^2, I = pi d^4/64, d = 3 mm, L = 0.2 m.
    euler = math.pi**2 * 206e9 * (math.pi * 0.003**4 / 64) / (0.7 * 0.2) ** 2
    assert g[3 * per, cnames.index("screw_buckling")] == pytest.approx(1000 / euler - 1,
                                                                      rel=1e-12)


def test_critical_speed_matches_both_catalogue_rules():
    # HIWIN 0.8 x 2.71e8 f_n dk/l^2 against THK lambda2 dc/l^2 1e7 (0.8 included): the two
    # catalogues' rules agree within 1.1 % for three mountings (their rounding of the
    # constants); for fixed-free HIWIN's f_n = 0.147 gives 6.3 % below THK's 3.4, so the rule
    # used errs low (safe) there.
    thk = {"fixed-fixed": 21.9, "fixed-supported": 15.1, "supported-supported": 9.7}
    for mounting, lam in thk.items():
        hiwin = transmission.critical_speed_rpm(9.9, 400, mounting)
        assert hiwin == pytest.approx(lam * 9.9 / 400**2 * 1e7, rel=0.011), mounting
    ratio = transmission.critical_speed_rpm(9.9, 400, "fixed-free") / (3.4 * 9.9 / 400**2 * 1e7)
    assert ratio == pytest.approx(0.937, abs=0.001)


def test_harmonic_compliance_in_series_with_the_spring(tmp_path):
    # CSG-17-100 (catalog): T1 3.9, T2 12 N m, K1 1.0e4, K2 1.4e4 N m/rad. At the study's
    # 10 N m reference: phi = 3.9/1e4 + 6.1/1.4e4 rad, k_t = 10/phi = 12 111 N m/rad. Every
    # metric sees 1/(1/k_s + 1/k_t): omega_n = sqrt(k_eff/m_m) by hand.
    p = tmp_path / "study.toml"
    p.write_text(ROTARY.format(boxes='["harmonic-csg-17-100-2uh"]')
                 .replace('gearboxes_csv = "boxes.csv"\n', "efficiency_assumed = 0.8\n"))
    s = study_setup.setup(load_config(p), p)
    k_t = 10 / (3.9 / 1e4 + (10 - 3.9) / 1.4e4)
    assert s.space.combos[0].k_t == pytest.approx(k_t, rel=1e-12)
    metrics, _, _ = sweep.evaluate_indices(s, np.arange(s.space.size))
    combo = s.space.combos[0]
    for i, k_s in enumerate(s.space.k_s):
        k_eff = 1 / (1 / k_s + 1 / k_t)
        assert metrics[i, 0] == pytest.approx(math.sqrt(k_eff / combo.m_m), rel=1e-12)
    # The stiffest spring of the sweep (1e4 N m/rad) is 45 % softer in series with this gear.
    assert 1 - 1 / (1 / 1e4 + 1 / k_t) / 1e4 == pytest.approx(0.452, abs=0.001)


def test_interval_bounds_are_spring_stiffness():
    # k_eff = k k_t/(k + k_t) inverted: k = k_eff/(1 - k_eff/k_t); beyond k_t no spring helps.
    k_t = 2.0e4
    k = space.spring_from_series(np.array([0.0, 1.0e4, 2.0e4, np.inf]), np.full(4, k_t))
    assert k[0] == 0 and k[1] == pytest.approx(2.0e4, rel=1e-15) and np.isinf(k[2:]).all()
    assert transmission.series_stiffness(2.0e4, k_t) == pytest.approx(1.0e4, rel=1e-15)
    assert transmission.series_stiffness(2.0e4, math.inf) == 2.0e4


def test_motor_envelope_from_bus_reproduces_the_printed_stall_torque():
    # maxon 244879 (EC 90 flat 48 V): K_t 0.217 N m/A, R 2.3 ohm. The bus line's stall end
    # K_t V/R = 0.217 x 48/2.3 = 4.529 N m is the printed stall torque 4530 mN m (0.03 %), and
    # V/K_t = 221.2 rad/s is the printed 2080 rpm = 217.8 rad/s within the no-load IR drop.
    m = catalog.load_motors()["maxon-ec90-flat-90w-48v"]
    stall = voltage_limited_torque_N_m(0.0, m.torque_constant_N_m_per_A,
                                       m.terminal_resistance_ohm, 48.0)
    assert stall == pytest.approx(4.53, rel=0.001)
    tau0, w0 = motor_envelope(m.motor, 48.0, m.terminal_resistance_ohm, current_limit_A=10.0)
    assert tau0 == pytest.approx(0.217 * 10.0, rel=1e-12)  # drive current limit binds
    assert w0 == pytest.approx(m.motor.no_load_speed_rad_s, rel=0.02)
    # The eq-12 line through (tau0, 0) and (0, w0) never exceeds the true envelope.
    w = np.linspace(0, w0, 101)
    true = np.minimum(np.minimum(m.motor.peak_torque_N_m, 0.217 * 10.0),
                      voltage_limited_torque_N_m(w, 0.217, m.terminal_resistance_ohm, 48.0))
    assert np.all(tau0 * (1 - w / w0) <= true + 1e-12)


def test_bus_voltage_sets_the_no_load_speed(tmp_path):
    # TBM 6025-A: K_t 0.1239 N m/A on a 24 V bus: omega_0 = 24/0.1239 rad/s, V_sat = omega_0/N.
    p = tmp_path / "study.toml"
    p.write_text(BASE.replace("[parts]\n", "[parts]\nbus_voltage_V = 24\n"))
    s = study_setup.setup(load_config(p), p)
    for c in s.space.combos:
        assert c.V_sat == pytest.approx(24 / 0.1239 / (2 * math.pi / (c.lead_mm * 1e-3)),
                                        rel=1e-12)


def test_transmission_catalog_rows_are_sourced_and_flagged(capsys):
    boxes = catalog.load_gearboxes()
    assert sum(b.manufacturer == "Harmonic Drive" for b in boxes.values()) >= 44
    assert sum(b.manufacturer == "maxon" for b in boxes.values()) >= 200
    for b in boxes.values():
        assert b.source, b.name
    csg14 = boxes["harmonic-csg-14-50-2uh"]
    assert "T1 printed as 0.2" in csg14.doubtful  # the shared table's doubt, kept
    assert csg14.ratings["repeated_peak_torque_N_m"] == 23
    screws = catalog.load_ballscrews()
    assert len(screws) == 48
    for b in screws.values():
        assert b.source and b.dynamic_load_rating_N > 0 and b.static_load_rating_N > 0
    assert main(["catalog"]) == 0
    out = capsys.readouterr().out
    assert "ballscrews (48)" in out and "harmonic-csg-14-50-2uh" in out


@pytest.mark.parametrize("edit,needle", [
    (("screw_diameter_mm = 12\n", 'screw_diameter_mm = 12\nballscrews = "all"\n'),
     "exactly one of transmission.leads_mm"),
    (("[spring]\n", '[spring]\nkind = "leaf"\n'), "spring.modulus_GPa"),
    (("[spring]\n", '[spring]\nkind = "coil"\n'), "spring.kind"),
    (("[requirements]\n", "[requirements]\nlife_h = 100\n"), "average_speed_m_per_s"),
])
def test_bad_transmission_and_spring_keys(tmp_path, capsys, edit, needle):
    p = tmp_path / "study.toml"
    p.write_text(BASE.replace(*edit))
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert needle in capsys.readouterr().err


def test_unrated_transmissions_never_bind(tmp_path):
    # A leads_mm study has no ratings: every rating margin is -inf (never binding).
    p = tmp_path / "study.toml"
    p.write_text(BASE)
    s = study_setup.setup(load_config(p), p)
    _, g, _ = sweep.evaluate_indices(s, np.arange(s.space.size))
    for n in ("transmission_repeated_peak", "transmission_momentary_peak", "screw_buckling",
              "rating_life", "transmission_input_speed"):
        assert np.all(np.isneginf(g[:, s.constraint_names.index(n)])), n


def test_motor_record_unchanged_by_envelope():
    m = Motor("m", 1e-5, 0.05, 0.5, 0.25, 800.0, 0.4)
    with pytest.raises(ValueError, match="bus_voltage_V"):
        motor_envelope(m, 0.0)


def test_doubtful_parts_stay_flagged_in_results(tmp_path, capsys):
    # A study sweeping a motor whose inertia the datasheet table flags keeps the flag in
    # summary.json (doubtful_parts, and on each chosen design that uses it) and says so.
    import json

    p = tmp_path / "study.toml"
    p.write_text(BASE.replace('motors = ["kollmorgen-tbm-6025-a"]',
                              'motors = ["allied-mf0255075-48v", "kollmorgen-tbm-6025-a"]'))
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["doubtful_parts"]) == ["allied-mf0255075-48v"]
    assert "rotor inertia" in summary["doubtful_parts"]["allied-mf0255075-48v"]
    for e in summary["chosen"]:
        assert ("doubtful" in e) == (e["row"]["motor"] == "allied-mf0255075-48v")
    assert "doubtful datasheet values in 1 swept part" in capsys.readouterr().out
