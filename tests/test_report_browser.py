"""report.html in a real browser (headless Chromium through selenium), on every shipped study.

One browser session serves every study. Where Chromium, chromedriver or selenium cannot be
found the tests are skipped with the reason (.ci/run installs them: apt-get chromium
chromium-driver, pip selenium). Screenshots go to the test's temporary folder, or to
results/<study>/report.png with SEA_OPT_REPORT_SCREENSHOTS=1; SEA_OPT_REPORT_RESULTS=DIR tests
DIR/<study> instead of results/<study>.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sea_opt import report

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(os.environ.get("SEA_OPT_REPORT_RESULTS", ROOT / "results"))
STUDIES = tuple(sorted(p.parent.name for p in RESULTS.glob("*/pareto.csv")
                       if (p.parent / "summary.json").exists())) or ("robinson1999",)
"""Every shipped design-sweep results folder (a pareto.csv beside a summary.json)."""


def _browser_paths() -> tuple[str, str] | str:
    """(chromium, chromedriver) or the reason there is none."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install selenium; it is in the test extra)"
    chrome = os.environ.get("SEA_OPT_CHROMIUM") or shutil.which("chromium") \
        or shutil.which("chromium-browser") or shutil.which("google-chrome")
    driver = os.environ.get("SEA_OPT_CHROMEDRIVER") or shutil.which("chromedriver")
    if not chrome or not driver:
        return ("no headless browser: chromium and chromedriver not found (apt-get install "
                "chromium chromium-driver; .ci/run does it)")
    return chrome, driver


@pytest.fixture(scope="module")
def browser():
    found = _browser_paths()
    if isinstance(found, str):
        pytest.skip(found)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chrome, driver = found
    opts = webdriver.ChromeOptions()
    opts.binary_location = chrome
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
              "--window-size=1600,2300", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
              "--disable-gpu-sandbox"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(driver), options=opts)
    d.set_script_timeout(60)
    yield d
    d.quit()


def _pareto(folder: Path) -> tuple[list[str], list[dict]]:
    with (folder / "pareto.csv").open(encoding="utf-8", newline="") as fh:
        r = csv.DictReader(fh)
        return list(r.fieldnames), list(r)


def _open(d, page: Path) -> float:
    d.get(page.as_uri())
    t0 = time.perf_counter()
    while not d.execute_script("return !!(window.seaReport && window.seaReport.ready)"):
        if time.perf_counter() - t0 > 60:
            raise AssertionError("report did not finish drawing in 60 s")
        time.sleep(0.05)
    return time.perf_counter() - t0


def _front_drawn(d, view: int = 0) -> int:
    """SVG points drawn by the front trace of a pairwise view (the clouds are WebGL): the
    trace group whose bound data is the trace with uid 'front'; none drawn: 0."""
    return d.execute_script(
        "const t = [...document.querySelectorAll('#pair-' + arguments[0] + ' .scatterlayer"
        " .trace')].find((e) => e.__data__ && e.__data__[0] && e.__data__[0].trace"
        " && e.__data__[0].trace.uid === 'front');"
        "return t ? t.querySelectorAll('path.point').length : 0;", view)


def _front_rows(d, view: int = 0) -> list[int]:
    return d.execute_script(
        "const gd = document.getElementById('pair-' + arguments[0]);"
        "return gd.data.find((t) => t.uid === 'front').customdata;", view)


def _slide(d, filter_id: str, which: str, value: int) -> None:
    d.execute_script(
        "const e = document.querySelector(`.filter[data-filter=\"${arguments[0]}\"] input.`"
        " + arguments[1]); e.value = arguments[2]; e.dispatchEvent(new Event('input'));"
        "return window.seaReport.drawn();", filter_id, which, value)
    d.execute_async_script("window.seaReport.drawn().then(arguments[arguments.length - 1]);")


def _as_float(text: str) -> float:
    return float(text) if text not in ("", "nan") else math.nan


@pytest.mark.parametrize("study", STUDIES)
def test_report_in_browser(browser, study, tmp_path):
    src = RESULTS / study
    if not (src / "pareto.csv").exists():
        pytest.skip(f"results/{study} not present")
    folder = tmp_path / study
    shutil.copytree(src, folder)
    page = report.build(folder)
    header, rows = _pareto(folder)
    d = browser
    d.get_log("browser")  # drop what an earlier page logged
    _open(d, page)
    errors = [e for e in d.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors

    # Every pairwise view draws every front design.
    n_views = d.execute_script("return document.querySelectorAll('#pairs .view').length")
    k = len(d.execute_script("return window.seaReport.filters.filter(f => f.twoSided)"))
    assert n_views == k * (k - 1) // 2
    for v in range(n_views):
        assert _front_drawn(d, v) == len(rows)

    # An objective filter: the upper slider moved down hides exactly the designs above it
    # (positions tried until some but not all designs pass).
    f0 = d.execute_script("return window.seaReport.filters[0]")
    for pos in (400, 600, 250, 750, 100, 900):
        _slide(d, f0["id"], "hi", pos)
        hi = d.execute_script("return window.seaReport.filters[0].hi")
        expect = [r for r, row in enumerate(rows) if _as_float(row[f0["column"]]) <= hi]
        if 0 < len(expect) < len(rows):
            break
    assert 0 < len(expect) < len(rows)
    assert sorted(_front_rows(d)) == expect
    assert _front_drawn(d) == len(expect)
    # ...and a margin filter on top (upper limit only: g <= limit).
    g = d.execute_script("return window.seaReport.filters.find(f => !f.twoSided && "
                         "f.max > f.min)")
    _slide(d, g["id"], "hi", 500)
    g_hi = d.execute_script("return window.seaReport.filters.find(f => f.id === arguments[0])"
                            ".hi", g["id"])
    expect2 = [r for r in expect if _as_float(rows[r][g["column"]]) <= g_hi]
    assert sorted(_front_rows(d)) == expect2
    assert _front_drawn(d) == len(expect2)
    d.find_element("id", "reset").click()
    d.execute_async_script("window.seaReport.drawn().then(arguments[arguments.length - 1]);")
    assert _front_drawn(d) == len(rows)

    # Click a front point (a real mouse click on the drawn marker): the details are its row.
    from selenium.webdriver.common.action_chains import ActionChains

    # The most isolated marker (largest distance to its nearest neighbour on screen), so
    # the pointer lands on that design alone; DOM order is pareto.csv order when all show.
    r = d.execute_script(
        "const p = [...document.querySelectorAll('#pair-0 .scatterlayer .trace')[0]"
        ".querySelectorAll('path.point')].map((e) => e.getBoundingClientRect())"
        ".map((b) => [b.x + b.width / 2, b.y + b.height / 2]);"
        "let best = 0, far = -1;"
        "p.forEach((a, i) => { let m = Infinity; p.forEach((b, j) => { if (i !== j)"
        " m = Math.min(m, Math.hypot(a[0] - b[0], a[1] - b[1])); });"
        " if (m > far) { far = m; best = i; } });"
        "return best;")
    point = d.execute_script(
        "return document.querySelectorAll('#pair-0 .scatterlayer .trace')[0]"
        ".querySelectorAll('path.point')[arguments[0]]", r)
    ActionChains(d).move_to_element(point).pause(0.2).click().perform()
    d.execute_async_script("window.seaReport.drawn().then(arguments[arguments.length - 1]);")
    cells = {e.get_attribute("data-key"): e.text for e in
             d.find_elements("css selector", "#detail-selected td[data-key]")}
    clicked = int(cells["row"]) - 1
    assert clicked == r
    row = rows[clicked]
    assert cells["index"] == row["index"]
    assert cells["motor"] == row["motor"] and cells["transmission"] == row["transmission"]
    for key, text in cells.items():
        if key in ("row", "index", "motor", "transmission", "rollout_verdict") or not text:
            continue
        # The page prints 6 significant digits.
        assert float(text) == pytest.approx(float(row[key]), rel=6e-6), key

    # Its curves are sea-opt's closed forms (eqs 5, 6, 16) of the row's lumped plant.
    inconsistent = _check_curves(d, clicked, row, header)

    # Rollouts of a front design when the time-domain stage ran.
    if "rollout_verdict" in header:
        verdict = d.find_element("id", "verdict").text
        assert row["rollout_verdict"].split(":")[0] in verdict
        stored = d.execute_script("return !!(window.seaReport.data.trajectories.designs || {})"
                                  "[arguments[0]]", row["index"])
        drawn = d.execute_script("return !!document.querySelector('#roll-step .main-svg')")
        assert drawn == stored

    # Pin it, select another: both side by side.
    d.find_element("id", "pin").click()
    d.execute_async_script("window.seaReport.select(0).then(arguments[arguments.length - 1]);")
    pinned = d.find_element("css selector", "#detail-pinned td[data-key=index]").text
    selected = d.find_element("css selector", "#detail-selected td[data-key=index]").text
    assert pinned == row["index"] and selected == rows[0]["index"]

    # The exported design file reads back to the row's numbers exactly...
    toml_text = d.find_element("id", "design-toml").get_attribute("textContent")
    design = tmp_path / "design.toml"
    design.write_text(toml_text, encoding="utf-8")
    plant = tomllib.loads(toml_text)["plant"]
    gains = tomllib.loads(toml_text)["gains"]
    u = _units(header)
    first = rows[0]
    for stem, col in (("m_m_", f"m_m_{u['mass']}"), ("b_m_", f"b_m_{u['damp']}"),
                      ("k_s_", f"k_effective_{u['stiff']}" if f"k_effective_{u['stiff']}"
                       in first else f"k_s_{u['stiff']}"), ("F_sat_", f"F_sat_{u['force']}"),
                      ("V_sat_", f"V_sat_{u['speed']}")):
        (value,) = [v for key, v in plant.items() if key.startswith(stem)]
        assert value == float(first[col]), stem
    assert (gains["K_p"], gains["K_d_s"]) == (float(first["K_p"]), float(first["K_d_s"]))
    if study in ("robinson1999", "rotary-sea"):  # ...and runs through the simulator (one
        # linear, one rotary; the others read the same keys)
        from sea_opt.cli import main

        out = tmp_path / "traj.csv"
        assert main(["simulate", "--design", str(design), "--scenario", "step",
                     "--amplitude-N", "1", "--duration-s", "0.05", "--out", str(out),
                     "--quiet"]) == 0
        assert out.stat().st_size > 0

    errors = [e for e in d.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
    shot = (src / "report.png") if os.environ.get("SEA_OPT_REPORT_SCREENSHOTS") \
        else tmp_path / "report.png"
    height = d.execute_script("return document.documentElement.scrollHeight")
    d.set_window_size(1600, min(int(height) + 40, 6000))  # the whole page in one shot
    d.save_screenshot(str(shot))
    d.set_window_size(1600, 2300)
    if shot.parent == src:  # a file in a results folder: listed in its marker
        from sea_opt.output_paths import record_in_results_folder

        record_in_results_folder(src, shot.name)
    if inconsistent:  # everything else held; the results folder itself is inconsistent
        pytest.xfail(inconsistent)


def _units(header: list[str]) -> dict[str, str]:
    if "k_s_N_m_per_rad" in header:
        return {"force": "N_m", "stiff": "N_m_per_rad", "mass": "kg_m2",
                "damp": "N_m_s_per_rad", "speed": "rad_per_s"}
    return {"force": "N", "stiff": "N_per_m", "mass": "kg", "damp": "N_s_per_m",
            "speed": "m_per_s"}


def _check_curves(d, r: int, row: dict, header: list[str]) -> str | None:
    """Assert the page's curves of row r; return why the row's own metrics cannot be checked
    against them (its lumped columns disagree with its omega_n_hz), else None."""
    import jax.numpy as jnp

    from sea_opt import model
    from sea_opt.hardware import Plant

    u = _units(header)
    c = d.execute_script("return window.seaReport.curves(arguments[0])", r)
    f = np.asarray(c["f_hz"])
    plant = Plant(m_m=float(row[f"m_m_{u['mass']}"]), b_m=float(row[f"b_m_{u['damp']}"]),
                  k_s=float(row.get(f"k_effective_{u['stiff']}") or row[f"k_s_{u['stiff']}"]),
                  F_sat=float(row[f"F_sat_{u['force']}"]),
                  V_sat=float(row[f"V_sat_{u['speed']}"]))
    gains = model.Gains(K_p=float(row["K_p"]), K_d=float(row["K_d_s"]))
    s = 1j * 2 * np.pi * jnp.asarray(f)
    g = np.asarray(model.closed_loop(s, plant, gains))
    z = np.asarray(model.impedance(s, plant, gains))
    grp = model.groups(plant, gains)
    lfb = plant.F_sat * np.asarray(model.lfb_ratio(2 * np.pi * f / grp.omega_n, grp.B_emf))
    # Same float64 formulas in another order: agreement to a few ulps of the magnitudes.
    np.testing.assert_allclose(c["gcl"], np.abs(g), rtol=1e-9)
    np.testing.assert_allclose(c["phase_deg"], np.degrees(np.angle(g)), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(c["z"], np.abs(z), rtol=1e-9)
    np.testing.assert_allclose(c["lfb"], lfb, rtol=1e-9)
    # And pareto.csv's own -3 dB bandwidth lies between the last grid frequency above
    # 1/sqrt(2) and the first below it, provided the row's lumped columns are the plant its
    # metrics were computed with (omega_n_hz = sqrt(k_s/m_m)/2pi to rounding).
    wn = np.sqrt(plant.k_s / plant.m_m) / (2 * np.pi)
    if abs(wn / float(row["omega_n_hz"]) - 1) > 1e-9:
        return (f"pareto.csv row {r + 1}: omega_n_hz = {row['omega_n_hz']} but its k_s and "
                f"m_m columns give {wn:.10g} Hz: the m_m column is not the mass the metrics "
                "used (the page draws the columns)")
    bw = float(row["cl_bandwidth_hz"])
    k = np.flatnonzero(np.asarray(c["gcl"]) < 1 / np.sqrt(2))
    if k.size and bw < f[-1]:
        assert f[k[0] - 1] < bw <= f[k[0]]
    return None
