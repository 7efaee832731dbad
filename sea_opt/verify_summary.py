"""What the time-domain stage reports: why each rollout margin rejects a design, and the
stage's block of summary.json (counts, settings, confirmation) from a sea_opt.verify.VerifyResult.
"""

from __future__ import annotations

import math

import numpy as np

from . import confirm
from .objectives import VERIFY_OBJECTIVES
from .rollout import (
    Sensor,
)
from .verify import VerifyResult
from .verify_settings import VerifySettings


def reasons(vs: VerifySettings, rotary: bool) -> dict[str, str]:
    """Why each rollout margin rejects a design, with the study's numbers."""
    f = "N m" if rotary else "N"
    c = vs.controller
    lim = vs.step_overshoot_max, vs.step_settling_time_max_s
    return {
        "rollout_sampled_stability": (
            f"sampled loop unstable at {c.sample_rate_hz:g} Hz with {c.delay_samples} sample(s) "
            "of delay" + (f" and a {c.derivative_cutoff_hz:g} Hz derivative filter"
                          if math.isfinite(c.derivative_cutoff_hz) else "")
            + " (a discrete pole |z| >= 1; the continuous gains of eqs 19-20 do not hold "
            "once the controller samples), or a rollout diverged"),
        "coupled_stability": (
            "the sampled loop goes unstable against a load in [load] (load mass on the "
            "spring's output, environment stiffness and damping; exact discrete eigenvalues "
            "of actuator + load, sea_opt.coupled)"),
        "rollout_step_overshoot": f"step of {vs.step.amplitude_N:g} {f} overshoots more than "
                                  f"{lim[0]:g} (saturation and friction on)",
        "rollout_step_settling": f"step of {vs.step.amplitude_N:g} {f} not within 2 % after "
                                 f"{lim[1]:g} s",
        "rollout_sine_amplitude": (
            f"the {vs.sine.amplitude_N:g} {f} sine at {vs.sine.frequency_hz:g} Hz is held "
            f"with more than {vs.sine_amplitude_error_max:.0%} amplitude error once eq 12's "
            "speed-dependent force limit, sampling and delay act"),
        "rollout_static_error": (
            f"largest force error on a {vs.stiction.rate_N_per_s:g} {f}/s ramp exceeds "
            f"{vs.static_error_max:g} {f}: stiction {float(vs.friction.stiction_N):g} {f} "
            f"gives about F_s/(K_p+1) (eq 23) and the sensor's " + _sensor_words(vs.sensor, f)
            + " add to it"),
        "rollout_impedance": (
            f"measured |F_l/x_l| at {vs.impedance.frequency_hz:g} Hz exceeds {vs.impedance_max:g} "
            "(stiction holds the motor still for small motions, so the load feels k_s)"),
    }


def _sensor_words(se: Sensor, f: str) -> str:
    if se.deflection_resolution_m > 0 or se.deflection_noise_std_m > 0:
        return (f"k_s x {se.deflection_resolution_m:g} quantization and k_s x "
                f"{se.deflection_noise_std_m:g} noise (deflection sensor, SI)")
    return f"{se.quantization_N:g} {f} quantization and {se.noise_std_N:g} {f} noise"


def summary(s, vr: VerifyResult, cf_front_index: np.ndarray, front_index: np.ndarray) -> dict:
    """The time-domain block of summary.json: what ran, on which designs, what it rejected."""
    anyc, prim = vr.rejected_counts()
    n_rej = int((~vr.passed).sum())
    pos = vr.lookup(cf_front_index)
    front_rej = int(np.sum((pos >= 0) & ~vr.passed[np.maximum(pos, 0)])) if pos.size else 0
    why = reasons(vr.settings, s.rotary)
    vs = vr.settings
    mode = (f"all closed-form-feasible designs ({vr.index.size} <= max_candidates "
            f"{vs.max_candidates})" if vr.mode == "all" else
            f"the closed-form front and its grid neighbourhood (k_s +/- "
            f"{vs.neighbourhood_k_s_steps} steps, adjacent gain targets; feasible count above "
            f"max_candidates {vs.max_candidates})")
    return {
        "verified": int(vr.index.size), "mode": vr.mode, "mode_note": mode,
        "settings": vs.describe(),
        "passed": int(vr.passed.sum()), "rejected": n_rej,
        "rejected_by_reason": {n: v for n, v in prim.items() if v},
        "rejected_by_reason_note": "each rejected design counted once, under its first failing "
                                   "margin in the order listed",
        "failing_any_margin": anyc,
        "why": {n: why[n] for n, v in prim.items() if v},
        "closed_form_front_size": int(cf_front_index.size),
        "closed_form_front_rejected": front_rej,
        "front_size_after_time_domain": int(front_index.size),
        "objectives": {n: {"sense": VERIFY_OBJECTIVES[n][0], "unit": VERIFY_OBJECTIVES[n][1],
                           "meaning": VERIFY_OBJECTIVES[n][2]} for n in vs.objectives},
        "front_note": ("pareto.csv is the front of the designs that pass both stages"
                       + ("" if not vs.objectives else
                          ", non-dominated over objectives.names and verify.objectives "
                          "together (hypervolume: over objectives.names)")
                       + ("" if vr.mode == "all" else
                          "; in neighbourhood mode it is the front of the verified designs only")),
        "confirmation": _confirmation_summary(vr),
        "timings": vr.timings,
    }


def _confirmation_summary(vr: VerifyResult) -> dict:
    """How the reported verdicts were confirmed (sea_opt.confirm) and what the screen missed."""
    vs = vr.settings
    if vr.confirmed is None:
        return {}
    if not vr.screened:
        return {
            "confirmed": int(vr.confirmed.sum()), "screened_only": 0,
            "not_rolled_out": int((~vr.confirmed).sum()),
            "confirmed_by_scenario": vr.confirmed_by_scenario or {},
            **_marginal_counts(vr),
            "screened": False, "screen_margin_error_max": None, "screen_band": vs.screen_band,
            "screen_band_holds": None,
            "note": (f"no float32 screen: {vr.index.size} designs, at most "
                     f"verify.screen_above_designs = {vs.screen_above_designs}; every "
                     "scenario of every design rerun in float64 "
                     f"({vs.reference_substeps} sub-steps per period, mean of "
                     f"{vs.reference_runs} runs over the sensor quantizer phase and noise), "
                     "but not_rolled_out: designs whose exact sampled-loop spectral radius "
                     "is at least 1, rejected without rollouts; marginal: a margin within two "
                     "standard errors of 0"),
        }
    err = {n: float(x) for n, x in zip(vr.constraint_names, vr.screen_error_max, strict=True)}
    holds = vr.screen_band_holds
    if holds is None:
        holds = all(x < vs.screen_band for n, x in err.items() if n not in confirm.EXACT_MARGINS)
    holds = holds or int((~vr.confirmed).sum()) == 0
    bad = [n for n, x in err.items() if n not in confirm.EXACT_MARGINS and not x < vs.screen_band]
    return {
        "confirmed": int(vr.confirmed.sum()), "screened_only": int((~vr.confirmed).sum()),
        "confirmed_by_scenario": vr.confirmed_by_scenario or {},
        **_marginal_counts(vr),
        "screened": True,
        "screen_margin_error_max": err,
        "screen_band": vs.screen_band,
        "screen_band_holds": bool(holds),
        "note": ("confirmed: every scenario of the design rerun in float64 "
                 f"({vs.reference_substeps} sub-steps per period, mean of "
                 f"{vs.reference_runs} runs over the sensor quantizer phase and noise); "
                 "every design of pareto.csv and time_domain_rejected.csv is. A scenario is "
                 "left at its float32 screen only where the screen put every margin of it "
                 f"more than {vs.screen_band:g} inside its limit, or an exact spectral radius "
                 "(float64) rejected the design; screen_margin_error_max: largest "
                 "|g_screen - g_confirmed| over confirmed margins screened inside their "
                 "limit; marginal: a margin within two standard errors of 0"
                 + ("" if holds else "; the confirmations contradicted the screen ("
                    + (", ".join(bad) or "a margin screened past +band came back passing")
                    + "): such a scenario is confirmed for every design the exact radius "
                    "does not reject")),
    }


def _marginal_counts(vr: VerifyResult) -> dict:
    """Designs with a confirmed margin within two standard errors of 0: all, passing, per
    margin."""
    marg = vr.marginal.any(axis=1) if vr.marginal is not None else np.zeros(vr.index.size, bool)
    return {"marginal": int(marg.sum()), "marginal_passed": int((marg & vr.passed).sum()),
            "marginal_by_margin": {n: int(vr.marginal[:, j].sum())
                                   for j, n in enumerate(vr.constraint_names)
                                   if vr.marginal is not None and vr.marginal[:, j].any()}}
