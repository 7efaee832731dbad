"""Time-domain verdicts that do not move with the step size (sea_opt.confirm): a handful of
designs placed at a limit get the same confirmed metrics and verdicts whatever the screen's
sub-step count, although the screen's own values move."""

import dataclasses

import numpy as np
import pytest

from sea_opt import confirm, sweep, verify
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
    # screen_above_designs=0: six designs screened (by default so few are all confirmed)
    vs = dataclasses.replace(s.verify, static_error_max=limit, screen_band=0.5,
                             screen_above_designs=0)
    return s, vs, cols, keys


def test_verdicts_do_not_move_with_the_screen_step(near_limit):
    s, vs, cols, keys = near_limit
    out, full = {}, {}
    for n in (1, 4):
        v = dataclasses.replace(vs, controller=dataclasses.replace(vs.controller, substeps=n))
        out[n] = verify.screen_and_confirm(v, cols, keys)
        full[n] = verify.screen_and_confirm(v, cols, keys,
                                            front_rows=lambda G, met, ok: np.arange(len(ok)))
    a, b = out[1], out[4]
    # The limit splits the designs: each ramp within the band of it is confirmed (one
    # screened more than the band inside or past it stands as screened), and the verdicts and
    # the confirmed ramps' numbers are bitwise the same at either screen step. (The step
    # scenario, clear of its limit, may stay screened.)
    np.testing.assert_array_equal(np.all(a["G"] <= 0, axis=1), np.all(b["G"] <= 0, axis=1))
    da, db = a["scenario_confirmed"]["stiction"], b["scenario_confirmed"]["stiction"]
    assert (da & db).sum() >= 3
    js = vs.constraint_names.index("rollout_static_error")
    for st, d in ((a, da), (b, db)):  # a ramp left screened is clear of the band
        assert np.all(np.abs(st["G"][~d, js]) >= vs.screen_band)
    for k in ("static_error", "static_error_spread"):
        np.testing.assert_array_equal(a["met"][k][da & db], b["met"][k][da & db])
    # Rows the caller names (the front) are confirmed in every scenario: every number the
    # same at either screen step.
    assert full[1]["confirmed"].all() and full[4]["confirmed"].all()
    np.testing.assert_array_equal(full[1]["G"], full[4]["G"])
    for k in full[1]["met"]:
        np.testing.assert_array_equal(full[1]["met"][k], full[4]["met"][k])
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
    every = lambda G, met, ok: np.arange(len(ok))  # noqa: E731  (confirm every scenario)
    a = verify.screen_and_confirm(vs, cols, keys, front_rows=every)
    fine = dataclasses.replace(vs, reference_substeps=4 * vs.reference_substeps,
                               reference_runs=8, screen_band=np.inf)
    b = verify.screen_and_confirm(fine, cols, keys + np.uint32(7919), front_rows=every)
    ea, eb = a["met"]["static_error"], b["met"]["static_error"]
    se = np.sqrt(a["met"]["static_error_spread"] ** 2 / vs.reference_runs
                 + b["met"]["static_error_spread"] ** 2 / fine.reference_runs)
    assert np.all(np.abs(ea - eb) <= 3 * se + 0.01 * eb)
    # The deterministic step overshoot converges: within 1 % of the step amplitude's scale.
    np.testing.assert_allclose(a["met"]["step_overshoot"], b["met"]["step_overshoot"],
                               atol=0.01)


def test_only_the_scenarios_near_a_limit_are_rerun():
    """A scenario is rerun in float64 only where one of its margins is not more than the band
    inside its limit (near it or past it), is NaN, or its screened run diverged, or where it
    orders the front; only a design whose exact spectral radius is at least 1 is rejected
    without reruns. Hand-built margins, band 0.5."""
    from sea_opt import confirm

    names = ("rollout_sampled_stability", "rollout_step_overshoot", "rollout_static_error")
    VS = dataclasses.make_dataclass("VS", ["constraint_names", "screen_band", "objectives",
                                           "scenarios"])
    vs = VS(names, 0.5, (), ("step", "stiction"))
    G = np.array([[-0.1, -0.9, -0.9],     # clear inside both: nothing rerun
                  [-0.1, -0.4, -0.9],     # overshoot within the band: step only
                  [-0.1, -0.9, 0.3],      # static error just past its limit: stiction only
                  [-0.1, -0.9, 0.7],      # static error past +band: stiction still rerun
                  [-0.1, -0.4, np.nan],   # NaN static error: both
                  [np.inf, -0.9, -0.9],   # a screened run diverged (radius below 1): step
                  [0.01, -0.4, -0.4]])    # radius above 1 (exact): rejected, nothing rerun
    radius = np.array([0.9] * 6 + [1.01])
    diverged = {"step": np.array([0, 0, 0, 0, 0, 1, 0], bool), "stiction": np.zeros(7, bool)}
    need = confirm.scenario_needs(vs, G, radius, diverged)
    np.testing.assert_array_equal(need["step"], [0, 1, 0, 0, 1, 1, 0])
    np.testing.assert_array_equal(need["stiction"], [0, 0, 1, 1, 1, 0, 0])
    # With the static error as an objective, every design that may pass reruns the ramp.
    need = confirm.scenario_needs(dataclasses.replace(vs, objectives=("rollout_static_error",)),
                                  G, radius, diverged)
    np.testing.assert_array_equal(need["stiction"], [1, 1, 1, 1, 1, 1, 0])


def test_a_design_confirms_the_same_whichever_designs_share_its_batch(near_limit):
    """The confirmation runs in batches of one fixed shape, so a design's float64 numbers do
    not depend on which other designs the screen sent with it (what keeps pareto.csv
    byte-identical across screen settings); padded trajectory batches give the unpadded
    trajectories."""
    from sea_opt import confirm

    s, vs, cols, keys = near_limit
    ctl, sensor = confirm.reference_settings(vs)
    batch = confirm.confirmation_batch(vs)  # the confirmation's own compiled program

    def run(rows, **kw):
        sub = {k: np.asarray(v)[rows] for k, v in cols.items()}
        return verify.rollout_columns(vs, sub, keys[rows], controller=ctl, dtype=np.float64,
                                      sensor=sensor, batch=batch, with_radius=False,
                                      trajectory_program=True, **kw)

    a, _, _ = run(np.arange(6))
    b, _, _ = run(np.array([4, 1]))
    for f in a["stiction"]:
        np.testing.assert_array_equal(a["stiction"][f][[4, 1]], b["stiction"][f])
    _, _, t1 = run(np.arange(6), keep_trajectory=True)
    # the six designs again behind a full batch of copies: two batches, the second padded
    rows = np.concatenate([np.arange(batch) % 6, np.arange(6)])
    _, _, t2 = run(rows, keep_trajectory=True)
    for name in t1:
        assert t1[name].F_l.shape == (6, t1[name].t.shape[1])
        assert t2[name].F_l.shape == (batch + 6, t1[name].t.shape[1])
        np.testing.assert_allclose(t2[name].F_l[batch:], t1[name].F_l, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(t2[name].F_l[:6], t1[name].F_l, rtol=1e-12, atol=1e-9)


def test_the_written_rows_do_not_move_with_the_screen_step(near_limit):
    """The stage as a study runs it (sea_opt.verify.verify): the verified front, the closed-
    form front's rejected designs and every number of theirs (pareto.csv and
    time_domain_rejected.csv) are bitwise the same at 1 and 4 screen sub-steps, and every
    scenario of those designs is confirmed."""
    s, vs, _, _ = near_limit
    res = sweep.run_sweep(s, collect_feasible=1000)
    out = {}
    for n in (1, 4):
        v = dataclasses.replace(vs, controller=dataclasses.replace(vs.controller, substeps=n))
        vr = verify.verify(s, v, res.feasible_index, res.front_index)
        front, _ = verify.verified_front(s, vr)
        rej = vr.index[~vr.passed]
        rows = vr.lookup(np.union1d(front, rej[np.isin(rej, res.front_index)]))
        assert vr.confirmed[rows].all()
        out[n] = (front, rows, vr)
    (f1, r1, a), (f4, r4, b) = out[1], out[4]
    np.testing.assert_array_equal(f1, f4)
    np.testing.assert_array_equal(r1, r4)
    assert f1.size and (~a.passed).any()
    np.testing.assert_array_equal(a.margins[r1], b.margins[r4])
    for k in a.metrics:
        np.testing.assert_array_equal(a.metrics[k][r1], b.metrics[k][r4])
    assert np.isfinite(a.metrics["sampled_passivity_min"][r1]).all()  # every written row


def test_a_contradicted_screen_is_confirmed_for_every_design(near_limit):
    # Hand-built state: the static-error screen was contradicted (its band failed), every
    # other margin held. Every row of the stiction scenario not yet confirmed is returned,
    # except a row the exact spectral radius rejects; the other scenarios get none.
    _, vs, _, _ = near_limit
    names = list(vs.constraint_names)
    n = 5
    holds = np.ones(len(names), bool)
    holds[names.index("rollout_static_error")] = False
    state = {"screen_band_holds_by_margin": holds,
             "scenario_confirmed": {sc: np.zeros(n, bool) for sc in vs.scenarios}}
    state["scenario_confirmed"]["stiction"][1] = True
    radius = np.array([0.9, 0.9, 1.2, 0.9, 0.5])  # row 2: sampled loop unstable (exact)
    out = confirm.untrusted_screens(vs, state, radius)
    np.testing.assert_array_equal(out["stiction"], [0, 3, 4])
    assert all(out[sc].size == 0 for sc in vs.scenarios if sc != "stiction")
    state["screen_band_holds_by_margin"] = np.ones(len(names), bool)
    assert all(r.size == 0 for r in confirm.untrusted_screens(vs, state, radius).values())


def test_numbers_do_not_depend_on_the_number_of_threads(near_limit, monkeypatch):
    """The screen's scenarios and the confirmation's fixed-size batches run on as many
    threads as there are cores (sea_opt.parallel); each call computes what it computes
    alone, so one thread and four give the same bits."""
    from sea_opt import parallel

    s, vs, cols, keys = near_limit
    every = lambda G, met, ok: np.arange(len(ok))  # noqa: E731  (confirm every scenario)
    out = {}
    for threads in (1, 4):
        monkeypatch.setattr(parallel, "usable_cores", lambda t=threads: t)
        # two confirmation batches (reference_runs = 4: 64 designs x 4 runs per batch)
        rep = {k: np.tile(np.asarray(v), 12) for k, v in cols.items()}
        out[threads] = verify.screen_and_confirm(vs, rep, np.arange(72, dtype=np.uint32),
                                                 front_rows=every)
    assert out[1]["confirmed"].all() and out[4]["confirmed"].all()
    np.testing.assert_array_equal(out[1]["G"], out[4]["G"])
    for k in out[1]["met"]:
        np.testing.assert_array_equal(out[1]["met"][k], out[4]["met"][k])


def test_ordered_map_keeps_the_order_of_its_inputs():
    import time

    from sea_opt import parallel

    def slow_first(i):  # the first item finishes last
        time.sleep(0.05 if i == 0 else 0.0)
        return i * i

    assert list(parallel.ordered_map(slow_first, range(6), threads=3)) == \
        [i * i for i in range(6)]
    assert list(parallel.ordered_map(slow_first, range(3), threads=1)) == [0, 1, 4]
