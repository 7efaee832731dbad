"""Design-sweep config errors: exit 2, one message naming file and key, nothing written."""

import pytest

from sea_opt.cli import main

BASE = """
[study]
name = "tiny"
[parts]
motors = ["kollmorgen-tbm-6025-a"]
[transmission]
leads_mm = [2, 5]
screw_diameter_mm = 12
screw_length_mm = 200
nut_mass_g = 100
[spring]
k_s_min_N_per_m = 1e4
k_s_max_N_per_m = 1e7
k_s_count = 8
[gains]
omega_c_hz = [20, 35]
zeta_c = [0.7]
[requirements]
force_required_N = 300
operational_bandwidth_hz = 5
[objectives]
names = ["actuator_mass", "large_force_bandwidth"]
[outputs]
plots = false
"""


def write(tmp_path, text):
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


def run_bad(tmp_path, capsys, text, *extra):
    p = write(tmp_path, text)
    out = tmp_path / "out"
    code = main(["run", str(p), "--out", str(out), "--quiet", *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert not out.exists()
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    return err


@pytest.mark.parametrize("edit,needle", [
    (("k_s_count = 8", "k_s_cont = 8"), "spring.k_s_cont"),                    # misspelled
    (("k_s_count = 8", "k_s_count = 8\nk_s_count_x = 1"), "spring.k_s_count_x"),  # unknown
    (("k_s_count = 8", 'k_s_count = "eight"'), "spring.k_s_count"),             # wrong type
    (("force_required_N = 300\n", ""), "requirements.force_required_N"),         # missing
    (("nut_mass_g = 100", "nut_mass_g = -1"), "transmission.nut_mass_g"),        # impossible
    (("k_s_min_N_per_m = 1e4", "k_s_min_N_per_m = 1e8"), "spring.k_s_min_N_per_m"),
    (('leads_mm = [2, 5]', 'leads_mm = [2, 0]'), "transmission.leads_mm"),
    (("zeta_c = [0.7]", "zeta_c = [0.7]\nK_p = [1]"), "gains.K_p"),
    (('names = ["actuator_mass", "large_force_bandwidth"]', 'names = ["mass"]'),
     "objectives.names"),
    (('motors = ["kollmorgen-tbm-6025-a"]', 'motors = ["no-such-motor"]'), "parts.motors"),
    (("[outputs]", "[output]"), "[output]"),
    (("[outputs]", "[verify]\nscreen_above_designs = -1\n\n[outputs]"),
     "verify.screen_above_designs"),
    (("[outputs]", "[verify]\nscreen_above_designs = 2.5\n\n[outputs]"),
     "verify.screen_above_designs"),
])
def test_bad_config_names_the_key(tmp_path, capsys, edit, needle):
    err = run_bad(tmp_path, capsys, BASE.replace(*edit))
    assert needle in err and "study.toml" in err


def test_bad_set_override(tmp_path, capsys):
    err = run_bad(tmp_path, capsys, BASE, "--set", "spring.k_s_count=0")
    assert "spring.k_s_count" in err


def test_set_override_applies_and_runs(tmp_path, capsys):
    p = write(tmp_path, BASE)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet", "--set",
                 "spring.k_s_count=3"]) == 0
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["spring"]["k_s_count"] == 3
    assert summary["candidates"] == 1 * 2 * 3 * 2 * 1


def test_bad_user_parts_file(tmp_path, capsys):
    parts = tmp_path / "parts.csv"
    from sea_opt.catalog import MOTOR_COLUMNS

    row = ["x", "m", "p", "housed", "24", "abc", "10", "100", "200", "b", "3000", "s", "100",
           "", "", "src", ""]
    row += [""] * (len(MOTOR_COLUMNS) - len(row))  # the optional thermal/doubtful columns
    parts.write_text(",".join(MOTOR_COLUMNS) + "\n" + ",".join(row) + "\n")
    err = run_bad(tmp_path, capsys, BASE.replace('[transmission]',
                                                 'motors_csv = "parts.csv"\n[transmission]'))
    assert "parts.csv" in err and "row 2" in err and "rotor_inertia_g_cm2" in err


def test_bad_controller_key(tmp_path, capsys):
    err = run_bad(tmp_path, capsys, BASE + "[controller]\nsample_rate_hz = 1000\n"
                  "delay_samples = -1\n")
    assert "controller.delay_samples" in err
