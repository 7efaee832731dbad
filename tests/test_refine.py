"""Gradient refinement of the front (sea_opt.refine) and the front-quality measures."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sea_opt import constraints, model, pareto, quality, refine
from sea_opt._types import TWO_PI
from sea_opt.hardware import Plant
from sea_opt.refine import solver as refine_solver
from sea_opt.refine import stages as refine_stages
from sea_opt.study import load_config
from sea_opt.study import setup as study_setup

ROOT = Path(__file__).resolve().parents[1]

# One motor, two leads; LFB against impedance with a binding stiction limit: the front per
# pair is a curve in k_s whose LFB end is the paper's closed-form k_s upper bound.
TEXT = """
[study]
name = "refine-tiny"
[parts]
motors = ["kollmorgen-tbm-6025-a"]
[transmission]
leads_mm = [2, 5]
screw_diameter_mm = 12
screw_length_mm = 200
nut_mass_g = 100
viscous_friction_N_s_per_m = 635
[spring]
k_s_min_N_per_m = 1e4
k_s_max_N_per_m = 1e7
k_s_count = 7
[gains]
omega_c_hz = [20, 35]
zeta_c = [0.7, 1.0]
[requirements]
force_required_N = 300
operational_bandwidth_hz = 5
stiction_force_N = 40
stiction_error_max_N = 2.5
impedance_band_hz = 5
[objectives]
names = ["large_force_bandwidth", "impedance_max"]
[outputs]
plots = false
"""

SETTINGS = refine.RefineSettings(scalarizations=8, focus_scalarizations=16, rounds=3, steps=60,
                                  densify=4)


EPS = 1e-6
CENTRAL_STEPS = jnp.asarray(np.concatenate([np.eye(3), -np.eye(3)]) * EPS)
"""The points of central differences in the unit box: +EPS e_j (rows 0-2), then −EPS e_j."""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    p = tmp_path_factory.mktemp("refine") / "study.toml"
    p.write_text(TEXT)
    s = study_setup.setup(load_config(p), p)
    grid = refine.evaluate_grid(s)
    return s, grid, refine.refine(s, SETTINGS, grid=grid)


def test_gradient_matches_central_differences(tiny):
    s, _, _ = tiny
    ds = s.space
    box = refine.Box.of(ds)

    def outputs(y, ic):
        g, _, f = refine.design_one(s.problem, ic, box.to_values(y))
        # the objectives and finite k_s- or gain-dependent margins (large-force bandwidth,
        # stiction, proportional and derivative gain)
        return jnp.concatenate([f, g[jnp.array([0, 1, 8, 9])]])

    eps, steps = EPS, CENTRAL_STEPS

    def derivatives(y, ic):
        # forward and reverse mode, and the outputs at y ± h e_j (central differences)
        return (jax.jacfwd(outputs)(y, ic), jax.jacrev(outputs)(y, ic),
                jax.vmap(outputs, in_axes=(0, None))(y[None, :] + steps, ic))

    Y = jnp.asarray([[0.55, 0.4, 0.3], [0.7, 0.8, 0.6]])
    C = jnp.asarray([0, 1])
    jacs, revs, values = (np.asarray(a) for a in jax.jit(jax.vmap(derivatives))(Y, C))
    for jac, jac_rev, v in zip(jacs, revs, values, strict=True):
        fd = ((v[:3] - v[3:]) / (2 * eps)).T
        assert np.all(np.isfinite(jac)) and np.all(np.isfinite(fd))
        # central differences: truncation O(eps²) and rounding ~1e-16·|f|/eps, so 1e-6
        # relative to the row's scale is far above both and far below any real error
        scale = np.maximum(np.abs(fd).max(axis=1, keepdims=True), 1e-12)
        np.testing.assert_allclose(jac / scale, fd / scale, atol=1e-6)
        np.testing.assert_allclose(jac_rev, jac, rtol=1e-10, atol=1e-12)  # same derivative


def independent_margins(s, combo, values):
    """Margins of designs from sea_opt.model / sea_opt.constraints directly (no sweep kernel):
    the same per-design formula, vmapped over the designs by this test alone."""
    a = s.space.combo_arrays
    combo = np.asarray(combo, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64).reshape(-1, 3)

    def one(m_m, b_m, F_sat, V_sat, F_cont, k_s, wc, z):
        plant = Plant(m_m=m_m, b_m=b_m, k_s=k_s, F_sat=F_sat, V_sat=V_sat)
        gains = model.gains_for(plant, wc, z)
        m = model.metrics(plant, gains, s.req)
        cand = constraints.Candidate(plant=plant, gains=gains, metrics=m,
                                     continuous_force=F_cont)
        return constraints.margins(cand, s.lim)

    cols = [jnp.asarray(np.asarray(a[f])[combo]) for f in ("m_m", "b_m", "F_sat", "V_sat",
                                                            "F_cont")]
    return np.asarray(jax.jit(jax.vmap(one))(*cols, *(jnp.asarray(values[:, i])
                                                       for i in range(3))))


def test_refined_designs_feasible_and_not_dominated_by_grid(tiny):
    s, grid, r = tiny
    assert r.feasible.sum() >= 0.9 * r.feasible.size  # the AL solve ends feasible
    kept = r.feasible
    g = independent_margins(s, r.combo[kept], r.values[kept])
    assert np.all(g <= 0)
    # inside the box
    box = refine.Box.of(s.space)
    assert np.all(r.values[kept] >= np.array(box.lo) * (1 - 1e-12))
    assert np.all(r.values[kept] <= np.array(box.hi) * (1 + 1e-12))
    gf = grid.f[grid.feasible]
    gf = gf[pareto.non_dominated(gf)]
    # no refined front point is dominated by a grid front point
    F = r.front_f
    dominated = np.any(np.all(gf[:, None, :] <= F[None, :, :], axis=2)
                       & np.any(gf[:, None, :] < F[None, :, :], axis=2), axis=0)
    assert not dominated.any()
    ideal, nadir = np.minimum(gf.min(0), F.min(0)), np.maximum(gf.max(0), F.max(0))
    hv_grid = quality.normalized_hypervolume(gf, ideal, nadir)
    hv_ref = quality.normalized_hypervolume(F, ideal, nadir)
    assert hv_ref > hv_grid * 1.01  # 7 k_s values: refinement must add at least 1 %


def test_lfb_end_reaches_closed_form_ks_bound(tiny):
    # Outside truth: the paper's closed-form k_s interval (constraints.ks_interval, checked
    # against brentq in test_constraints). LFB rises with k_s, so a pair's largest feasible
    # LFB is at k_max at the largest ω_c of the box.
    s, grid, r = tiny
    a = s.space.combo_arrays
    best = []
    for c in range(len(s.space.combos)):
        wc = TWO_PI * 35.0
        plant = Plant(m_m=a["m_m"][c], b_m=a["b_m"][c], k_s=1.0, F_sat=a["F_sat"][c],
                      V_sat=a["V_sat"][c])
        iv = constraints.ks_interval(plant, wc, 1.0, a["F_cont"][c], s.req, s.lim)
        k_max = min(float(iv.k_max), 1e7)
        assert float(iv.k_min) < k_max
        p = Plant(m_m=a["m_m"][c], b_m=a["b_m"][c], k_s=k_max, F_sat=a["F_sat"][c],
                  V_sat=a["V_sat"][c])
        gr = model.groups(p, model.gains_for(p, wc, 1.0))
        best.append(float(model.large_force_bandwidth(gr.omega_n, gr.B_emf, p.F_sat,
                                                      s.req.force_required)) / TWO_PI)
    lfb_refined = -r.front_f[:, 0].min()
    lfb_grid = -grid.f[grid.feasible][:, 0].min()
    # the solver stops at g = −1e-4 (safety margin) and LFB ∝ k_s^(1/2) near the bound:
    # about 5e-5 relative below the bound; 1e-3 leaves room for the final decayed steps
    assert lfb_refined == pytest.approx(max(best), rel=1e-3)
    assert lfb_refined <= max(best) * (1 + 1e-9)
    assert lfb_grid < 0.97 * max(best)  # the coarse grid misses it (so the test can fail)


def test_deterministic(tiny):
    s, grid, r = tiny
    r2 = refine.refine(s, SETTINGS, grid=grid)
    assert r2.front_f.tobytes() == r.front_f.tobytes()
    assert r2.values.tobytes() == r.values.tobytes()


def test_quality_measures_against_hand_values():
    ideal, nadir = np.zeros(2), np.ones(2)
    # one point at (0.5, 0.5): HV = 0.6² exactly
    assert quality.normalized_hypervolume(np.array([[0.5, 0.5]]), ideal, nadir) \
        == pytest.approx(0.36, rel=1e-12)
    ref = np.array([[0.0, 1.0], [1.0, 0.0]])
    # front (0.5, 0.5): d⁺ to (0,1) is 0.5 (only f0 worse), to (1,0) is 0.5: mean 0.5
    assert quality.igd_plus(np.array([[0.5, 0.5]]), ref, ideal, nadir) == pytest.approx(0.5)
    assert quality.igd_plus(ref, ref, ideal, nadir) == 0.0
    # a point better than the reference costs nothing (IGD+, not IGD)
    assert quality.igd_plus(np.array([[-1.0, -1.0]]), ref, ideal, nadir) == 0.0
    assert quality.igd_plus(np.empty((0, 2)), ref, ideal, nadir) == np.inf


def test_weights_cover_the_simplex():
    w = refine.weights(5, 2)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-15)
    assert w[0, 0] == 1.0 and w[-1, 1] == 1.0
    w3 = refine.weights(10, 3)
    assert w3.shape == (10, 3)
    assert np.all(w3 >= 0)
    assert {tuple(r) for r in w3[:3]} == {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)}


@pytest.mark.parametrize("kwargs,needle", [
    ({"scalarizations": 0}, "RefineSettings.scalarizations"),
    ({"steps": 2.5}, "RefineSettings.steps"),
    ({"rounds": True}, "RefineSettings.rounds"),
    ({"learning_rate": -1.0}, "RefineSettings.learning_rate"),
    ({"penalty": float("nan")}, "RefineSettings.penalty"),
    ({"temperature": 0}, "RefineSettings.temperature"),
    ({"penalty_growth": 0.5}, "RefineSettings.penalty_growth"),
    ({"focus_scalarizations": -1}, "RefineSettings.focus_scalarizations"),
])
def test_bad_settings_name_the_field(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        refine.RefineSettings(**kwargs)


def test_bad_arguments(tiny):
    s, grid, r = tiny
    with pytest.raises(ValueError, match="settings must be a RefineSettings"):
        refine.refine(s, {"steps": 3}, grid=grid)
    with pytest.raises(ValueError, match="points must be"):
        refine.effort_curve(s, r, grid, 0)
    with pytest.raises(ValueError, match="count"):
        refine.weights(0, 2)
    with pytest.raises(ValueError, match="same k"):
        quality.igd_plus(np.zeros((2, 2)), np.zeros((2, 3)), np.zeros(2), np.ones(2))


def test_hypervolume_3d_matches_pymoo(rng):
    # Outside truth: pymoo's exact hypervolume indicator. Ties (rounded rows) and points
    # beyond the reference included. Both exact: agreement to rounding (1e-12 relative).
    from pymoo.indicators.hv import HV

    for n in (1, 7, 200):
        P = rng.random((n, 3)) * 1.2
        P[::5] = np.round(P[::5], 1)
        inside = P[np.all(P < 1.1, axis=1)]
        want = float(HV(ref_point=np.full(3, 1.1))(inside)) if inside.shape[0] else 0.0
        assert quality.hypervolume_3d(P) == pytest.approx(want, rel=1e-12, abs=1e-15)
        assert quality.hypervolume_3d(P) == pytest.approx(pareto.hypervolume(P), rel=1e-12,
                                                          abs=1e-15)


def test_hypervolume_4d_matches_pymoo(rng):
    # Outside truth: pymoo's exact hypervolume indicator in 4-D. One coordinate on a few
    # levels (like the pair-fixed actuator mass), ties and points beyond the reference
    # included. Both exact: agreement to rounding (1e-12 relative).
    from pymoo.indicators.hv import HV

    # The 400-point set has 12 levels and repeated rows, so most points are weakly dominated
    # within or across levels: what each slice drops from the next must not change the sum.
    for n, levels in ((1, 5), (9, 5), (150, 5), (400, 12)):
        P = rng.random((n, 4)) * 1.2
        P[:, 2] = np.round(P[:, 2] * levels) / levels  # few distinct levels: the slicing axis
        P[::4, 0] = np.round(P[::4, 0], 1)
        P = np.concatenate([P, P[: n // 10]])
        inside = P[np.all(P < 1.1, axis=1)]
        want = float(HV(ref_point=np.full(4, 1.1))(inside)) if inside.shape[0] else 0.0
        assert quality.hypervolume_4d(P) == pytest.approx(want, rel=1e-12, abs=1e-15)
    with pytest.raises(ValueError, match="max_levels"):
        quality.hypervolume_4d(rng.random((50, 4)), max_levels=10)


def test_non_dominated_3d_matches_pairwise_definition(rng):
    # Outside truth: the definition itself, checked pair by pair (O(n²) broadcast). Few
    # distinct f0 values (like the pair-fixed mass), exact duplicates and ties in f1, f2.
    for n in (1, 5, 300):
        F = rng.random((n, 3))
        F[:, 0] = np.round(F[:, 0] * 6) / 6
        F[:, 1:] = np.round(F[:, 1:], 2)
        F[::7] = F[0]
        le = np.all(F[:, None, :] <= F[None, :, :], axis=2)
        lt = np.any(F[:, None, :] < F[None, :, :], axis=2)
        want = ~np.any(le & lt, axis=0)
        np.testing.assert_array_equal(refine.non_dominated_3d(F), want)
        np.testing.assert_array_equal(pareto.non_dominated(F), want)


def test_archived_iterates_are_exact_feasible_evaluations(tiny):
    # Every iterate the front keeps was evaluated inside the solver (the forward pass of its
    # value-and-gradient). Outside truth for its feasibility: sea_opt.model/constraints
    # called directly; for its objectives: the separately compiled exact kernel. Same
    # arithmetic in another XLA program: agreement to 1e-12 relative (fusion may reorder).
    s, _, r = tiny
    F, C, V = r.archive()
    assert F.shape[0] > r.feasible.sum()  # iterates add designs beyond the final ones
    pick = np.unique(np.linspace(0, F.shape[0] - 1, 120).astype(int))
    assert np.all(independent_margins(s, C[pick], V[pick]) <= 0)
    _, status, f, ok = refine.evaluate_designs(s, C[pick], V[pick])
    assert np.all(status == 0)
    np.testing.assert_allclose(f, F[pick], rtol=1e-12)
    # the merged front is the non-dominated set of the grid's and the archive's designs
    gf = refine.evaluate_grid(s)
    every = np.concatenate([gf.f[gf.feasible], F])
    want = every[pareto.non_dominated(every)]
    assert {tuple(x) for x in want} == {tuple(x) for x in r.front_f}


def test_effort_curve_ends_at_the_result(tiny):
    s, grid, r = tiny
    curve = refine.effort_curve(s, r, grid)
    assert curve[0][0] == grid.evaluations and curve[-1][0] == r.evaluations
    assert curve[-1][1].tobytes() == r.front_f.tobytes()
    counts = [n for n, _ in curve]
    assert counts == sorted(counts)


SCREEN_TEXT = TEXT.replace("impedance_band_hz = 5", "impedance_band_hz = 5\nrms_force_N = {rms}")


def test_pair_screen_and_coarse_start(tmp_path):
    # A continuous-force limit between the two leads' F_cont (∝ 1/lead) fails the 5 mm lead
    # at every design. Outside truth: the whole grid, evaluated candidate by candidate.
    p0 = tmp_path / "probe.toml"
    p0.write_text(TEXT)
    s0 = study_setup.setup(load_config(p0), p0)
    # no pair-only limit set: nothing to screen, nothing spent
    pairs0, spent0 = refine.screen_pairs(s0)
    assert spent0 == 0 and pairs0.tolist() == [0, 1]
    f_cont = s0.space.combo_arrays["F_cont"]
    p = tmp_path / "screen.toml"
    p.write_text(SCREEN_TEXT.format(rms=float(np.sqrt(f_cont[0] * f_cont[1]))))
    s = study_setup.setup(load_config(p), p)
    pairs, spent = refine.screen_pairs(s)
    assert spent == len(s.space.combos) == 2
    whole = refine.evaluate_grid(s)
    ic = s.space.unravel(whole.index)[0]
    assert set(pairs.tolist()) == set(np.unique(ic[whole.feasible]).tolist())
    assert pairs.size == 1
    start = refine.start_grid(s, refine.RefineSettings(start_k_s_count=0, start_gain_count=0))
    assert start.evaluations == spent + whole.index.size // 2
    # same feasible designs as the whole grid: nothing the screen dropped was feasible
    assert set(start.index[start.feasible].tolist()) \
        == set(whole.index[whole.feasible].tolist())
    # a k_s subset keeps both ends of the study's k_s grid
    coarse = refine.start_index(s.space, 3, pairs)
    ik = s.space.unravel(coarse)[1]
    assert sorted(set(ik.tolist())) == [0, 3, 6]
    r = refine.refine(s, refine.RefineSettings(scalarizations=4, focus_scalarizations=4,
                                               start_k_s_count=3))
    assert r.evaluations == spent + coarse.size + sum(st.evaluations for st in r.stages)
    assert set(r.front_combo.tolist()) <= set(pairs.tolist())
    with pytest.raises(ValueError, match="RefineSettings.start_k_s_count"):
        refine.RefineSettings(start_k_s_count=1)
    with pytest.raises(ValueError, match="RefineSettings.start_gain_count"):
        refine.RefineSettings(start_gain_count=1)


def test_focus_counts_share_weights_by_front_points():
    # 90 / 9 / 1 front points, 10 weights per pair on average: shares 27, 2.7, 0.3 of 30,
    # rounded by largest remainder to 27, 3, 0, then lifted to the floor of 4.
    combo = np.repeat([5, 7, 9], [90, 9, 1])
    pairs, count = refine.focus_counts(combo, 10)
    assert pairs.tolist() == [5, 7, 9] and count.tolist() == [27, 4, 4]
    # equal parts: every pair gets the average; the total is kept exactly when no floor binds
    pairs, count = refine.focus_counts(np.repeat([0, 1, 2], 5), 7)
    assert count.tolist() == [7, 7, 7]
    pairs, count = refine.focus_counts(np.repeat([0, 1, 2], [3, 3, 4]), 10)
    assert count.sum() == 30 and count.tolist() == [9, 9, 12]
    # an average below the floor: the floor is that average (4 weights in all, 2 at least)
    assert refine.focus_counts(np.repeat([0, 1], [99, 1]), 2)[1].tolist() == [4, 2]


def test_coarse_start_leaves_no_feasible_pair_out():
    # Outside truth: the whole study grid over the screened pairs. In robinson1999 two pairs
    # have feasible designs only between the 8 k_s values of the default start; the start
    # grid must widen for them (and for the pair with none) and end with every pair that has
    # a feasible grid design, at far fewer evaluations than the whole grid. (Force and speed
    # checked apart, as the paper does: with force_at_speed those pairs are infeasible.)
    path = ROOT / "studies" / "robinson1999.toml"
    s = study_setup.setup(load_config(path, ["requirements.force_at_speed=false"]), path)
    pairs, _ = refine.screen_pairs(s)
    whole = refine.start_grid(s, refine.RefineSettings(start_k_s_count=0, start_gain_count=0))
    feasible_pairs = set(np.unique(s.space.unravel(whole.index[whole.feasible])[0]).tolist())
    settings = refine.RefineSettings()
    first = refine.start_index(s.space, settings.start_k_s_count, pairs,
                               settings.start_gain_count)
    _, _, _, ok = refine_stages._exact_batches(s, *refine.grid_values(s.space, first))
    assert set(np.unique(s.space.unravel(first[ok])[0]).tolist()) < feasible_pairs
    start = refine.start_grid(s, settings)
    assert set(np.unique(s.space.unravel(start.index[start.feasible])[0]).tolist()) \
        == feasible_pairs
    assert np.unique(start.index).size == start.index.size  # no design evaluated twice
    assert set(start.index.tolist()) <= set(whole.index.tolist())
    assert start.evaluations < whole.evaluations / 3


def test_densify_neighbours_with_three_varying_objectives(rng):
    # Outside truth: the brute-force distance matrix. With three varying objectives each
    # design is joined to its two nearest designs of the same pair (normalized objectives),
    # each neighbour pair once; `count` designs are spread evenly on every segment.
    box = refine.Box(lo=(1e4, 10.0, 0.5), hi=(1e6, 100.0, 1.0), log=(True, True, False))
    n = 40
    F = np.column_stack([np.full(n, 1.0), rng.random((n, 3))])
    C = np.repeat([0, 1], n // 2)
    V = box.to_values_host(rng.random((n, 3)))
    vary = np.array([1, 2, 3])
    combo, y = refine_stages._segments(box, vary, F, C, V, 2)
    Z = F[:, 1:]
    Z = (Z - Z.min(0)) / (Z.max(0) - Z.min(0))
    want = set()
    for c in (0, 1):
        rows = np.flatnonzero(C == c)
        d = np.linalg.norm(Z[rows][:, None] - Z[rows][None], axis=2)
        np.fill_diagonal(d, np.inf)
        for i in range(rows.size):
            for j in np.argsort(d[i])[:2]:
                want.add((min(rows[i], rows[j]), max(rows[i], rows[j])))
    assert combo.size == 2 * len(want) and y.shape == (combo.size, 3)
    # every interpolated point sits at 1/3 or 2/3 of one of the wanted segments
    U = box.to_unit(V)
    mids = {tuple(np.round((1 - t) * U[a] + t * U[b], 9)) for a, b in want for t in (1 / 3, 2 / 3)}
    assert {tuple(np.round(p, 9)) for p in y} == mids


CONTROLLER_TEXT = TEXT + """
[controller]
sample_rate_hz = 1000
delay_samples = 1
derivative_cutoff_hz = 200
"""


def test_sampled_loop_margin_gradient_and_refinement(tmp_path):
    # With [controller], the sampled-loop margin (spectral radius − 1) is a constraint of the
    # refinement: its gradient must exist (the matrix exponential's squaring loop stops early,
    # which reverse mode cannot differentiate) and be the true one (the repeated-squaring sum
    # is not, with a complex dominant pair). Outside truth: central differences of the
    # forward value, h = 1e-6 in the unit box: truncation O(h²) and rounding O(1e-16/h)
    # bound the difference by ~1e-9 against gradients of order 0.01-1; 1e-6 leaves margin.
    p = tmp_path / "ctl.toml"
    p.write_text(CONTROLLER_TEXT)
    s = study_setup.setup(load_config(p), p)
    assert s.constraint_names[-1] == "sampled_loop_stability"
    # the solver weighs that margin by MARGIN_SCALE (10), and no other; none without it
    scale = refine_solver._margin_scale(s.constraint_names)
    assert scale[-1] == 10.0 and set(scale[:-1]) == {1.0}
    p0 = tmp_path / "plain.toml"
    p0.write_text(TEXT)
    plain = study_setup.setup(load_config(p0), p0)
    assert refine_solver._margin_scale(plain.constraint_names) is None
    ds = s.space
    box = refine.Box.of(ds)

    problem = s.problem  # built here (its device arrays), not inside a trace

    def margin(y, ic):
        g, _, _ = refine.design_one(problem, ic, box.to_values(y))
        return g[-1]

    Y = jnp.asarray([[0.4, 0.3, 0.2], [0.6, 0.9, 0.7], [0.8, 0.5, 0.5]])
    C = jnp.asarray([0, 1, 0])
    eps, steps = EPS, CENTRAL_STEPS

    def derivatives(y, ic):
        # reverse and forward mode, and the forward value at y ± h e_j: one compiled program
        return (jax.grad(margin)(y, ic), jax.jacfwd(margin)(y, ic),
                jax.vmap(margin, in_axes=(0, None))(y[None, :] + steps, ic))

    rev, fwd, values = (np.asarray(a) for a in jax.jit(jax.vmap(derivatives))(Y, C))
    for i in range(Y.shape[0]):
        v = values[i]
        fd = (v[:3] - v[3:]) / (2 * eps)
        np.testing.assert_allclose(rev[i], fd, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(fwd[i], fd, rtol=1e-6, atol=1e-9)
    r = refine.refine(s, refine.RefineSettings(scalarizations=4, focus_scalarizations=4))
    F, Cr, V = r.archive()
    assert F.shape[0] > 0
    # every kept design is sampled-stable by the separately compiled kernel
    g, status, _, ok = refine.evaluate_designs(s, Cr, V)
    assert np.all(ok) and np.all(g[:, -1] <= 0)


def test_screen_keeping_no_pair_gives_an_empty_refinement(tmp_path):
    # A continuous-force limit above both leads' F_cont fails every pair: the start grid is
    # empty (only the screen's evaluations are spent) and refinement returns an empty front.
    p0 = tmp_path / "probe.toml"
    p0.write_text(TEXT)
    f_cont = study_setup.setup(load_config(p0), p0).space.combo_arrays["F_cont"]
    p = tmp_path / "none.toml"
    p.write_text(SCREEN_TEXT.format(rms=2.0 * float(np.max(f_cont))))
    s = study_setup.setup(load_config(p), p)
    assert refine.screen_pairs(s)[0].size == 0
    start = refine.start_grid(s, refine.RefineSettings())
    assert start.index.size == 0 and start.evaluations == len(s.space.combos)
    r = refine.refine(s, refine.RefineSettings(scalarizations=2, focus_scalarizations=2))
    assert r.front_f.shape == (0, len(s.objectives)) and r.stages == []
    assert r.evaluations == len(s.space.combos)


def test_the_problem_first_built_inside_a_trace_is_concrete(tmp_path):
    # Setup.problem is built on first use and kept: first used inside jit, its arrays must
    # still be concrete, or the next caller outside that trace gets the trace's tracers.
    p = tmp_path / "ctl.toml"
    p.write_text(CONTROLLER_TEXT)
    s = study_setup.setup(load_config(p), p)
    box = refine.Box.of(s.space)
    y = jnp.asarray([0.4, 0.3, 0.2])

    def margin(y):
        g, _, _ = refine.design_one(s.problem, 0, box.to_values(y))
        return g[-1]

    inside = float(jax.jit(margin)(y))  # builds s.problem inside the trace
    assert not any(isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves(s.problem))
    assert float(margin(y)) == pytest.approx(inside, rel=1e-12)
