"""`sea-opt fit` end to end: outputs, their formats, and bad input (exit 2, nothing written)."""

import json
import tomllib

import numpy as np
import pytest

from sea_opt.cli import main
from sea_opt.logs import SyntheticTruth, synthetic_step_log, synthetic_trajectory

TRUTH = SyntheticTruth(m_m=2.0, b_m=40.0, k_s=2.0e4, F_sat=500.0, V_sat=1.0, F_c=1.0,
                       delay_s=0.004, command_gain=1.0)
TIMES = np.array([0.0, 0.05, 0.25])


def write_log(path, amplitude, seed, x_m=False, header=("t", "F_m_cmd", "F_l")):
    levels = np.array([0.0, amplitude, 0.0])
    traj = synthetic_trajectory(TRUTH, TIMES, levels, 0.45)
    log = synthetic_step_log(traj, TRUTH, TIMES, levels, 0.45, np.random.default_rng(seed),
                             noise_std=0.5, quantum=0.1)
    cols = [log.t, log.F_m_cmd, log.F_l]
    names = list(header)
    if x_m:
        cols.append(traj(log.t)[0])
        names.append("x_m")
    lines = [",".join(names)] + [",".join(repr(float(v)) for v in row)
                                 for row in zip(*cols, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.fixture
def logs(tmp_path):
    return [write_log(tmp_path / f"step{a}.csv", a, i) for i, a in enumerate((60.0, 120.0))]


def test_fit_writes_report_plant_and_plot(tmp_path, logs, capsys):
    val = write_log(tmp_path / "check.csv", 90.0, 9)
    out, plant, png = tmp_path / "fit.json", tmp_path / "plant.toml", tmp_path / "fit.png"
    argv = ["fit", *logs, "--validate", val, "--k-s-N-per-m", "20000", "--out", str(out),
            "--plant-out", str(plant), "--plot", str(png)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "m_m" in printed and "validation" in printed
    report = json.loads(out.read_text())
    assert set(report) >= {"parameters", "k_s", "logs", "residuals"}
    assert set(report["parameters"]) == {"m_m", "b_m", "F_sat", "V_sat", "F_c", "delay_s",
                                         "command_gain"}
    m = report["parameters"]["m_m"]
    assert m["identifiable"] is True and m["unit"] == "kg"
    assert m["ci95"][0] < m["value"] < m["ci95"][1]
    # the 2% target on this small, low-noise example too
    assert abs(m["value"] - TRUTH.m_m) / TRUTH.m_m < 0.02
    assert report["parameters"]["F_sat"]["identifiable"] is False  # 120 N << 500 N
    assert "value" not in report["parameters"]["F_sat"]
    assert report["k_s"] == {"value": 20000.0, "unit": "N/m", "fitted": False}
    roles = [g["role"] for g in report["logs"]]
    assert roles == ["fit", "fit", "validation"]
    assert report["logs"][2]["fit_percent"] > 90
    assert report["residuals"]["whiteness"]["verdict"] in ("white", "not white")
    toml = tomllib.loads(plant.read_text())
    assert toml["plant"]["m_m_kg"] == pytest.approx(m["value"])
    assert toml["plant"]["k_s_N_per_m"] == 20000.0
    assert "F_sat_N" not in toml["plant"] and "coulomb_N" in toml["friction"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # same inputs, same bytes
    first = out.read_bytes()
    assert main(argv + ["--quiet"]) == 0
    assert out.read_bytes() == first


def test_k_s_is_fitted_from_x_m(tmp_path, capsys):
    logs = [write_log(tmp_path / f"s{a}.csv", a, i, x_m=True) for i, a in enumerate((60.0, 120))]
    out = tmp_path / "fit.json"
    assert main(["fit", *logs, "--out", str(out), "--quiet"]) == 0
    k = json.loads(out.read_text())["k_s"]
    # x_m is noise-free here, F_l has 0.5 N noise: k_s within 0.5 %
    assert k["fitted"] is True and abs(k["value"] - 2.0e4) / 2.0e4 < 0.005


def test_rotary_units_label_everything(tmp_path, capsys):
    logs = [write_log(tmp_path / f"r{a}.csv", a, i, header=("time", "torque_in", "torque_sea"))
            for i, a in enumerate((60.0, 120.0))]
    out, plant = tmp_path / "fit.json", tmp_path / "plant.toml"
    assert main(["fit", *logs, "--units", "rotary", "--k-s-N-m-per-rad", "20000",
                 "--column", "t=time", "--column", "F_m_cmd=torque_in",
                 "--column", "F_l=torque_sea", "--out", str(out), "--plant-out", str(plant),
                 "--quiet"]) == 0
    report = json.loads(out.read_text())
    assert report["parameters"]["m_m"]["unit"] == "kg m^2"
    assert report["parameters"]["b_m"]["unit"] == "N m s/rad"
    assert report["k_s"]["unit"] == "N m/rad"
    design = tomllib.loads(plant.read_text())
    assert design["design"]["units"] == "rotary"
    assert design["plant"]["k_s_N_m_per_rad"] == 20000.0 and "m_m_kg_m2" in design["plant"]


def _bad(argv, capsys, tmp_path, *needles):
    out = tmp_path / "o.json"
    try:
        code = main(argv + ["--out", str(out), "--plant-out", str(tmp_path / "o.toml")])
    except SystemExit as exc:  # argparse rejects a malformed flag value itself, with status 2
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    for n in needles:
        assert n in err, (n, err)
    assert "Traceback" not in err
    assert not out.exists() and not (tmp_path / "o.toml").exists()


def test_bad_columns_and_cells(tmp_path, logs, capsys):
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", "--column", "F_l=torque_sea"], capsys,
         tmp_path, "step60.0.csv", "missing column 'torque_sea'", "F_l")
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", "--column", "force=F_l"], capsys, tmp_path,
         "--column", "unknown quantity 'force'")
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", "--scale", "F_l=zero"], capsys, tmp_path,
         "--scale", "expected a number")
    lines = open(logs[0]).read().splitlines()
    lines[8] = lines[8].rsplit(",", 1)[0] + ",nan"
    bad = tmp_path / "nan.csv"
    bad.write_text("\n".join(lines) + "\n")
    _bad(["fit", str(bad), "--k-s-N-per-m", "2e4"], capsys, tmp_path, "nan.csv", "row 9",
         "column 'F_l'")
    lines = open(logs[0]).read().splitlines()
    lines[8] = lines[8].replace(lines[8].split(",")[0], lines[7].split(",")[0], 1)
    dup = tmp_path / "dup.csv"
    dup.write_text("\n".join(lines) + "\n")
    _bad(["fit", str(dup), "--k-s-N-per-m", "2e4"], capsys, tmp_path, "dup.csv", "row 9",
         "time repeats")


def test_bad_logs_and_flags(tmp_path, logs, capsys):
    flat = tmp_path / "flat.csv"
    flat.write_text("t,F_m_cmd,F_l\n" + "".join(f"{i * 0.002},3,{i % 2}\n" for i in range(50)))
    _bad(["fit", str(flat), "--k-s-N-per-m", "2e4"], capsys, tmp_path, "flat.csv",
         "no excitation")
    short = tmp_path / "short.csv"
    short.write_text("t,F_m_cmd,F_l\n" + "".join(f"{i * 0.002},{i > 3},{i}\n" for i in range(8)))
    _bad(["fit", str(short), "--k-s-N-per-m", "2e4"], capsys, tmp_path, "short.csv",
         "8 samples")
    _bad(["fit", *logs], capsys, tmp_path, "spring constant is unknown", "--k-s-N-per-m")
    _bad(["fit", *logs, "--k-s-N-m-per-rad", "2e4"], capsys, tmp_path, "--units rotary")
    _bad(["fit", *logs, "--units", "rotary", "--k-s-N-per-m", "2e4"], capsys, tmp_path,
         "--k-s-N-m-per-rad")
    _bad(["fit", *logs, "--k-s-N-per-m", "-5"], capsys, tmp_path, "--k-s-N-per-m",
         "expected a positive number")
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", "--validate", logs[0]], capsys, tmp_path,
         "--validate", "both fitted and held out")
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", "--plot", str(tmp_path / "nodir" / "f.png")],
         capsys, tmp_path, "--plot", "does not exist")
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", "--plot", str(tmp_path / "f.svg")], capsys,
         tmp_path, "--plot", ".png")
    _bad(["fit", str(tmp_path / "missing.csv"), "--k-s-N-per-m", "2e4"], capsys, tmp_path,
         "missing.csv", "no such file")


@pytest.mark.parametrize("flags, needle", [
    (["--delay-max-ms", "0"], "--delay-max-ms"),
    (["--step-ms", "-1"], "--step-ms"),
    (["--offsets", "some"], "--offsets"),
    (["--max-iter", "0"], "--max-iter"),
    (["--units", "cubic"], "--units"),
    (["--column", "F_l"], "expected NAME=VALUE"),
])
def test_bad_flag_values(tmp_path, logs, capsys, flags, needle):
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", *flags], capsys, tmp_path, needle)


def test_missing_output_folders(tmp_path, logs, capsys):
    for flag in ("--out", "--plant-out"):
        target = str(tmp_path / "nodir" / "x")
        code = main(["fit", *logs, "--k-s-N-per-m", "2e4", flag, target])
        err = capsys.readouterr().err
        assert code == 2 and flag in err and "does not exist" in err
    assert not (tmp_path / "nodir").exists()



def _with_reference(path, out, factor):
    """Copy a log with a `load_cell` column = F_l / factor (the spring reads factor x it)."""
    lines = open(path).read().splitlines()
    rows = [lines[0] + ",load_cell"] + [
        f"{row},{float(row.rsplit(',', 1)[1]) / factor!r}" for row in lines[1:]]
    out.write_text("\n".join(rows) + "\n")
    return str(out)


def test_reference_column_and_consistency_block(tmp_path, logs, capsys):
    refd = [_with_reference(p, tmp_path / f"ref{i}.csv", 1.0) for i, p in enumerate(logs)]
    out = tmp_path / "fit.json"
    assert main(["fit", *refd, "--k-s-N-per-m", "20000", "--reference", "load_cell",
                 "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert {"per_log_fits", "parameters", "ringing", "warnings", "excluded"} <= set(
        report["consistency"])
    assert all(g["reference_agreement"]["agrees"] for g in report["logs"])
    assert report["parameters"]["m_m"]["interval_basis"]


def test_fit_reports_its_stages(logs):
    from sea_opt.identify import FitSettings, fit
    from sea_opt.logs import load_logs

    seen = []
    fit(load_logs(logs), (), FitSettings(k_s=2e4), progress=seen.append)
    stages = [m for m in seen if "iteration" not in m]
    assert stages[0].startswith("compiling") and "per-log fits (consistency)" in stages
    assert stages[-1] == "validation"
    assert any(m.startswith("joint fit iteration") for m in seen)


def test_bad_new_flags(tmp_path, logs, capsys):
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", "--reference", "nosuch"], capsys, tmp_path,
         "--reference nosuch", "step60.0.csv", "missing column 'nosuch'")
    _bad(["fit", *logs, "--k-s-N-per-m", "2e4", "--delays", "each"], capsys, tmp_path,
         "--delays")
    # every log's spring reads twice its reference: nothing is left to fit
    doubled = [_with_reference(p, tmp_path / f"d{i}.csv", 2.0) for i, p in enumerate(logs)]
    _bad(["fit", *doubled, "--k-s-N-per-m", "2e4", "--reference", "load_cell",
          "--exclude-inconsistent"], capsys, tmp_path, "--exclude-inconsistent",
         "leaves no log to fit", "disagrees with the reference")


def test_command_line_prints_a_line_per_stage(tmp_path, logs, capsys):
    assert main(["fit", *logs, "--k-s-N-per-m", "2e4", "--out", str(tmp_path / "f.json")]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("fit: ")]
    for stage in ("compiling", "joint fit", "force limit", "per-log fits", "validation"):
        assert any(line.startswith(f"fit: {stage}") for line in err), (stage, err)
