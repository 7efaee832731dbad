"""`sea-opt simulate`: both output formats, the plot, the design file, determinism, bad input."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from sea_opt import model
from sea_opt.cli import main
from sea_opt.hardware import Plant

DESIGN = ["--m-m-kg", "128", "--b-m-N-s-per-m", "635", "--k-s-N-per-m", "315000",
          "--F-sat-N", "1350", "--V-sat-m-per-s", "0.25"]
GAINS = ["--omega-c-hz", "35", "--zeta-c", "0.7"]
STEP = ["--scenario", "step", "--amplitude-N", "300", "--duration-s", "0.2"]

TOML = """\
[plant]
m_m_kg = 128.0
b_m_N_s_per_m = 635.0
k_s_N_per_m = 315000.0
F_sat_N = 1350.0
V_sat_m_per_s = 0.25

[friction]
coulomb_N = 10.0
stiction_N = 20.0

[gains]
K_p = {K_p!r}
K_d_s = {K_d!r}
"""


def read(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_trajectory_csv_columns_and_plot(tmp_path, capsys):
    out, png = tmp_path / "traj.csv", tmp_path / "traj.png"
    rc = main(["simulate", *DESIGN, *GAINS, *STEP, "--stiction-N", "20", "--noise-std-N", "1",
               "--quantization-N", "2.5", "--out", str(out), "--plot", str(png)])
    assert rc == 0
    header, data = read(out)
    assert header == ["t", "F_d", "F_m_cmd", "F_m", "F_l", "F_l_meas", "x_m", "v_m", "x_l"]
    assert data.shape == (200, 9)
    assert np.allclose(np.diff(data[:, 0]), 1e-3)
    # F_l is the true spring force k_s (x_m − x_l); F_m never exceeds F_sat (eq 12).
    np.testing.assert_allclose(data[:, 4], 315000 * (data[:, 6] - data[:, 8]), rtol=1e-12,
                               atol=1e-9)
    assert np.max(np.abs(data[:, 3])) <= 1350.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "status ok" in capsys.readouterr().out


def test_log_format_and_design_file_match_flags(tmp_path):
    plant = Plant(128.0, 635.0, 315000.0, 1350.0, 0.25)
    g = model.gains_for(plant, 2 * np.pi * 35, 0.7)
    design = tmp_path / "plant.toml"
    design.write_text(TOML.format(K_p=float(g.K_p), K_d=float(g.K_d)))
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    noise = ["--noise-std-N", "1.5", "--encoder-resolution-m", "1e-6", "--seed", "7"]
    assert main(["simulate", "--design", str(design), *STEP, *noise, "--log-format",
                 "--out", str(a), "--quiet"]) == 0
    assert main(["simulate", *DESIGN, *GAINS, "--coulomb-N", "10", "--stiction-N", "20", *STEP,
                 *noise, "--log-format", "--out", str(b), "--quiet"]) == 0
    header, data = read(a)
    assert header == ["t", "F_m_cmd", "F_l", "x_m"]
    # Same design by file and by flags (gains from eqs 19-20 either way): same numbers.
    np.testing.assert_allclose(read(b)[1], data, rtol=1e-9, atol=1e-9)
    # x_m is the encoder reading (multiples of 1 µm).
    np.testing.assert_allclose(data[:, 3] / 1e-6, np.round(data[:, 3] / 1e-6), atol=1e-6)


def test_same_seed_same_bytes(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    args = ["simulate", *DESIGN, *GAINS, "--scenario", "sine", "--amplitude-N", "200",
            "--frequency-hz", "5", "--duration-s", "0.4", "--noise-std-N", "2", "--seed", "11",
            "--quiet"]
    assert main([*args, "--out", str(a)]) == 0
    assert main([*args, "--out", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()


def test_recorded_and_load_motion_scenarios(tmp_path):
    cmd = tmp_path / "cmd.csv"
    cmd.write_text("t,F_d\n0,0\n0.1,100\n0.2,100\n")
    out = tmp_path / "rec.csv"
    assert main(["simulate", *DESIGN, *GAINS, "--scenario", "recorded", "--trajectory", str(cmd),
                 "--out", str(out), "--quiet"]) == 0
    _, data = read(out)
    np.testing.assert_allclose(data[[0, 50, 150], 1], [0.0, 50.0, 100.0])
    out = tmp_path / "z.csv"
    assert main(["simulate", *DESIGN, *GAINS, "--scenario", "load-motion", "--amplitude-m",
                 "1e-4", "--frequency-hz", "2", "--duration-s", "1", "--out", str(out),
                 "--quiet"]) == 0
    _, data = read(out)
    np.testing.assert_allclose(data[:, 8], 1e-4 * np.sin(2 * np.pi * 2 * data[:, 0]), atol=1e-15)
    assert np.all(data[:, 1] == 0.0)


@pytest.mark.parametrize("extra, needle", [
    (["--sample-rate-hz", "-1000"], "--sample-rate-hz"),
    (["--substeps", "0"], "--substeps"),
    (["--scenario", "square"], "--scenario"),
    (["--delay-samples", "-2"], "--delay-samples"),
])
def test_bad_flags_exit_2_and_write_nothing(tmp_path, capsys, extra, needle):
    out = tmp_path / "traj.csv"
    with pytest.raises(SystemExit) as exc:
        main(["simulate", *DESIGN, *GAINS, *STEP, *extra, "--out", str(out)])
    assert exc.value.code == 2
    assert needle in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("content, needle", [
    ("time,F_d\n0,1\n1,2\n", "missing column 't'"),
    ("t,F_d\n0,1\n0.5,2\n0.5,3\n", "column 't' must be strictly increasing; row 4"),
    ("t,F_d\n0,1\nabc,2\n", "row 3, column 't': expected a number"),
])
def test_bad_trajectory_file(tmp_path, capsys, content, needle):
    cmd = tmp_path / "cmd.csv"
    cmd.write_text(content)
    out, png = tmp_path / "traj.csv", tmp_path / "traj.png"
    rc = main(["simulate", *DESIGN, *GAINS, "--scenario", "recorded", "--trajectory", str(cmd),
               "--out", str(out), "--plot", str(png)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "cmd.csv" in err and needle in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmd.csv"]


@pytest.mark.parametrize("args, needle", [
    (["--m-m-kg", "128", "--k-s-N-per-m", "315000", "--F-sat-N", "1350", "--V-sat-m-per-s",
      "0.25", *GAINS, *STEP], "--b-m-N-s-per-m"),
    ([*DESIGN, *STEP], "missing gains"),
    ([*DESIGN, *GAINS, "--scenario", "sine", "--amplitude-N", "5"], "--frequency-hz"),
    ([*DESIGN, *GAINS, "--coulomb-N", "30", "--stiction-N", "10", *STEP], "--stiction-N"),
    ([*DESIGN, "--K-p", "-2", "--K-d-s", "0.1", *STEP], "K_p must be > -1"),
    ([*DESIGN, *GAINS, "--scenario", "sine", "--amplitude-N", "5", "--frequency-hz", "0.5",
      "--duration-s", "1"], "one period"),
])
def test_bad_design_or_scenario_values(tmp_path, capsys, args, needle):
    out = tmp_path / "traj.csv"
    assert main(["simulate", *args, "--out", str(out)]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("toml, needle", [
    ("[plant]\nm_m_kg = 1\nbogus = 2\n", "unknown key plant.bogus"),
    ("[motor]\nx = 1\n", "unknown table [motor]"),
    ("[plant]\nm_m_kg = 'heavy'\n", "plant.m_m_kg must be a finite number"),
    ("[plant]\nm_m_kg = -1.0\nb_m_N_s_per_m = 1.0\nk_s_N_per_m = 1.0\nF_sat_N = 1.0\n"
     "V_sat_m_per_s = 1.0\n[gains]\nK_p = 1.0\nK_d_s = 0.0\n", "plant.m_m_kg must be positive"),
])
def test_bad_design_file(tmp_path, capsys, toml, needle):
    design = tmp_path / "plant.toml"
    design.write_text(toml)
    out = tmp_path / "traj.csv"
    assert main(["simulate", "--design", str(design), *STEP, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "plant.toml" in err and needle in err
    assert not out.exists()


def test_missing_output_folder(tmp_path, capsys):
    out = tmp_path / "nope" / "traj.csv"
    assert main(["simulate", *DESIGN, *GAINS, *STEP, "--out", str(out)]) == 2
    assert "--out" in capsys.readouterr().err


def test_log_format_reads_back_through_the_log_loader(tmp_path):
    from sea_opt.logs import load_log

    out = tmp_path / "log.csv"
    assert main(["simulate", *DESIGN, *GAINS, *STEP, "--noise-std-N", "1", "--log-format",
                 "--out", str(out), "--quiet"]) == 0
    log = load_log(out)
    _, data = read(out)
    np.testing.assert_array_equal(log.t, data[:, 0])
    np.testing.assert_array_equal(log.F_m_cmd, data[:, 1])
    np.testing.assert_array_equal(log.F_l, data[:, 2])
    np.testing.assert_array_equal(log.x_m, data[:, 3])


LOAD = ["--scenario", "load-release", "--amplitude-N", "100", "--release-s", "0.02",
        "--duration-s", "0.2", "--load-mass-kg", "0.5", "--delay-samples", "1",
        "--no-saturation"]


def test_load_release_end_to_end(tmp_path, capsys):
    """The CLI's load-release run is the library's, reports the coupled radius, and the
    design file's [load] table gives the same bytes as the flags."""
    from sea_opt import coupled
    from sea_opt import rollout as ro
    from sea_opt import scenarios as sc

    out = tmp_path / "lr.csv"
    assert main(["simulate", *DESIGN, *GAINS, *LOAD, "--out", str(out)]) == 0
    said = capsys.readouterr().out
    header, data = read(out)
    plant = Plant(*(np.asarray([v], float) for v in (128.0, 635.0, 315e3, 1350.0, 0.25)))
    g = model.gains_for(plant, np.asarray([2 * np.pi * 35]), 0.7)
    r = float(coupled.radius(128.0, 635.0, 315e3, float(g.K_p[0]), float(g.K_d[0]), 0.5, 0.0,
                             0.0, 1e-3, 0.0, 1))
    assert f"coupled_radius={r:.6g} (UNSTABLE" in said
    lo, f = coupled.sampled_passivity_batch(plant, model.Gains(np.asarray(g.K_p),
                                                               np.asarray(g.K_d)),
                                            ro.Controller(1000.0, 1, delay_samples=1))
    assert (f"passive_continuous=1, sampled_passivity_min_N_s_per_m={float(lo[0]):.6g} at "
            f"{float(f[0]):.6g} Hz") in said
    _, tr = ro.rollout(plant, model.Gains(np.asarray(g.K_p), np.asarray(g.K_d)),
                       sc.LoadRelease(100.0, 0.02, horizon_s=0.2),
                       ro.Controller(1000.0, 10, delay_samples=1),
                       limits=ro.Limits(saturation=False), load=ro.Load(0.5),
                       keep_trajectory=True)
    np.testing.assert_allclose(data[:, 4], np.asarray(tr.F_l[0]), rtol=1e-12)
    np.testing.assert_allclose(data[:, 8], np.asarray(tr.x_l[0]), rtol=1e-12)
    assert np.all(data[:20, 8] == 0) and np.any(data[25:, 8] != 0)  # clamped, then free
    # The design file's [load] table: the same bytes.
    design = tmp_path / "d.toml"
    design.write_text(TOML.format(K_p=float(g.K_p[0]), K_d=float(g.K_d[0]))
                      .replace("coulomb_N = 10.0\nstiction_N = 20.0\n", "")
                      + "[load]\nmass_kg = 0.5\n")
    out2 = tmp_path / "lr2.csv"
    flags = [a for a in LOAD if a not in ("--load-mass-kg", "0.5")]
    assert main(["simulate", "--design", str(design), *flags, "--out", str(out2),
                 "--quiet"]) == 0
    np.testing.assert_allclose(read(out2)[1], data, rtol=1e-9)


@pytest.mark.parametrize("extra, needle", [
    (["--scenario", "load-release", "--amplitude-N", "10"], "--load-mass-kg"),
    (["--scenario", "wall-impact", "--load-mass-kg", "1"], "--amplitude-N"),
    (["--scenario", "load-release", "--amplitude-N", "10", "--load-mass-kg", "1",
      "--release-s", "5"], "--release-s"),
    ([*STEP[:4], "--backlash-arcmin", "3"], "--lead-mm"),
])
def test_load_and_drivetrain_flags_errors(tmp_path, capsys, extra, needle):
    out = tmp_path / "x.csv"
    assert main(["simulate", *DESIGN, *GAINS, "--duration-s", "0.1", *extra,
                 "--out", str(out)]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_design_file_extra_tables_name_bad_keys(tmp_path, capsys):
    design = tmp_path / "d.toml"
    design.write_text(TOML.format(K_p=1.0, K_d=0.01) + "[load]\nmass_kg = -1.0\n")
    out = tmp_path / "x.csv"
    assert main(["simulate", "--design", str(design), *STEP, "--out", str(out)]) == 2
    assert "load.mass_kg must be a positive" in capsys.readouterr().err
    design.write_text(TOML.format(K_p=1.0, K_d=0.01) + "[transmission]\nbacklash_deg = 1.0\n")
    assert main(["simulate", "--design", str(design), *STEP, "--out", str(out)]) == 2
    assert "unknown key transmission.backlash_deg" in capsys.readouterr().err
