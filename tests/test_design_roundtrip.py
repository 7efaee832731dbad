"""Round trips of one design between the tools, end to end through the CLI, and the design
record against outside truth (python-control, the closed forms, the study's own columns)."""

import csv
import math
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest

from sea_opt import model
from sea_opt.cli import main
from sea_opt.design import Design, design_from_csv_row, design_toml, read_design_file

from .test_fit_cli import write_log

ROOT = Path(__file__).resolve().parents[1]
LINEAR = ROOT / "results" / "robinson1999" / "pareto.csv"
ROTARY = ROOT / "results" / "rotary-sea" / "pareto.csv"
COMPLIANT = ROOT / "results" / "ankle-prosthesis" / "pareto.csv"  # harmonic drives: k_t finite


def _row(path: Path, n: int) -> dict[str, str]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))[n - 1]


@pytest.mark.parametrize("pareto", [LINEAR, ROTARY], ids=["linear", "rotary"])
def test_export_then_simulate_equals_simulate_of_the_row(tmp_path, capsys, pareto):
    design = tmp_path / "d.toml"
    assert main(["design", "export", str(pareto), "--row", "2", "--out", str(design),
                 "--quiet"]) == 0
    text = design.read_text()
    row = _row(pareto, 2)
    units = "rotary" if pareto is ROTARY else "linear"
    data = tomllib.loads(text)
    assert data["design"]["units"] == units and data["design"]["motor"] == row["motor"]
    k_key = "k_s_N_m_per_rad" if units == "rotary" else "k_s_N_per_m"
    # The exported values are the row's, to the bit (shortest round-trip text both ways); the
    # plant's stiffness is the row's k_effective (spring in series with the transmission).
    assert data["plant"][k_key] == float(row[k_key.replace("k_s_", "k_effective_")])
    assert data["gains"]["K_p"] == float(row["K_p"]) and data["gains"]["K_d_s"] == float(
        row["K_d_s"])
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    common = ["--scenario", "step", "--amplitude-N", "5", "--duration-s", "0.05", "--quiet"]
    assert main(["simulate", "--design", str(design), "--out", str(a), *common]) == 0
    assert main(["simulate", "--design", str(pareto), "--row", "2", "--out", str(b),
                 *common]) == 0
    assert a.read_bytes() == b.read_bytes()
    # A second export replaces the file sea-opt wrote, byte for byte the same.
    assert main(["design", "export", str(pareto), "--row", "2", "--out", str(design),
                 "--quiet"]) == 0
    assert design.read_text() == text


def test_rotary_simulation_reports_rotary_units(tmp_path, capsys):
    out = tmp_path / "r.csv"
    assert main(["simulate", "--design", str(ROTARY), "--row", "1", "--scenario", "step",
                 "--amplitude-N", "5", "--duration-s", "0.05", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "rms_error_N_m=" in printed and "peak_motor_speed_rad_per_s=" in printed
    assert "rms_error_N=" not in printed


def test_the_exported_design_meets_the_studys_own_columns():
    # pareto.csv's cl_bandwidth_hz is the -3 dB point of G_cl: |G_cl(j 2π f_bw)| = 1/√2
    # (the definition, held here through python-control); its cl_peak is max |G_cl|.
    for path in (LINEAR, ROTARY):
        d = design_from_csv_row(path, 1)
        row = _row(path, 1)
        tf = d.transfer_functions()["closed_loop"]
        w = 2 * math.pi * float(row["cl_bandwidth_hz"])
        assert abs(complex(tf(1j * w))) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
        grid = np.geomspace(0.01, 100, 20001) * w
        peak = np.abs(control.frequency_response(tf, grid).complex).max()
        # a dense grid sees the exact peak from below, within its spacing (0.05 %)
        assert peak == pytest.approx(float(row["cl_peak"]), rel=5e-4)
        assert peak <= float(row["cl_peak"]) * (1 + 1e-12)


def test_transfer_functions_are_the_closed_forms():
    d = Design(m_m=128.0, b_m=635.0, k_s=315e3, F_sat=1350.0, V_sat=0.25, K_p=6.0, K_d=0.01)
    tfs = d.transfer_functions()
    p, g = d.plant(), d.gains()
    s = 1j * 2 * np.pi * np.geomspace(0.1, 500, 50)
    # python-control evaluates the polynomials itself: agreement to rounding
    for name, closed in (("open_loop", model.open_loop(s, p)),
                         ("closed_loop", model.closed_loop(s, p, g)),
                         ("impedance", model.impedance(s, p, g))):
        got = np.array([complex(tfs[name](x)) for x in s])
        np.testing.assert_allclose(got, np.asarray(closed), rtol=1e-12)
    # DC: unity force gain. The impedance's sign convention is F_l/x_l with the spring force
    # F_l = k_s (x_m - x_l): a slow imposed motion meets Z ≈ -(b_m s)/(K_p + 1), s → 0.
    assert complex(tfs["closed_loop"](0)) == pytest.approx(1.0)
    # at s = 1e-6 j rad/s the next Taylor term is ~1e-6 of the first: rel 1e-5 holds it
    small = 1j * 1e-6
    assert complex(tfs["impedance"](small)) == pytest.approx(-635.0 * small / 7.0, rel=1e-5)
    assert control.poles(tfs["closed_loop"]).real.max() < 0


def test_design_file_round_trip(tmp_path):
    d = Design(m_m=0.0159, b_m=0.72, k_s=2155.4, F_sat=None, V_sat=None, K_p=None, K_d=None,
               rotary=True, coulomb=0.28, delay_s=0.004, command_gain=0.97,
               bounds={"F_sat": (6.47, None), "V_sat": (0.96, None)}, source="fit")
    p = tmp_path / "plant.toml"
    p.write_text(design_toml(d, comment="sea-opt design file"))
    back, _ = read_design_file(p)
    assert back == d


def test_fit_plant_out_is_a_design_file_simulate_reads(tmp_path, capsys):
    logs = [write_log(tmp_path / f"step{a}.csv", a, i) for i, a in enumerate((60.0, 120.0))]
    plant = tmp_path / "plant.toml"
    assert main(["fit", *logs, "--k-s-N-per-m", "20000", "--out", str(tmp_path / "f.json"),
                 "--plant-out", str(plant), "--quiet"]) == 0
    data = tomllib.loads(plant.read_text())
    assert data["design"]["units"] == "linear"
    # 120 N steps never reach F_sat = 500 N: absent from [plant], its bound in [bounds]
    assert "F_sat_N" not in data["plant"] and data["bounds"]["F_sat_N_min"] > 100
    assert data["plant"]["delay_s"] == pytest.approx(0.004, abs=1e-3)  # the synthetic truth
    out = tmp_path / "s.csv"
    argv = ["simulate", "--design", str(plant), "--K-p", "2", "--K-d-s", "0.002",
            "--scenario", "step", "--amplitude-N", "50", "--duration-s", "0.05", "--out",
            str(out), "--quiet"]
    capsys.readouterr()
    assert main(argv) == 2 and not out.exists()
    err = capsys.readouterr().err
    assert "--F-sat-N" in err and "the data bound it: >=" in err
    assert main(argv + ["--F-sat-N", "500", "--V-sat-m-per-s", "1"]) == 0 and out.exists()


def test_bad_row_and_bad_csv_name_the_place(tmp_path, capsys):
    out = tmp_path / "d.toml"
    assert main(["design", "export", str(LINEAR), "--row", "100000", "--out", str(out)]) == 2
    assert "out of range" in capsys.readouterr().err and not out.exists()
    bad = tmp_path / "bad.csv"
    bad.write_text("motor,K_p\nx,1\n")
    assert main(["design", "export", str(bad), "--row", "1", "--out", str(out)]) == 2
    assert "missing column(s)" in capsys.readouterr().err and not out.exists()
    mine = tmp_path / "mine.toml"
    mine.write_text("my notes\n")
    assert main(["design", "export", str(LINEAR), "--row", "1", "--out", str(mine)]) == 2
    assert "not written by sea-opt" in capsys.readouterr().err
    assert mine.read_text() == "my notes\n"
    # a k_effective cell that is not a number is named by row and column
    broken = tmp_path / "broken.csv"
    broken.write_text("m_m_kg,b_m_N_s_per_m,k_s_N_per_m,k_effective_N_per_m,F_sat_N,"
                      "V_sat_m_per_s,K_p,K_d_s\n2,40,1e5,abc,500,1,5,0.01\n")
    assert main(["design", "export", str(broken), "--row", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "row 1" in err and "'k_effective_N_per_m'" in err and not out.exists()


def test_evaluate_reads_pareto_csv_and_agrees_with_the_study(tmp_path, capsys):
    # robinson1999's requirements (studies/robinson1999.toml): F_req 750 N, F_s 40 N, 8 Hz band.
    out = tmp_path / "ev.csv"
    assert main(["evaluate", str(LINEAR), "--out", str(out), "--force-required", "750",
                 "--stiction-force", "40", "--impedance-band-hz", "8", "--quiet"]) == 0
    with open(out, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == sum(1 for _ in open(LINEAR)) - 1
    for r in rows:
        # the same closed forms from the same float64 inputs: equal to rounding
        for mine, theirs in (("evaluated_cl_peak", "cl_peak"), ("lfb_hz", "lfb_hz"),
                             ("impedance_max_N_per_m", "impedance_max_N_per_m")):
            key = mine if mine in r else f"evaluated_{mine}"
            assert float(r[key]) == pytest.approx(float(r[theirs]), rel=1e-12)
        assert r["status"] == "ok"


def test_a_compliant_transmissions_row_exports_and_evaluates_the_plant_its_metrics_used(
        tmp_path, capsys):
    # ankle-prosthesis drives its springs through harmonic gears whose torsional stiffness is
    # finite, so the plant the metrics used has k = k_s k_t/(k_s + k_t) < k_s. Its omega_n_hz
    # is sqrt(k/m_m)/2 pi; the design file and `sea-opt evaluate` must carry that k.
    with open(COMPLIANT, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = tmp_path / "ev.csv"
    assert main(["evaluate", str(COMPLIANT), "--out", str(out), "--force-required", "1",
                 "--stiction-force", "1", "--impedance-band-hz", "1", "--quiet"]) == 0
    with open(out, newline="", encoding="utf-8") as fh:
        evaluated = list(csv.DictReader(fh))
    softer = 0
    for n, (row, ev) in enumerate(zip(rows, evaluated, strict=True), start=1):
        k_s, k = float(row["k_s_N_m_per_rad"]), float(row["k_effective_N_m_per_rad"])
        softer += k < k_s * (1 - 1e-6)
        d = design_from_csv_row(COMPLIANT, n)
        assert d.k_s == k
        wn_hz = math.sqrt(k / d.m_m) / (2 * math.pi)
        # same float64 inputs, a different order of operations: agreement to rounding
        assert wn_hz == pytest.approx(float(row["omega_n_hz"]), rel=1e-12)
        assert float(ev["omega_n"]) / (2 * math.pi) == pytest.approx(float(row["omega_n_hz"]),
                                                                       rel=1e-12)
        assert float(ev["evaluated_cl_peak"]) == pytest.approx(float(row["cl_peak"]), rel=1e-12)
    assert softer == len(rows)  # every front design has a compliant gear (the premise)


FITTED_STUDY = """
[study]
name = "around-the-fit"
[parts]
plant = "plant.toml"
[transmission]
leads_mm = [5]
screw_diameter_mm = 12
screw_length_mm = 200
nut_mass_g = 100
[spring]
k_s_min_N_per_m = 5e3
k_s_max_N_per_m = 1e5
k_s_count = 6
[gains]
omega_c_hz = [10, 20]
zeta_c = [0.7]
[requirements]
force_required_N = 100
operational_bandwidth_hz = 2
[objectives]
names = ["large_force_bandwidth", "impedance_max"]
[outputs]
plots = false
"""


def test_a_study_sweeps_around_a_fitted_plant(tmp_path, capsys):
    fitted = Design(m_m=2.0, b_m=40.0, k_s=2.0e4, F_sat=None, V_sat=1.0, K_p=None, K_d=None,
                    bounds={"F_sat": (120.0, None)}, source="fit")
    plant = tmp_path / "plant.toml"
    plant.write_text(design_toml(fitted, comment="sea-opt design file"))
    study = tmp_path / "study.toml"
    study.write_text(FITTED_STUDY)
    out = tmp_path / "out"
    # F_sat not identified: the study says so, with the bound, and writes nothing
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "parts.plant" in err and "F_sat_N" in err and ">= 120.0" in err and not out.exists()
    plant.write_text(design_toml(Design(**{**fitted.__dict__, "F_sat": 500.0, "bounds": {}}),
                                 comment="sea-opt design file"))
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    with open(out / "pareto.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and all(float(r["m_m_kg"]) == 2.0 and float(r["F_sat_N"]) == 500.0
                        for r in rows)
    # each front row is the closed form of the fitted plant at the row's k_s and gains
    for r in rows:
        d = Design(m_m=2.0, b_m=40.0, k_s=float(r["k_s_N_per_m"]), F_sat=500.0, V_sat=1.0,
                   K_p=float(r["K_p"]), K_d=float(r["K_d_s"]))
        w = 2 * math.pi * float(r["cl_bandwidth_hz"])
        assert abs(d.frequency_response([w / (2 * math.pi)])["closed_loop"][0]) == \
            pytest.approx(1 / math.sqrt(2), rel=1e-9)  # the -3 dB definition
    study.write_text(FITTED_STUDY.replace('"large_force_bandwidth", "impedance_max"',
                                          '"actuator_mass", "impedance_max"'))
    assert main(["run", str(study), "--out", str(tmp_path / "o2"), "--quiet"]) == 2
    assert "actuator_mass" in capsys.readouterr().err
