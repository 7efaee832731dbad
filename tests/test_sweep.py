"""The design sweep end to end on small spaces: front by brute force, determinism, atomicity."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

from sea_opt import kernel, pareto, sweep
from sea_opt.cli import main
from sea_opt.study import load_config, outputs
from sea_opt.study import setup as study_setup

from .test_study_config import BASE


def small(tmp_path, text=BASE):
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


def test_front_is_exactly_the_non_dominated_feasible_set(tmp_path):
    p = small(tmp_path, BASE.replace('motors = ["kollmorgen-tbm-6025-a"]', 'motors = "all"')
              .replace("k_s_count = 8", "k_s_count = 12")
              .replace('names = ["actuator_mass", "large_force_bandwidth"]',
                       'names = ["actuator_mass", "large_force_bandwidth", "impedance_max"]'))
    s = study_setup.setup(load_config(p), p)
    res = sweep.run_sweep(s, keep_candidates=True)
    _, margins, status = sweep.evaluate_indices(s, np.arange(s.space.size))
    feasible = (status == 0) & np.all(margins <= 0, axis=1)
    assert res.n_feasible == int(feasible.sum()) > 0
    # Objectives in minimization form for every feasible candidate, straight from the kernel.
    e = kernel.evaluate_grid_batch(s.problem, s.axes, jnp.arange(s.space.size))
    f, feas = np.asarray(e.objectives), np.asarray(e.feasible)
    assert np.array_equal(feas, feasible)
    fi = np.flatnonzero(feasible)
    F = f[fi]
    on_front = np.isin(fi, res.front_index)
    for i in range(len(fi)):  # brute force over the feasible set
        dominated = np.any(np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1))
        assert dominated != on_front[i]
    assert np.all(feasible[res.front_index])
    # The streamed (chunked) front equals the one-shot filter.
    assert np.array_equal(np.sort(fi[pareto.non_dominated(F)]), res.front_index)


def test_chunking_does_not_change_the_front(tmp_path):
    p = small(tmp_path)
    a = sweep.run_sweep(study_setup.setup(load_config(p, ["outputs.chunk_size=7"]), p))
    b = sweep.run_sweep(study_setup.setup(load_config(p, ["outputs.chunk_size=100000"]), p))
    assert np.array_equal(a.front_index, b.front_index)
    assert a.violations == b.violations


def test_outputs_deterministic_and_complete(tmp_path):
    p = small(tmp_path, BASE.replace("plots = false", "plots = true"))
    for out in ("a", "b"):
        assert main(["run", str(p), "--out", str(tmp_path / out), "--quiet"]) == 0
    a = (tmp_path / "a" / "pareto.csv").read_bytes()
    b = (tmp_path / "b" / "pareto.csv").read_bytes()
    assert a == b and a.count(b"\n") > 1
    files = {f.name for f in (tmp_path / "a").iterdir()}
    assert {"summary.json", "pareto.csv", "ks_intervals.csv", "pareto.png", "ks_intervals.png",
            "bode.png", "lfb.png", "report.html", "report_points.json"} <= files
    for name in ("report.html", "report_points.json", "pareto.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["candidates"] == 1 * 2 * 8 * 2 * 1
    assert set(summary["violations"]) == set(kernel.CONSTRAINT_NAMES)
    assert summary["front_size"] == a.count(b"\n") - 1


def test_failure_mid_run_leaves_previous_results(tmp_path, monkeypatch):
    p = small(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}

    def boom(*a, **k):
        raise RuntimeError("injected failure while writing results")

    monkeypatch.setattr(outputs, "intervals_csv", boom)  # fails inside the atomic directory
    with pytest.raises(RuntimeError, match="injected"):
        main(["run", str(p), "--out", str(out), "--quiet", "--set", "spring.k_s_count=4"])
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".out.")]


def test_rotary_study_runs(tmp_path):
    text = """
[study]
name = "rot"
actuator = "rotary"
[parts]
motors = ["kollmorgen-tbm-6013-a"]
[transmission]
gearboxes = ["harmonic-csf-17-50"]
efficiency_assumed = 0.75
[spring]
k_s_min_N_m_per_rad = 10
k_s_max_N_m_per_rad = 1e4
k_s_count = 10
[gains]
omega_c_hz = [20]
zeta_c = [0.7]
[requirements]
torque_required_N_m = 20
operational_bandwidth_hz = 2
[objectives]
names = ["impedance_max", "large_force_bandwidth"]
[outputs]
plots = false
"""
    p = small(tmp_path, text)
    s = study_setup.setup(load_config(p), p)
    combo = s.space.combos[0]
    # F_sat = eta tau_peak N = 0.75 * 1.37 * 50 N m (datasheet Tp 1.37 N m, ratio 50).
    assert combo.F_sat == pytest.approx(0.75 * 1.37 * 50, rel=1e-12)
    assert combo.m_m == pytest.approx((1.41e-5 + 7.9e-6) * 50**2, rel=1e-12)
    res = sweep.run_sweep(s)
    assert res.n == 10 and res.front_index.size >= 1


def test_sampled_loop_stability_constraint(tmp_path):
    rollout = pytest.importorskip("sea_opt.rollout")
    p = small(tmp_path, BASE + "[controller]\nsample_rate_hz = 200\n")
    s = study_setup.setup(load_config(p), p)
    assert s.constraint_names[-1] == "sampled_loop_stability"
    idx = np.arange(s.space.size)
    _, margins, _ = sweep.evaluate_indices(s, idx)
    ic, ik, i1, i2 = s.space.unravel(idx)
    from sea_opt import model
    from sea_opt.hardware import Plant

    a = s.space.combo_arrays
    for j in range(0, idx.size, 5):
        plant = Plant(m_m=a["m_m"][ic[j]], b_m=a["b_m"][ic[j]], k_s=s.space.k_s[ik[j]],
                      F_sat=a["F_sat"][ic[j]], V_sat=a["V_sat"][ic[j]])
        gains = model.gains_for(plant, s.space.g1[i1[j]], s.space.g2[i2[j]])
        mat = np.asarray(rollout.sampled_loop_matrix(plant, gains, s.controller))
        radius = np.max(np.abs(np.linalg.eigvals(mat)))  # numpy's LAPACK as the oracle
        assert margins[j, -1] == pytest.approx(radius - 1.0, abs=1e-9)
    res = sweep.run_sweep(s)
    assert res.violations["sampled_loop_stability"] > 0  # stiff springs at 200 Hz go unstable


def test_design_space_hash_follows_the_catalog_figures(tmp_path):
    import dataclasses

    p = small(tmp_path)
    a = study_setup.setup(load_config(p), p).space
    b = study_setup.setup(load_config(p), p).space
    assert sweep.design_space_hash(a) == sweep.design_space_hash(b)
    # A catalog row behind the same names changes (say a corrected rotor inertia): the
    # config hash cannot see it, the design-space hash must.
    combos = list(a.combos)
    combos[0] = dataclasses.replace(combos[0], m_m=combos[0].m_m * (1 + 1e-12))
    changed = dataclasses.replace(a, combos=tuple(combos))
    assert sweep.design_space_hash(changed) != sweep.design_space_hash(a)
