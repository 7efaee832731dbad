"""Time-domain verdicts that do not move with the step size (sea_opt.confirm): a handful of
designs placed at a limit get the same confirmed metrics and verdicts whatever the screen's
sub-step count, although the screen's own values move."""

import dataclasses

import numpy as np
import pytest

from sea_opt import sweep, verify
from sea_opt.study import load_config
from sea_opt.study import setup as study_setup

from .test_study_config import BASE

VERIFY = ("[verify]\nsample_rate_hz = 1000\ndelay_samples = 1\nquantization_N = 2.5\n"
          "stiction_N = 40\ncoulomb_N = 30\nscenarios = [\"step\", \"stiction\"]\n"
          "reference_substeps = 8\nreference_runs = 4\nstiction_horizon_s = 0.2\n"
          "step_horizon_s = 0.05\n")


@pytest.fixture(scope="module")
def near_limit(tmp_path_factory):
    """Six feasible designs and settings whose static-error limit sits at their median."""
    p = tmp_path_factory.mktemp("confirm") / "study.toml"
    p.write_text(BASE + VERIFY)
    s = study_setup.setup(load_config(p), p)
    res = sweep.run_sweep(s, collect_feasible=1000)
    idx = np.sort(res.feasible_index)[:6]
    cols = verify._plants(s, idx)
    keys = idx.astype(np.uint32)
    st = verify.screen_and_confirm(s.verify, cols, keys)
    limit = float(np.median(st["met"]["static_error"]))
    vs = dataclasses.replace(s.verify, static_error_max=limit, screen_band=0.5)
    return s, vs, cols, keys


def test_verdicts_do_not_move_with_the_screen_step(near_limit):
    s, vs, cols, keys = near_limit
    out = {}
    for n in (1, 4):
        v = dataclasses.replace(vs, controller=dataclasses.replace(vs.controller, substeps=n))
        out[n] = verify.screen_and_confirm(v, cols, keys)
    a, b = out[1], out[4]
    # Every design sits within the band of the static-error limit, so all are confirmed and
    # their reported numbers are the confirmation's: bitwise the same at either screen step.
    assert a["confirmed"].all() and b["confirmed"].all()
    np.testing.assert_array_equal(a["G"], b["G"])
    for k in a["met"]:
        np.testing.assert_array_equal(a["met"][k], b["met"][k])
    j = vs.constraint_names.index("rollout_static_error")
    assert (a["G"][:, j] > 0).any() and (a["G"][:, j] <= 0).any()  # the limit splits them
    # The screens themselves disagree (the step-size dependence this removes).
    r1, _, _ = verify.rollout_columns(dataclasses.replace(
        vs, controller=dataclasses.replace(vs.controller, substeps=1)), cols, keys)
    r4, _, _ = verify.rollout_columns(dataclasses.replace(
        vs, controller=dataclasses.replace(vs.controller, substeps=4)), cols, keys)
    assert not np.array_equal(r1["stiction"]["max_error_N"], r4["stiction"]["max_error_N"])


def test_confirmed_static_error_within_its_band_of_a_finer_reference(near_limit):
    """The confirmed mean agrees with a 4x finer float64 reference (more runs) within the
    statistical band the confirmation states: 3 combined standard errors (a 3-sigma bound on
    the difference of two independent means), plus 1 % for the step's first-order error."""
    s, vs, cols, keys = near_limit
    a = verify.screen_and_confirm(vs, cols, keys)
    fine = dataclasses.replace(vs, reference_substeps=4 * vs.reference_substeps,
                               reference_runs=8, screen_band=np.inf)
    b = verify.screen_and_confirm(fine, cols, keys + np.uint32(7919))
    ea, eb = a["met"]["static_error"], b["met"]["static_error"]
    se = np.sqrt(a["met"]["static_error_spread"] ** 2 / vs.reference_runs
                 + b["met"]["static_error_spread"] ** 2 / fine.reference_runs)
    assert np.all(np.abs(ea - eb) <= 3 * se + 0.01 * eb)
    # The deterministic step overshoot converges: within 1 % of the step amplitude's scale.
    np.testing.assert_allclose(a["met"]["step_overshoot"], b["met"]["step_overshoot"],
                               atol=0.01)


def test_exact_margins_need_only_their_rounding_band():
    """A spectral-radius margin is the same at any sub-step count, so a design that is
    clearly inside every time-stepped limit is not re-run for a radius 1e-3 below 1, but is
    for one within 1e-4 (float32's rounding of the radius is about 1e-6)."""
    from sea_opt import confirm

    names = ("rollout_step_overshoot", "rollout_sampled_stability", "coupled_stability")
    vs = dataclasses.make_dataclass("VS", ["constraint_names", "screen_band", "objectives"])(
        names, 0.5, ())
    G = np.array([[-0.9, -1e-3, -0.2],     # clear: exact margins beyond 1e-4
                  [-0.9, -5e-5, -0.2],     # sampled radius within 1e-4 of 1: confirm
                  [-0.9, -1e-3, -5e-5],    # coupled radius within 1e-4 of 1: confirm
                  [-0.4, -0.9, -0.9],      # overshoot within the 0.5 band: confirm
                  [-0.9, 0.01, -0.9]])     # failing: confirm
    np.testing.assert_array_equal(confirm.needs_confirmation(vs, G),
                                  [False, True, True, True, True])
