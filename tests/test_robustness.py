"""Bad sizes and edge cases across the commands: one message naming the key or flag, exit 2,
refused before anything large is allocated; zero-feasible studies finish and explain;
above-Nyquist commands are refused; messages stay plain (BOM, checkpoints, flags, Ctrl-C)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from sea_opt import batching, checkpoint
from sea_opt.cli import main, plain_numbers

from .test_study_config import BASE

ROOT = Path(__file__).resolve().parent.parent
HUGE_INT = "1" + "0" * 400
VERIFY = "[verify]\nsample_rate_hz = 1000\ndelay_samples = 1\n"
DESIGN = ["--m-m-kg", "128", "--b-m-N-s-per-m", "635", "--k-s-N-per-m", "315000",
          "--F-sat-N", "1350", "--V-sat-m-per-s", "0.25", "--K-p", "15", "--K-d-s", "0.002"]


def _refused(capsys, argv, *needles, out: Path | None = None):
    """main(argv) exits 2 with one line naming every needle, quickly and without a large
    allocation (tracemalloc sees NumPy's buffers), and writes nothing at `out`."""
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        code = main(argv)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err
    # 200 MB: the refused sizes would need GiB to PiB; ordinary set-up stays far below it
    assert peak < 200e6
    # 60 s: set-up only (config, catalog, a JAX import) on a loaded 2-core machine
    assert elapsed < 60
    if out is not None:
        assert not out.exists()
    return err


def _study(tmp_path, text=BASE):
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,sets,needle", [
    (BASE, ["spring.k_s_count=1000000000"], "spring.k_s_count"),
    (BASE, ["spring.k_s_count=100000000000000000000000"], "spring.k_s_count"),
    (BASE.replace("k_s_count = 8", f"k_s_count = {HUGE_INT}"), [], "spring.k_s_count"),
    (BASE.replace("nut_mass_g = 100", f"nut_mass_g = {HUGE_INT}"), [],
     "transmission.nut_mass_g"),
    (BASE + VERIFY, ["verify.substeps=1000000000"], "verify.substeps"),
    (BASE + VERIFY, ["verify.delay_samples=100000000"], "verify.delay_samples"),
    (BASE + "[controller]\nsample_rate_hz = 1000\ndelay_samples = 100000000\n", [],
     "controller.delay_samples"),
])
def test_study_sizes_refused(tmp_path, capsys, text, sets, needle):
    out = tmp_path / "out"
    argv = ["run", str(_study(tmp_path, text)), "--out", str(out), "--quiet"]
    for s in sets:
        argv += ["--set", s]
    _refused(capsys, argv, needle, "study.toml", out=out)


@pytest.mark.parametrize("extra,needles", [
    (["--substeps", "1000000000"], ["--substeps 1000000000", "memory"]),
    (["--delay-samples", "100000000"], ["--delay-samples 100000000", "memory"]),
    (["--substeps", "5000"], ["--substeps 5000", "at most 1000"]),
])
def test_simulate_sizes_refused(tmp_path, capsys, extra, needles):
    out = tmp_path / "t.csv"
    _refused(capsys, ["simulate", *DESIGN, "--amplitude-N", "100", "--out", str(out), *extra],
             *needles, out=out)


def test_design_file_huge_integer(tmp_path, capsys):
    design = tmp_path / "d.toml"
    design.write_text(f"[plant]\nm_m_kg = {HUGE_INT}\n")
    out = tmp_path / "t.csv"
    _refused(capsys, ["simulate", "--design", str(design), "--amplitude-N", "100",
                      "--out", str(out)], "plant.m_m_kg", "d.toml", out=out)


def _log(path: Path, t: np.ndarray) -> Path:
    u = np.where(t > t[len(t) // 4], 100.0, 0.0)
    rows = "\n".join(f"{float(a)!r},{float(b)!r},{0.9 * float(b)!r}"
                     for a, b in zip(t, u, strict=True))
    path.write_text("t,F_m_cmd,F_l\n" + rows + "\n")
    return path


def test_fit_sizes_refused(tmp_path, capsys):
    t = np.arange(200) * 1e-3
    log = _log(tmp_path / "log.csv", t)
    base = ["fit", str(log), "--k-s-N-per-m", "2e4", "--quiet"]
    _refused(capsys, [*base, "--step-ms", "1e-9"], "--step-ms 1e-09", "larger --step-ms")
    gap = _log(tmp_path / "gap.csv", np.where(np.arange(200) < 100, t, t + 1e6))
    _refused(capsys, ["fit", str(gap), "--k-s-N-per-m", "2e4", "--quiet"], "gap.csv",
             "time column", "gap")
    _refused(capsys, [*base, "--scale", "F_l=1e308"], "F_l", "--scale F_l=1e+308")
    _refused(capsys, [*base, "--scale", "F_l=1e200"], "F_l", "--scale F_l=1e+200")


def test_motor_row_of_1e308_is_named(tmp_path, capsys):
    import csv

    shipped = (ROOT / "sea_opt" / "catalog" / "motors.csv").read_text().splitlines()
    header, row = next(csv.reader([shipped[0]])), next(csv.reader([shipped[1]]))
    row[0] = "huge-speed"
    row[header.index("no_load_speed_rpm")] = "1e308"
    parts = tmp_path / "parts.csv"
    with open(parts, "w", newline="") as fh:
        csv.writer(fh).writerows([header, row])
    text = BASE.replace('motors = ["kollmorgen-tbm-6025-a"]',
                        'motors = ["huge-speed"]\nmotors_csv = "parts.csv"\nuse_catalog = false')
    out = tmp_path / "out"
    _refused(capsys, ["run", str(_study(tmp_path, text)), "--out", str(out), "--quiet"],
             "huge-speed", "parts.csv", "V_sat", out=out)


# ---------------------------------------------------------------------------------------------
# Zero feasible designs


def test_zero_feasible_study_finishes_and_names_the_constraint(tmp_path, capsys):
    """Peak force 1e6 N is beyond every F_sat: the study (with [verify]) writes its summary
    and plots and says peak_force emptied each (motor, transmission) pair."""
    text = (BASE.replace("operational_bandwidth_hz = 5",
                         "operational_bandwidth_hz = 5\npeak_force_N = 1e6")
            .replace("plots = false", "plots = true") + VERIFY)
    out = tmp_path / "out"
    assert main(["run", str(_study(tmp_path, text)), "--out", str(out)]) == 0
    console = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["feasible"] == 0 and summary["front_size"] == 0
    block = summary["nothing_feasible"]
    assert block["overall"]["emptied_by"] == ["peak_force"]
    assert set(block["per_pair"]) == {"kollmorgen-tbm-6025-a + lead 2 mm",
                                      "kollmorgen-tbm-6025-a + lead 5 mm"}
    for pair in block["per_pair"].values():
        assert pair["emptied_by"] == ["peak_force"] and pair["valid"] == 16
    assert "every valid candidate violates peak_force" in console
    assert (out / "pareto.csv").exists() and (out / "ks_intervals.png").exists()


# ---------------------------------------------------------------------------------------------
# Nyquist


@pytest.mark.parametrize("scenario,needle", [
    (["--scenario", "sine", "--frequency-hz", "500"], "--frequency-hz 500"),
    (["--scenario", "sine", "--frequency-hz", "900"], "--frequency-hz 900"),
    (["--scenario", "chirp", "--f0-hz", "1", "--f1-hz", "600"], "--f1-hz 600"),
])
def test_simulate_refuses_commands_above_nyquist(tmp_path, capsys, scenario, needle):
    out = tmp_path / "t.csv"
    _refused(capsys, ["simulate", *DESIGN, "--amplitude-N", "100", "--sample-rate-hz", "1000",
                      *scenario, "--out", str(out)], needle, "Nyquist", out=out)


def test_verify_sine_above_nyquist_refused(tmp_path, capsys):
    out = tmp_path / "out"
    _refused(capsys, ["run", str(_study(tmp_path, BASE + VERIFY)), "--out", str(out), "--quiet",
                      "--set", "verify.sine_frequency_hz=600"], "verify.sine_frequency_hz",
             "Nyquist", out=out)


# ---------------------------------------------------------------------------------------------
# Messages


def test_bom_in_csv_header_is_stripped(tmp_path):
    src, out = tmp_path / "c.csv", tmp_path / "m.csv"
    src.write_bytes("\ufeffm_m,b_m,k_s,K_p,K_d,F_sat,V_sat\n128,600,315000,15,0.002,1350,0.25\n"
                    .encode("utf-8"))
    assert main(["evaluate", str(src), "--out", str(out), "--quiet", "--force-required", "750",
                 "--stiction-force", "50", "--impedance-band-hz", "5"]) == 0
    assert out.read_text(encoding="utf-8").startswith("m_m,b_m")


def test_plain_numbers_in_messages():
    assert plain_numbers(f"got {np.float64(0.1)!r}, {np.int64(3)!r}, {np.True_!r}") == \
        "got 0.1, 3, True"


def test_not_a_checkpoint(tmp_path, capsys):
    out = tmp_path / "out"
    np.save(checkpoint.path_for(out), np.array([{"a": 1}], dtype=object), allow_pickle=True)
    Path(str(checkpoint.path_for(out)) + ".npy").rename(checkpoint.path_for(out))
    err = _refused(capsys, ["run", str(_study(tmp_path)), "--out", str(out), "--quiet",
                            "--resume"], "not a sea-opt checkpoint")
    assert "pickle" not in err


def test_flag_error_is_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "x.csv", "--out", "y.csv", "--force-required", "abc",
              "--stiction-force", "1", "--impedance-band-hz", "1"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "--force-required" in err and "sea-opt evaluate --help" in err


def test_set_into_a_section_the_file_omits(tmp_path):
    text = BASE.replace("[outputs]\nplots = false\n", "")
    out = tmp_path / "out"
    assert main(["run", str(_study(tmp_path, text)), "--out", str(out), "--quiet",
                 "--set", "outputs.plots=false"]) == 0
    assert not list(out.glob("*.png"))


def test_ctrl_c_mid_sweep_writes_a_checkpoint_and_says_how_to_resume(tmp_path, capsys,
                                                                      monkeypatch):
    study = _study(tmp_path, BASE.replace("k_s_count = 8", "k_s_count = 400"))
    out = tmp_path / "out"
    real_fetch = batching.fetch
    calls = []

    def fetch_then_sigint(x):
        calls.append(1)
        if len(calls) == 2:
            signal.raise_signal(signal.SIGINT)  # as a user's Ctrl-C, during chunk 2
        return real_fetch(x)

    monkeypatch.setattr(batching, "fetch", fetch_then_sigint)
    code = main(["run", str(study), "--out", str(out), "--quiet",
                 "--set", "outputs.chunk_size=100"])
    err = capsys.readouterr().err
    assert code == 130
    assert "checkpoint written to" in err and "--resume" in err and "Traceback" not in err
    assert checkpoint.path_for(out).exists() and not out.exists()
    assert checkpoint.read_meta(checkpoint.path_for(out))["next_start"] == 200
    monkeypatch.setattr(batching, "fetch", real_fetch)
    assert main(["run", str(study), "--out", str(out), "--quiet", "--resume",
                 "--set", "outputs.chunk_size=100"]) == 0
    assert json.loads((out / "summary.json").read_text())["resumed_from_candidate"] == 200


def test_no_runtime_warning_reaches_the_user(tmp_path, recwarn):
    src, out = tmp_path / "c.csv", tmp_path / "m.csv"
    src.write_text("m_m,b_m,k_s,K_p,K_d,F_sat,V_sat\n1e39,600,315000,15,0.002,1350,0.25\n")
    assert main(["evaluate", str(src), "--out", str(out), "--quiet", "--precision", "float32",
                 "--force-required", "750", "--stiction-force", "50",
                 "--impedance-band-hz", "5"]) == 0
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin"})


def test_help_and_catalog_do_not_import_jax():
    """Startup: --help and catalog answer without importing JAX (JAX alone takes ~1 s)."""
    r = _python("import sys\nfrom sea_opt.cli import main\n"
                "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
                "main(['catalog'])\nassert 'jax' not in sys.modules, 'jax imported'\n"
                "import sea_opt, jax\n"
                "print(jax.tree_util.tree_leaves(sea_opt.Plant(1., 2., 3., 4., 5.)))")
    assert r.returncode == 0, r.stderr
    assert "[1.0, 2.0, 3.0, 4.0, 5.0]" in r.stdout  # Plant still a pytree once JAX arrives


def test_catalog_into_a_closed_pipe():
    r = subprocess.run(f"{sys.executable} -m sea_opt.cli catalog --sources | head -1",
                       shell=True, capture_output=True, text=True, cwd=ROOT, timeout=120,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.stdout.startswith("motors (") and "Traceback" not in r.stderr
    assert "BrokenPipe" not in r.stderr
