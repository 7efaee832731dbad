"""The paper-reproduction study: figures written, Table I recomputed, config errors."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from sea_opt import model
from sea_opt.cli import main
from sea_opt.study import load_config
from sea_opt.study.paper import figure_curves, table1_check, validate_config

STUDY = Path(__file__).resolve().parents[1] / "studies" / "robinson1999-paper.toml"


@pytest.fixture(scope="module")
def cfg():
    return validate_config(load_config(STUDY), STUDY)


def test_table1_rows(cfg):
    rows, findings, implied = table1_check(cfg)
    by = {r.quantity: r for r in rows}
    assert by["omega_n"].consistent is True                   # 7.895 Hz vs 7.9 Hz
    assert by["zeta_n"].consistent is False                   # B/2 = 0.05 vs 0.2
    assert by["Omega"].recomputed == pytest.approx(35 / 7.895, rel=1e-3)
    assert by["dynamic range"].recomputed == pytest.approx(540)
    assert by["dynamic range"].consistent is True             # "over 500"
    assert by["stiction fraction at Omega = 3"].consistent is True
    # reflected inertia behind 2 mm/rev: 128 kg / (2 pi / 0.002)^2
    assert by["reflected inertia J = m_m / N^2"].recomputed == pytest.approx(
        128 / (2 * math.pi / 0.002) ** 2, rel=1e-12)
    assert any("not self-consistent" in f for f in findings)
    assert implied["K_p"] == 15.0


def test_figure_curves_follow_the_model(cfg):
    curves = figure_curves(cfg)
    w = curves["fig3"].x
    for label, y in curves["fig3"].series.items():
        b = float(label.split()[2])
        np.testing.assert_allclose(y, 1 / np.sqrt((1 - w**2) ** 2 + (b * w) ** 2), rtol=1e-12)
    mag = curves["fig4"].series["magnitude"]
    assert mag[0] == pytest.approx(1.0, abs=1e-3)             # unity at low frequency
    # Fig 4 with zeta_c = 1, Omega = 3: -3 dB point from the closed form
    omega, b = 3.0, 0.1
    gamma = 2 * omega - b
    bw = float(model.closed_loop_bandwidth(1.0, omega, b, gamma))
    i = np.searchsorted(w, bw)
    assert mag[i - 1] >= 1 / math.sqrt(2) >= mag[i]
    for y in curves["fig6"].series.values():
        assert y[-1] == pytest.approx(1.0, rel=2e-2)           # -> k_s at high frequency
        assert y[0] < 1e-3                                    # -> 0 at low frequency


def test_study_writes_everything(tmp_path):
    out = tmp_path / "paper"
    assert main(["run", str(STUDY), "--out", str(out), "--quiet"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".sea-opt-results.json", "fig3_large_force_bandwidth.png",
                     "fig4_closed_loop_bode.png", "fig5_stiction.png", "fig6_impedance.png",
                     "summary.json",
                     "table1_check.csv", "table1_check.md"]
    summary = json.loads((out / "summary.json").read_text())
    assert "zeta_n" in summary["table1_inconsistent_rows"]
    first = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["run", str(STUDY), "--out", str(out), "--quiet"]) == 0
    assert {p.name: p.read_bytes() for p in out.iterdir()} == first  # same bytes


@pytest.mark.parametrize("edit,needle", [
    (("zeta_n = 0.2", "zeta_n = 0.2\nzeta = 1"), "table1.zeta"),
    (("dynamic_mass_kg = 128", "dynamic_mass_kg = \"heavy\""), "table1.dynamic_mass_kg"),
    (("dynamic_mass_kg = 128", "dynamic_mass_kg = -128"), "table1.dynamic_mass_kg"),
    (("lead_mm = 2.0 ", "# "), "text.lead_mm"),
    (('kind = "paper-reproduction"', 'kind = "paper"'), "study.kind"),
    (("[figures]", "[figure]"), "figure"),
    (("W_max = 100.0", "W_max = 0.001"), "W_min"),
    (("= 0.2\n", "= 0.2\n[[broken\n"), "TOML"),
])
def test_config_errors_exit_2(tmp_path, capsys, edit, needle):
    text = STUDY.read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    out = tmp_path / "out"
    assert main(["run", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and str(bad) in err and "Traceback" not in err
    assert not out.exists()


def test_set_override_and_bad_override(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(STUDY), "--out", str(out), "--quiet",
                 "--set", "table1.zeta_n=0.05"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "zeta_n" not in summary["table1_inconsistent_rows"]
    assert main(["run", str(STUDY), "--out", str(out), "--set", "nosection.x=1"]) == 2
    assert "nosection" in capsys.readouterr().err
    assert main(["run", str(STUDY), "--out", str(out), "--set", "novalue"]) == 2
    assert "section.key=value" in capsys.readouterr().err


def test_failed_run_leaves_previous_results(tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert main(["run", str(STUDY), "--out", str(out), "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def boom(*args, **kwargs):
        raise RuntimeError("injected failure while drawing")

    monkeypatch.setattr("sea_opt.plots.paper.fig6_impedance", boom)
    with pytest.raises(RuntimeError, match="injected"):
        main(["run", str(STUDY), "--out", str(out), "--quiet"])
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temp folder left


def test_missing_study_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.toml")]) == 2
    assert "no such study file" in capsys.readouterr().err
    shutil.rmtree(tmp_path, ignore_errors=True)
