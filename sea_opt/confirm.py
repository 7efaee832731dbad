"""Time-domain verdicts that do not move with the step size: screen, then confirm.

The rollouts of sea_opt.verify integrate stick-slip and saturation switching first order in
the sub-step h, and a force sensor whose quantum is close to a limit makes some metrics
chaotic (a change of the last bit of the state flips a quantized reading and the limit
cycle after it). A verdict read off one float32 run at one step size therefore moves with
the step. This module makes every reported verdict and metric independent of the
screening step, scenario by scenario:

1. screen: every design once, float32, `verify.substeps` sub-steps per control period; the
   spectral radii (sampled loop, coupled loop) are computed exactly in float64 for every
   design and need no confirmation;
2. confirm: a scenario of a design is rerun in float64 at `verify.reference_substeps` (fixed,
   independent of verify.substeps) over `verify.reference_runs` runs that differ only in their
   sensor draw (the quantizer's phase, uniform over one quantum, and the noise) when
   - one of its margins is not more than `verify.screen_band` inside its limit
     (g > −band, g = value/limit − 1: near or past it), is NaN, or its screened run
     diverged; or
   - it orders the front (a rollout objective's scenario) and the design may pass;
   unless the design clearly fails (an exact radius margin above 0);
   then, for a scenario whose screen those confirmations contradicted (`untrusted_screens`:
   a margin's screen error reached the band, or one screened past +band came back passing),
   every design but those an exact radius rejects; then every scenario of every design of
   the verified front (and of any design the caller names, `front_rows`) until those hold
   confirmed scenarios only.
   The reported metric is the mean over the runs; its spread (standard deviation over runs)
   is reported for the static error, and a margin whose mean lies within two standard
   errors (2 sd/√runs) of zero is reported as marginal.

A scenario left at its screened value is one the screen put more than the band inside every
limit of it (or a design an exact spectral radius rejects). Only confirmed
values reach pareto.csv and time_domain_rejected.csv. The summary reports, per margin, the
largest |g_screen − g_confirmed| over the confirmed margins the screen put inside their
limit, and whether a confirmed margin screened past +band came back passing: where either
happens a design left at its screened value could be misjudged, and the summary says so.
Units: SI inside (N, m, s; rotary N m, rad).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .objectives import VERIFY_OBJECTIVES

EXACT_MARGINS = ("rollout_sampled_stability", "coupled_stability")
"""Margins computed without time stepping (spectral radii of the linear sampled loop and of
actuator + load), in float64 for every design: the same at any sub-step, never confirmed."""

BATCH_DESIGNS = 64
"""Designs per batch of the confirmation (× reference_runs runs): every batch has this fixed
shape, so a design's confirmed numbers are bitwise the same whichever designs share its
batch, and one compiled program (every scenario's) serves every confirmation round and the
figures' trajectories (sea_opt.verify_trajectories)."""


def confirmation_batch(vs) -> int:
    """Rollouts per confirmation batch: BATCH_DESIGNS designs × verify.reference_runs."""
    return BATCH_DESIGNS * vs.reference_runs


def reference_keys(keys: np.ndarray, runs: int) -> np.ndarray:
    """Noise keys of the confirmation runs: run j of design key k is k·runs + j (uint32)."""
    k = np.asarray(keys, dtype=np.uint64)
    return (k[:, None] * np.uint64(runs) + np.arange(runs, dtype=np.uint64)[None, :]) \
        .ravel().astype(np.uint32)


def scenario_margins(vs) -> dict[str, list[int]]:
    """Columns of vs.constraint_names that each of vs.scenarios decides."""
    from_name = {"rollout_step_overshoot": "step", "rollout_step_settling": "step",
                 "rollout_sine_amplitude": "sine", "rollout_static_error": "stiction",
                 "rollout_impedance": "impedance"}
    return {sc: [j for j, n in enumerate(vs.constraint_names) if from_name.get(n) == sc]
            for sc in vs.scenarios}


def clearly_failing(vs, G_screen: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Rows the screen puts past a limit beyond doubt: an exact margin above 0 (the sampled
    loop's from `radius`, whatever a screened run did)."""
    G = np.array(G_screen, float, copy=True)
    names = list(vs.constraint_names)
    G[:, names.index("rollout_sampled_stability")] = np.asarray(radius, float) - 1.0
    exact = np.array([n in EXACT_MARGINS for n in names])
    # Time-stepped margins never reject on their screen: a float32 screen can be off by more
    # than any band (a limit cycle), so a design it puts past a limit is confirmed too.
    return np.any(np.where(exact, G, -np.inf) > 0.0, axis=1)


def scenario_needs(vs, G_screen: np.ndarray, radius: np.ndarray,
                   diverged: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per scenario: the rows whose screened run of it must be confirmed (see the module
    docstring). radius: float64 spectral radius of the sampled loop; diverged: per scenario,
    True where the screened run diverged."""
    fail = clearly_failing(vs, G_screen, radius)
    ordering = {VERIFY_OBJECTIVES[o][3] for o in vs.objectives}
    out = {}
    for sc, cols in scenario_margins(vs).items():
        near = ~(G_screen[:, cols] <= -vs.screen_band)  # within the band, past it, or NaN
        need = near.any(axis=1) | np.asarray(diverged[sc], bool) | (sc in ordering)
        out[sc] = need & ~fail
    return out


def untrusted_screens(vs, state: dict, radius: np.ndarray) -> dict[str, np.ndarray]:
    """Per scenario whose screen the confirmations contradicted (a margin's screen error
    reached the band, or a margin screened past +band came back passing): every row not
    failing an exact margin, to be confirmed too, so that no verdict of that scenario rests
    on its screen. Scenarios whose screens held map to no rows."""
    exact_fail = np.asarray(radius, float) - 1.0 > 0.0
    holds = np.asarray(state["screen_band_holds_by_margin"], bool)
    out = {}
    for sc, cols in scenario_margins(vs).items():
        bad = bool(cols) and not holds[cols].all()
        out[sc] = np.flatnonzero(~exact_fail & ~state["scenario_confirmed"][sc]) if bad \
            else np.empty(0, np.int64)
    return out


def marginal_mask(vs, G: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """(n × margins) True where a confirmed margin lies within two standard errors of 0."""
    se = sd / np.sqrt(max(vs.reference_runs, 1))
    return np.isfinite(G) & (np.abs(G) <= 2.0 * se) & (se > 0)


def reference_settings(vs):
    """(controller, sensor) of the confirmation: vs.reference_substeps sub-steps; a quantizing
    sensor draws its quantizer phase per run."""
    ctl = dataclasses.replace(vs.controller, substeps=vs.reference_substeps)
    quantized = vs.sensor.quantization_N > 0 or vs.sensor.deflection_resolution_m > 0
    return ctl, dataclasses.replace(vs.sensor, random_quantizer_phase=quantized)


def _run_dtype(field: str, a) -> type:
    if np.asarray(a).dtype == bool:
        return bool
    return np.int64 if field == "status" else float


class Confirmation:
    """Screened rollouts of n designs and the float64 confirmations merged into them.

    screen: scenario → metric → (n,) screened values; radius: (n,) float64 spectral radius;
    rollout_columns, margins_and_metrics: sea_opt.verify's (passed in, so this module does
    not import it)."""

    def __init__(self, vs, cols: dict, keys: np.ndarray, screen: dict, radius: np.ndarray,
                 rollout_columns, margins_and_metrics):
        self.vs, self.cols, self.keys = vs, cols, np.asarray(keys)
        self.screen, self.radius = screen, np.asarray(radius, float)
        self._roll, self._margins = rollout_columns, margins_and_metrics
        n, runs = self.keys.size, vs.reference_runs
        self.G_screen, _ = margins_and_metrics(vs, screen, self.radius, cols)
        self.done = {sc: np.zeros(n, bool) for sc in vs.scenarios}
        self.runs = {sc: {f: np.zeros((n, runs), _run_dtype(f, a)) for f, a in r.items()}
                     for sc, r in screen.items()}
        self.counts = {sc: 0 for sc in vs.scenarios}

    def confirm(self, sc: str, rows: np.ndarray) -> None:
        """Float64 reference runs of scenario `sc` for `rows` not confirmed yet."""
        rows = np.asarray(rows, np.int64)
        rows = rows[~self.done[sc][rows]]
        if rows.size == 0:
            return
        vs, runs = self.vs, self.vs.reference_runs
        rep = {k: np.repeat(np.asarray(v)[rows], runs, axis=0) for k, v in self.cols.items()}
        ctl, sensor = reference_settings(vs)
        roll, _, _ = self._roll(vs, rep, reference_keys(self.keys[rows], runs),
                                controller=ctl, dtype=np.float64, sensor=sensor,
                                scenarios=(sc,), batch=confirmation_batch(vs), with_radius=False,
                                trajectory_program=True)
        for f, a in roll[sc].items():
            self.runs[sc][f][rows] = np.asarray(a).reshape(rows.size, runs)
        self.done[sc][rows] = True
        self.counts[sc] += int(rows.size)

    def _roll_of(self, pick) -> dict:
        """scenario → metric → (n,): confirmed (pick(runs array) over the run axis) where
        done, screened elsewhere."""
        out = {}
        for sc, r in self.screen.items():
            d = self.done[sc]
            out[sc] = {f: np.where(d, pick(f, self.runs[sc][f]), np.asarray(a))
                       for f, a in r.items()}
        return out

    def state(self) -> dict:
        """{"G", "met", "confirmed" (every scenario of the row confirmed),
        "confirmed_by_scenario" (reruns per scenario), "scenario_confirmed" (scenario → rows),
        "marginal", "screen_error_max", "screen_band_holds"} of the merged results."""
        vs, n, runs = self.vs, self.keys.size, self.vs.reference_runs

        def mean(f, a):
            if f == "status":
                return np.bitwise_or.reduce(a, axis=1)
            if a.dtype == bool:
                return a.any(axis=1)
            return a.mean(axis=1)

        G, met = self._margins(vs, self._roll_of(mean), self.radius, self.cols)
        per_run = np.stack([self._margins(vs, self._roll_of(lambda f, a, j=j: a[:, j]),
                                          self.radius, self.cols)[0] for j in range(runs)])
        ok = np.isfinite(per_run)
        cnt = ok.sum(axis=0)
        mu = np.where(ok, per_run, 0.0).sum(axis=0) / np.maximum(cnt, 1)
        var = (np.where(ok, per_run - mu, 0.0) ** 2).sum(axis=0) / np.maximum(cnt, 1)
        sd = np.where(cnt > 1, np.sqrt(var), 0.0)
        spread = np.full(n, np.nan)
        if "stiction" in self.done:
            d = self.done["stiction"]
            spread[d] = self.runs["stiction"]["max_error_N"][d].std(axis=1)
        met["static_error_spread"] = spread
        done_m = np.zeros(G.shape, bool)
        for sc, cols in scenario_margins(vs).items():
            done_m[:, cols] = self.done[sc][:, None]
        Gs = self.G_screen
        fin = np.isfinite(Gs) & np.isfinite(G) & done_m
        inside = fin & (Gs <= 0)
        gap = np.zeros(G.shape)
        gap[inside] = np.abs(Gs[inside] - G[inside])  # finite on both sides only
        err = gap.max(axis=0) if n else np.zeros(G.shape[1])
        past = fin & (Gs > vs.screen_band) & (G <= 0)
        exact = np.array([c in EXACT_MARGINS for c in vs.constraint_names])
        holds_by_margin = exact | ((err < vs.screen_band) & ~past.any(axis=0))
        holds = bool(holds_by_margin.all())
        conf = np.all(np.stack(list(self.done.values()), axis=1), axis=1) if self.done else \
            np.ones(n, bool)
        return {"G": G, "met": met, "confirmed": conf,
                "confirmed_by_scenario": dict(self.counts),
                "scenario_confirmed": {sc: d.copy() for sc, d in self.done.items()},
                "marginal": marginal_mask(vs, G, sd) & done_m,
                "screen_error_max": err, "screen_band_holds": holds,
                "screen_band_holds_by_margin": holds_by_margin}
