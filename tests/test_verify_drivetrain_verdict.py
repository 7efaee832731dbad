"""A time-domain verdict with backlash and a nonlinear spring table does not move with
verify.substeps (sea_opt.confirm: every verdict is the float64 confirmation's)."""

import numpy as np

from sea_opt import pareto, verify

from .test_study_config import BASE
from .test_verify_drivetrain import setup_of


def test_verdict_with_backlash_and_table_does_not_move_with_substeps(tmp_path):
    # Two leads x 3 k_s x 2 gain targets, with 0.3 mm backlash and a stiffening table: the
    # verdicts are the float64 confirmation's (reference sub-steps), so verify.substeps = 4
    # (the default) and 16 must give the same ones.
    (tmp_path / "spring.csv").write_text(
        "deflection_m,force_N\n-0.004,-600\n-0.001,-60\n0.001,60\n0.004,600\n")
    text = BASE.replace("k_s_count = 8", "k_s_count = 3") + (
        "[verify]\nscenarios = [\"step\"]\nsample_rate_hz = 1000\nstep_horizon_s = 0.1\n"
        "step_overshoot_max = 0.2\nstiction_N = 5\nbacklash_mm = 0.3\n"
        "spring_table = \"spring.csv\"\nreference_runs = 2\n")
    verdicts = []
    for sub in (4, 16):
        s = setup_of(tmp_path, text.replace("[verify]\n", f"[verify]\nsubsteps = {sub}\n"),
                     f"s{sub}.toml")
        index = np.arange(s.space.size)
        _, _, _, f, feas = verify.closed_form(s, index)
        front = index[feas][pareto.non_dominated(f[feas])]
        vr = verify.verify(s, s.verify, index[feas], front)
        verdicts.append((vr.index, vr.passed, vr.margins))
    (i4, p4, g4), (i16, p16, g16) = verdicts
    np.testing.assert_array_equal(i4, i16)
    assert p4.size > 0 and p4.any() and not p4.all()  # some pass, some fail: a real verdict
    np.testing.assert_array_equal(p4, p16)
