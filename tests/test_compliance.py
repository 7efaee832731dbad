"""Energy-optimal compliance (sea_opt.compliance) on every pair of the shipped ankle study:
against a brute-force sweep of 10,000 k_s values through the task kernel and against cvxpy;
the nonlinear spring (sea_opt.nonlinear_spring) against the best linear spring."""

from __future__ import annotations

import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sea_opt import compliance, nonlinear_spring, sweep, task
from sea_opt import rows as row_format
from sea_opt.study import setup as study_setup
from sea_opt.task_profile import sinusoid

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies/ankle-prosthesis.toml"
BRUTE = 10_000


@pytest.fixture(scope="module")
def shipped():
    s = study_setup.setup(tomllib.loads(STUDY.read_text()), STUDY)
    d = task.Drive(**{k: jnp.asarray(v) for k, v in s.space.task.drive.items()})
    prof = task.stack_profiles(list(s.space.task.profiles))
    lo, hi = float(s.space.k_s.min()), float(s.space.k_s.max())
    return s, d, prof, lo, hi, compliance.optimal(d, prof, lo, hi)


def test_optimal_k_s_matches_a_brute_force_sweep_on_every_pair(shipped):
    s, d, prof, lo, hi, opt = shipped
    k = np.geomspace(lo, hi, BRUTE)
    step = k[1] / k[0] - 1  # 0.069 % between neighbours over the study's three decades
    n_feasible = 0
    for i in range(len(s.space.combos)):
        di = jax.tree_util.tree_map(lambda x, i=i: jnp.full(BRUTE, x[i]), d)
        g, obj, _ = task.evaluate(di, jnp.asarray(k), prof, False)
        e = np.asarray(obj["task_energy_per_cycle"])
        ok = np.all(np.asarray(g) <= 0, axis=1)
        kf = float(opt.k_free[i])
        if lo * (1 + step) < kf < hi / (1 + step):
            # The grid's best is within one grid step of the true minimum: 0.1 % > 0.069 %.
            assert abs(k[np.argmin(e)] / kf - 1) < 1e-3
        if bool(opt.feasible[i]):
            n_feasible += 1
            assert ok.any(), f"pair {i}: the exact interval is feasible, no grid value is"
            best = k[ok][np.argmin(e[ok])]
            assert abs(best / float(opt.k_opt[i]) - 1) < 1e-3
            # The exact optimum is no worse than the grid's (rounding only).
            assert float(opt.energy_opt[i]) <= e[ok].min() * (1 + 1e-12)
        else:
            assert not ok.any(), f"pair {i}: grid values meet limits the exact solve rejects"
    assert n_feasible > 0


def test_jax_and_cvxpy_optima_agree(shipped):
    s, d, prof, lo, hi, opt = shipped
    checked = 0
    infeasible = [i for i in range(len(s.space.combos)) if not bool(opt.feasible[i])]
    # Every pair with a feasible optimum, and two without (cvxpy must call them infeasible).
    for i in [i for i in range(len(s.space.combos)) if bool(opt.feasible[i])] + infeasible[:2]:
        problem, x, k_ref = compliance.cvxpy_problem(d.take(i), prof, lo, hi)
        problem.solve(solver="CLARABEL")
        if not bool(opt.feasible[i]):
            assert problem.status == "infeasible"
            continue
        assert problem.status == "optimal"
        c_cvx = float(x.value) / k_ref
        # Interior-point optimum of a one-variable QP: relative accuracy well below 1e-6.
        assert abs(c_cvx / float(opt.c_opt[i]) - 1) < 1e-6
        checked += 1
    assert checked > 0


def small_drive():
    v = dict(ratio=50.0, efficiency_forward=0.8, efficiency_backward=0.8, inertia=1e-4,
             viscous=1e-4, coulomb=0.0, torque_constant=0.1, resistance=0.3, bus_voltage=48.0,
             current_limit=60.0, peak_torque=4.0, thermal_resistance=0.8,
             winding_time_constant=30.0, ambient_C=25.0, winding_max_C=125.0,
             max_deflection=0.6)
    return task.Drive(**{k: jnp.asarray(x, dtype=jnp.float64) for k, x in v.items()})


def test_nonlinear_spring_spends_no_more_than_the_best_linear_spring():
    # A task with a second harmonic in the torque, so that a nonlinear spring can help.
    base = sinusoid(1.0, 48, 0.3, 60.0, 0.9)
    torque = base.torque + 25.0 * np.sin(4 * np.pi * base.time_s)
    w = 2 * np.pi
    prof_one = type(base)(name="two-harmonic", period_s=1.0, angle=base.angle,
                          velocity=base.velocity, acceleration=base.acceleration, torque=torque,
                          torque_rate=base.torque_rate + 25.0 * 2 * w * np.cos(2 * w * base.time_s),
                          torque_accel=base.torque_accel
                          - 25.0 * (2 * w) ** 2 * np.sin(2 * w * base.time_s))
    prof = task.stack_profiles([prof_one])
    d = small_drive()
    nl = nonlinear_spring.design(d, prof, 20.0, 2e4, knot_count=15)
    lin = nonlinear_spring.design(d, prof, 20.0, 2e4, linear=True)
    assert nl.status == lin.status == "optimal"
    # The linear spring lies in the nonlinear problem's feasible set: the table's optimum can
    # only be lower, up to the solver's relative tolerance (1e-8, well inside 1e-6).
    assert nl.energy_J <= lin.energy_J * (1 + 1e-6)
    assert np.all(nl.tangent_stiffness >= 20.0 * (1 - 1e-6))
    # The best linear spring is the closed-form constrained optimum of sea_opt.compliance
    # (same model; its thermal limit is not the binding one here).
    opt = compliance.optimal_one(d, prof, 20.0, 2e4)
    assert lin.energy_J == pytest.approx(float(opt.energy_opt), rel=1e-6)


def test_sweep_margins_and_objectives_carry_the_task(shipped):
    s, d, prof, *_ = shipped
    names = s.constraint_names
    assert names[-4:] == task.TASK_CONSTRAINTS
    rng = np.random.default_rng(7)
    index = np.sort(rng.choice(s.space.size, 16, replace=False))
    _, margins, _ = sweep.evaluate_indices(s, index)
    ic, ik, _, _ = s.space.unravel(index)
    want, _, _ = task.evaluate(d.take(jnp.asarray(ic)), jnp.asarray(s.space.k_s[ik]), prof,
                               s.space.task.quadrant_efficiency)
    # The sweep's kernel calls the same one-candidate task kernel: identical up to rounding.
    np.testing.assert_allclose(margins[:, -4:], np.asarray(want), rtol=1e-12, atol=1e-15)


def test_a_linear_table_through_the_full_model_is_the_linear_spring():
    prof = task.stack_profiles([sinusoid(1.1, 64, 0.3, 60.0, 0.9),
                                sinusoid(0.9, 64, 0.2, 80.0, 1.3)])
    d = small_drive()
    d = task.Drive(**{**vars(d), "efficiency_backward": jnp.asarray(0.6),
                      "coulomb": jnp.asarray(0.02)})
    knots = nonlinear_spring.torque_knots(prof, 9)
    k = 350.0
    g_tab, s_tab = nonlinear_spring.evaluate_table(d, prof, knots, knots / k)
    g_lin, _, s_lin = task.evaluate_one(d, jnp.asarray(k), prof)
    # Interpolating a straight line is exact and the spectral derivative of c τ is c τ̇ for a
    # sampled sinusoid: the two paths agree to rounding.
    np.testing.assert_allclose(np.asarray(g_tab), np.asarray(g_lin), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s_tab["energy_regen"]),
                               np.asarray(s_lin["energy_regen"]), rtol=1e-9)


def test_pareto_rows_carry_the_task_objectives(shipped):
    s = shipped[0]
    index = np.arange(0, s.space.size, s.space.size // 7)
    header, rows = row_format.design_rows(s, index)
    _, _, _, f = sweep.evaluate_indices(s, index, with_objectives=True)
    col = header.index("task_energy_per_cycle_J")
    got = np.array([float(r[col]) for r in rows])
    want = f[:, s.objectives.index("task_energy_per_cycle")]
    # Same kernel, text written as the shortest round-trip float: equal to rounding.
    np.testing.assert_allclose(got, want, rtol=1e-12)
