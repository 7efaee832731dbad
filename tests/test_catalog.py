"""Shipped catalogs: units converted once, values positive and sourced, lumped plants plausible."""

import math

import pytest

from sea_opt import catalog
from sea_opt.cli import main
from sea_opt.hardware import Spring, lump
from sea_opt.space import screw


def test_motor_units_converted_to_si():
    m = catalog.load_motors()
    ec = m["maxon-ec-i-40-100w-48v"].motor
    # Datasheet: 44 g cm2, 224 mN m, 2080 mN m, 5000 rpm, 390 g (1 g cm2 = 1e-7 kg m2).
    assert ec.rotor_inertia_kg_m2 == pytest.approx(4.4e-6, rel=1e-12)
    assert ec.continuous_torque_N_m == pytest.approx(0.224, rel=1e-12)
    assert ec.peak_torque_N_m == pytest.approx(2.08, rel=1e-12)
    assert ec.no_load_speed_rad_s == pytest.approx(5000 * 2 * math.pi / 60, rel=1e-12)
    assert ec.mass_kg == pytest.approx(0.39, rel=1e-12)
    tbm = m["kollmorgen-tbm-6013-a"].motor  # printed as Jm 1.41E-05 kg-m2
    assert tbm.rotor_inertia_kg_m2 == pytest.approx(1.41e-5, rel=1e-12)
    # TQ prints 1.48 kgcm2: 1 kg cm2 = 1000 g cm2 = 1e-4 kg m2 (the CSV holds 1480 g cm2).
    tq = m["tq-ilm-e85x30-star-parallel"].motor
    assert tq.rotor_inertia_kg_m2 == pytest.approx(1.48e-4, rel=1e-12)


def test_every_row_sourced_and_plausible():
    motors = catalog.load_motors()
    assert len({m.manufacturer for m in motors.values()}) >= 2
    for m in motors.values():
        assert m.source and m.source_url.startswith("http")
        r = m.motor
        # Plausible ranges for 10 W - 1.6 kW brushless motors, the upper ends set by the
        # largest frameless torque motor shipped (Allied MF0255100, 255 mm: 0.038 kg m2,
        # 703 N m intermittent, 286 rpm no load, 20.4 kg); a unit slip (x1000, x9.55) still
        # lands outside.
        assert 1e-7 < r.rotor_inertia_kg_m2 < 0.1
        assert 0.01 < r.continuous_torque_N_m <= r.peak_torque_N_m < 1000
        assert 20 < r.no_load_speed_rad_s < 2000
        assert 0.05 < r.mass_kg < 30
    for g in catalog.load_gearboxes().values():
        assert g.ratio > 1 and g.input_inertia_kg_m2 > 0 and g.source
    leads = catalog.load_leads_mm()
    assert min(leads) <= 1 and max(leads) >= 20


def test_lumped_plant_plausible_on_a_ballscrew():
    m = catalog.load_motors()["maxon-ec-i-40-100w-48v"].motor
    s = screw(2.0, 0.9, 12, 200, 0.1)
    plant = lump(m, s, Spring(k_s_N_per_m=3e5, mass_kg=0.0, max_deflection_m=0.01))
    n = 2 * math.pi / 2e-3
    assert plant.m_m == pytest.approx((4.4e-6 + s.inertia_kg_m2) * n**2 + 0.1, rel=1e-12)
    assert plant.F_sat == pytest.approx(0.9 * 2.08 * n, rel=1e-12)
    assert 1 < plant.m_m < 1000 and 100 < plant.F_sat < 1e5 and 0.01 < plant.V_sat < 5


def test_bad_catalog_file_names_row_and_column(tmp_path, capsys):
    p = tmp_path / "m.csv"
    lines = catalog._default("motors.csv").read_text(encoding="utf-8").splitlines()
    lines[1] = lines[1].replace(",44,", ",-44,", 1)  # first data row: negative inertia
    p.write_text("\n".join(lines) + "\n")
    code = main(["catalog", "--motors-csv", str(p)])
    err = capsys.readouterr().err
    assert code == 2 and "row 2" in err and "rotor_inertia_g_cm2" in err


def test_unknown_column_rejected(tmp_path, capsys):
    p = tmp_path / "m.csv"
    p.write_text(",".join(catalog.MOTOR_COLUMNS) + ",colour\n")
    assert main(["catalog", "--motors-csv", str(p)]) == 2
    assert "colour" in capsys.readouterr().err


def test_catalog_command_lists_parts(capsys):
    assert main(["catalog", "--sources"]) == 0
    out = capsys.readouterr().out
    assert "maxon-ec-i-40-100w-48v" in out and "harmonic-csf-17-50" in out


def test_catalog_breadth():
    motors = catalog.load_motors()
    assert len({m.manufacturer for m in motors.values()}) >= 3
    assert {m.construction for m in motors.values()} == {"housed", "frameless"}
    for m in motors.values():
        assert m.peak_torque_basis and m.speed_basis, m.name
    parts = [(m.manufacturer, m.part_number) for m in motors.values()]
    assert len(parts) == len(set(parts))


def test_torque_constant_agrees_with_no_load_speed():
    # Outside truth: the EMF balance at no load, V ~= K_e * omega_0 with K_e = K_t in SI.
    # K_t * omega_0 / V is 1 minus a few percent of no-load IR drop for maxon block-commutated
    # motors; for sinusoidal motors whose K_t is quoted per A rms (or peak) on a DC bus it is
    # between sqrt(3)/2 (per A peak, space-vector modulation) and 1.22 (per A rms), less a few
    # percent of IR drop (TQ ILM: 0.86); rows whose speed is the speed at rated power
    # (Kollmorgen TBM) sit lower, down to 0.68. The band [0.5, 1.5] holds all of those, and
    # any unit slip this column set allows (mN m vs N m: x1000, rpm vs rad/s: x9.55) lands
    # far outside.
    for m in catalog.load_motors().values():
        r = m.motor
        ratio = r.torque_constant_N_m_per_A * r.no_load_speed_rad_s / m.nominal_voltage_V
        assert 0.5 < ratio < 1.5, (m.name, ratio)


def test_maxon_rows_match_their_speed_constant():
    # For the maxon rows the datasheet's no-load speed is within the no-load current's IR drop
    # (<= 3 %) of V / K_t: 48 V / 0.123 N m/A = 390 rad/s vs 3670 rpm = 384 rad/s (1.5 %).
    for m in catalog.load_motors().values():
        if m.manufacturer != "maxon":
            continue
        r = m.motor
        ideal = m.nominal_voltage_V / r.torque_constant_N_m_per_A
        assert r.no_load_speed_rad_s == pytest.approx(ideal, rel=0.03), m.name


def continuous_power_W(m) -> float:
    """Continuous torque x no-load speed / 2 [W]: the mechanical power at the continuous
    torque on the linear speed-torque line, taken at half the no-load speed."""
    return m.motor.continuous_torque_N_m * m.motor.no_load_speed_rad_s / 2


def test_catalog_size_breadth_and_low_power_end():
    # The target: at least 30 motors from at least three manufacturers, both
    # constructions, continuous power from about 20 W upwards (the lowest row must be at or
    # under 30 W so a small joint has a catalog motor).
    motors = list(catalog.load_motors().values())
    assert len(motors) >= 30
    assert len({m.manufacturer for m in motors}) >= 3
    assert {m.construction for m in motors} == {"housed", "frameless"}
    assert min(continuous_power_W(m) for m in motors) <= 30


def test_catalog_top_end_as_shipped():
    # What docs/catalog.md claims for the top of the range: the Allied MegaFlux MF0255100 48 V
    # winding, continuous 103.5 N m (k_t 1.505 x I_nom 68.8 A) x 286.48 rpm / 2 = 1553 W, is the
    # largest row. A row dropped or a unit slip in it fails here.
    motors = catalog.load_motors()
    top = max(motors.values(), key=continuous_power_W)
    assert top.name == "allied-mf0255100-48v"
    assert continuous_power_W(top) == pytest.approx(103.5 * 286.48 * 2 * math.pi / 60 / 2,
                                                    rel=1e-12)


def test_tq_windings_share_the_rotor_and_scale_speed_with_torque_constant():
    # Outside truth: two windings of one motor kit differ only in turns and connection, so the
    # rotor (inertia, mass) and the torque ratings (set by ampere-turns and heat) are the same,
    # and at one bus voltage the EMF balance V ~= K_t * omega_0 makes omega_0 scale as 1/K_t.
    # Printed: K_t 306 vs 153 mN m/A (ratio 2.000), no-load 1290 vs 2570 rpm (ratio 1.992).
    # 1 % tolerance: the speeds are printed to 3-4 significant figures (1290 is +-0.4 %), and a
    # different IR drop between the two windings moves the ratio by a few tenths of a percent;
    # pairing the 2570 rpm figure with the wrong (delta-serial, K_t 176) winding would give
    # 1.74 and fail.
    m = catalog.load_motors()
    ser = m["tq-ilm-e85x30-star-serial"].motor
    par = m["tq-ilm-e85x30-star-parallel"].motor
    assert par.rotor_inertia_kg_m2 == ser.rotor_inertia_kg_m2
    assert par.mass_kg == ser.mass_kg
    assert par.continuous_torque_N_m == ser.continuous_torque_N_m
    assert par.peak_torque_N_m == ser.peak_torque_N_m
    kt_ratio = ser.torque_constant_N_m_per_A / par.torque_constant_N_m_per_A
    speed_ratio = par.no_load_speed_rad_s / ser.no_load_speed_rad_s
    assert speed_ratio == pytest.approx(kt_ratio, rel=0.01)


def test_catalog_spans_400_W_to_1500_W():
    # The high-power span: rows from 400 W to at least 1.5 kW continuous (continuous
    # torque x no-load speed / 2), at least five of them at or above 700 W, and every row
    # above 444 W (the old top) sourced to the shared datasheet table's Allied rows.
    powers = {m.name: continuous_power_W(m) for m in catalog.load_motors().values()}
    assert max(powers.values()) >= 1500
    assert sum(1 for p in powers.values() if p >= 700) >= 5
    assert sum(1 for p in powers.values() if 400 <= p < 700) >= 5


def test_doubtful_inertia_rows_stay_flagged(capsys):
    # The shared table flags the rotor inertia of every 010/008 and 075/044 Allied stack as
    # doubtful (it differs between windings of one rotor in the compilation). The 48 V rows
    # of those stacks (MF0255010, MF0255075, MF0150075, MF0210075, MF0127044) keep the flag,
    # and `sea-opt catalog` prints it.
    motors = catalog.load_motors()
    flagged = {n for n, m in motors.items() if "rotor inertia" in m.doubtful}
    assert flagged == {"allied-mf0255010-48v", "allied-mf0255075-48v", "allied-mf0150075-48v",
                       "allied-mf0210075-48v", "allied-mf0127044-48v"}
    assert main(["catalog"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.strip().startswith("allied-mf0255075-48v"))
    assert "DOUBTFUL" in line


def test_allied_rows_pass_the_emf_balance_tightly():
    # The shared table's sanity check: K_t omega_0 / V is 0.93-0.98 for the 48 V Allied rows
    # (sinusoidal windings, no-load IR drop); a row misread from a 150 V or 300 V winding of
    # the same stack gives 0.5-0.8 or above 1.5 and fails.
    for m in catalog.load_motors().values():
        if m.manufacturer != "Allied Motion":
            continue
        r = m.motor
        ratio = r.torque_constant_N_m_per_A * r.no_load_speed_rad_s / m.nominal_voltage_V
        assert 0.9 < ratio < 1.0, (m.name, ratio)


def test_maxon_thermal_data_from_the_stored_pages():
    # The stored maxon pages print Rth winding-housing, Rth housing-ambient, the winding's
    # thermal time constant and the max. winding temperature. 597974: 0.848 + 0.867 K/W,
    # 26.6 s, +125 C; 580047: 3.62 + 1.95 K/W, 66.9 s, +125 C. The row's thermal resistance is
    # the sum (a transcription slip in either part fails), and 23 rows carry the time constant.
    motors = catalog.load_motors()
    for name, (rth_wh, rth_ha, tau_s, t_max) in {
            "maxon-ec-90-flat-597974-30v": (0.848, 0.867, 26.6, 125),
            "maxon-ec-90-flat-580047-60v": (3.62, 1.95, 66.9, 125)}.items():
        m = motors[name]
        assert m.thermal_resistance_K_per_W == pytest.approx(rth_wh + rth_ha, rel=1e-9)
        assert m.winding_thermal_time_constant_s == tau_s
        assert m.max_winding_temperature_C == t_max
    given = [m for m in motors.values() if m.winding_thermal_time_constant_s is not None]
    assert len(given) == 23
    for m in given:
        # maxon prints 1.98-66.9 s for these windings and 125 or 155 C as the limit.
        assert 1 < m.winding_thermal_time_constant_s < 100, m.name
        assert m.max_winding_temperature_C in (125, 155), m.name


def test_user_file_without_the_optional_columns_still_loads():
    # studies/robinson1999-parts.csv predates the thermal and doubtful columns: they read blank.
    from pathlib import Path

    p = Path(__file__).resolve().parents[1] / "studies" / "robinson1999-parts.csv"
    m = catalog.load_motors(p)["paper-prototype-motor"]
    assert m.winding_thermal_time_constant_s is None and m.max_winding_temperature_C is None
    assert m.doubtful == ""
