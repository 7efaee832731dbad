"""report.html without a browser: self-contained, deterministic, the data pareto.csv holds, the
headline from ks_intervals.csv, and clear errors for a folder that is not a results folder."""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import pytest

from sea_opt import report
from sea_opt.cli import main
from sea_opt.report import data
from sea_opt.report.page import unpack

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "results" / "robinson1999"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    if not (SHIPPED / "pareto.csv").exists():
        pytest.skip("results/robinson1999 not present")
    folder = tmp_path_factory.mktemp("rep") / "robinson1999"
    shutil.copytree(SHIPPED, folder)
    page = report.build(folder)
    return folder, page, page.read_text(encoding="utf-8")


def _embedded(text: str) -> dict:
    m = re.search(r'<script type="application/octet-stream" id="report-data">(.*?)</script>',
                  text, re.S)
    return json.loads(unpack(m.group(1)))


def test_page_is_self_contained_and_deterministic(built):
    folder, page, text = built
    # Nothing fetched: no external script, stylesheet, import or URL anywhere in the file.
    assert not re.search(r"<script[^>]+src=", text)
    assert "<link" not in text and "@import" not in text
    assert "http://" not in text and "https://" not in text
    again = report.build(folder, folder / "again.html").read_bytes()
    assert again == page.read_bytes()


def test_embedded_front_is_pareto_csv(built):
    folder, _, text = built
    d = _embedded(text)
    with (folder / "pareto.csv").open(encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert d["front_size"] == len(rows) == len(d["front"]["index"])
    for name in ("k_s_N_per_m", "K_p", "K_d_s", "m_m_kg", "F_sat_N", "lfb_hz"):
        # json carries the shortest repr of each float64: equal, not approximately.
        assert d["front"][name] == [float(r[name]) for r in rows], name
    assert d["front"]["motor"] == [r["motor"] for r in rows]
    # Every objective has its pareto.csv column; requirement lines come from the config.
    summary = json.loads((folder / "summary.json").read_text())
    req = summary["config"]["requirements"]
    lfb = next(o for o in d["objectives"] if o["name"] == "large_force_bandwidth")
    assert lfb["column"] == "lfb_hz" and lfb["requirement"] == req["operational_bandwidth_hz"]


def test_headline_states_the_reference_designs_interval(built, tmp_path):
    folder, _, _ = built
    summary = json.loads((folder / "summary.json").read_text())
    summary["config"]["outputs"].update(reference_motor="paper-prototype-motor",
                                        reference_transmission="lead 2 mm",
                                        reference_omega_c_hz=35)
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    shutil.copy(folder / "ks_intervals.csv", tmp_path / "ks_intervals.csv")
    text = data.headline(summary, tmp_path / "ks_intervals.csv", rotary=False)
    with (folder / "ks_intervals.csv").open(encoding="utf-8", newline="") as fh:
        row = next(r for r in csv.DictReader(fh) if r["motor"] == "paper-prototype-motor"
                   and r["transmission"] == "lead 2 mm" and float(r["omega_c_hz"]) == 35)
    lo, hi = float(row["k_min_N_per_m"]), float(row["k_max_N_per_m"])
    assert f"{lo / 1e3:.4g} kN/m-{hi / 1e3:.4g} kN/m" in text
    ref = summary["config"]["outputs"]["reference_k_s_N_per_m"]
    assert ("inside it" in text) == (lo <= ref <= hi)
    assert row["binding_lower"] in text and row["binding_upper"] in text


def test_report_command_errors(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "no such results folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert "summary.json" in err and "Traceback" not in err
    assert not (tmp_path / "empty" / "report.html").exists()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "summary.json").write_text("{not json")
    assert main(["report", str(bad)]) == 2
    assert "summary.json" in capsys.readouterr().err
    assert [p.name for p in bad.iterdir()] == ["summary.json"]  # no partial page left


def test_report_never_replaces_a_file_it_did_not_write(built, tmp_path, capsys):
    folder, _, _ = built
    other = tmp_path / "notes.html"
    other.write_text("<html>mine</html>")
    assert main(["report", str(folder), "--out", str(other)]) == 2
    assert "not written by sea-opt" in capsys.readouterr().err
    assert other.read_text() == "<html>mine</html>"
    assert main(["report", str(folder), "--out", str(tmp_path)]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_rebuilt_report_is_listed_in_the_results_marker(built):
    folder, _, _ = built
    marker = folder / ".sea-opt-results.json"
    if not marker.exists():
        pytest.skip("results/robinson1999 has no marker file")
    assert "report.html" in json.loads(marker.read_text())["files"]
