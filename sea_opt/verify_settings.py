"""The `[verify]` section of a study read into VerifySettings: scenarios, limits,
controller, friction, sensor and load range of the time-domain stage (sea_opt.verify). Units:
SI inside; the config keys carry theirs."""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import model
from ._types import TWO_PI
from .coupled import LoadRange
from .errors import ConfigError
from .rollout import (
    Controller,
    Friction,
    Sensor,
)
from .scenarios import LoadMotion, Ramp, Sine, Step

CONSTRAINTS_BY_SCENARIO = {
    "step": ("rollout_step_overshoot", "rollout_step_settling"),
    "sine": ("rollout_sine_amplitude",),
    "stiction": ("rollout_static_error",),
    "impedance": ("rollout_impedance",),
}
"""The margins each scenario contributes (rollout_sampled_stability is always present)."""

METRIC_COLUMNS = ("sampled_radius", "step_overshoot", "step_rise_time_s", "step_settling_time_s",
                  "sine_amplitude", "sine_saturation_ratio", "sine_held_amplitude",
                  "sine_lfb_closed_form", "static_error", "static_error_closed_form",
                  "static_error_spread", "impedance", "coupled_radius",
                  "coupled_worst_load_mass", "coupled_worst_stiffness",
                  "impedance_passive", "sampled_passivity_min",
                  "sampled_passivity_frequency_hz", "status")
"""Per-design rollout metrics (force in N or N m; impedance in N/m or N m/rad; the sampled
loop's passivity min Re Z_s(jω) in N s/m or N m s/rad, sea_opt.coupled.sampled_passivity)."""


@dataclass(frozen=True)
class VerifySettings:
    """The resolved [verify] section (SI: N, m, s; rotary N m, rad)."""

    scenarios: tuple[str, ...]
    max_candidates: int
    neighbourhood_k_s_steps: int
    chunk_size: int
    controller: Controller
    friction: Friction
    sensor: Sensor
    seed: int
    step: Step
    sine: Sine
    impedance: LoadMotion
    stiction: Ramp
    step_overshoot_max: float
    step_settling_time_max_s: float
    sine_amplitude_error_max: float
    static_error_max: float
    impedance_max: float
    spring_travel: float
    objectives: tuple[str, ...] = ()
    """Rollout metrics (sea_opt.objectives.VERIFY_OBJECTIVES) added to the verified front's
    objectives."""
    reference_substeps: int = 32
    """Sub-steps per control period of the float64 confirmation (sea_opt.confirm)."""
    reference_runs: int = 8
    """Confirmation runs per design (sensor quantizer phase and noise drawn per run)."""
    screen_band: float = 0.5
    """A screened margin above −screen_band sends the design to confirmation."""
    screen_above_designs: int = 64
    """The float32 screen runs only when more designs than this are verified; at most this
    many are confirmed in float64 outright, every scenario of every design but those whose
    exact spectral radius is at least 1 (default: one confirmation batch,
    sea_opt.confirm.BATCH_DESIGNS)."""
    motor_envelope: str = "four_quadrant"
    """sea_opt.rollout.Limits.motor_envelope of every rollout."""
    load: object = None
    """sea_opt.coupled.LoadRange of [load] (coupled_stability), or None."""
    drivetrain: object = None
    """sea_opt.verify_drivetrain.DrivetrainSettings (backlash, a spring table), or None: the
    linear spring k_s."""

    @property
    def constraint_names(self) -> tuple[str, ...]:
        out = ["rollout_sampled_stability"] + (["coupled_stability"] if self.load else [])
        for sc in ("step", "sine", "stiction", "impedance"):
            if sc in self.scenarios:
                out += CONSTRAINTS_BY_SCENARIO[sc]
        return tuple(out)

    def describe(self) -> dict:
        """The settings as plain numbers for summary.json."""
        c, f, se = self.controller, self.friction, self.sensor
        return {"sample_rate_hz": c.sample_rate_hz, "delay_samples": c.delay_samples,
                "derivative_cutoff_hz": c.derivative_cutoff_hz, "substeps": c.substeps,
                "reference_substeps": self.reference_substeps,
                "reference_runs": self.reference_runs, "screen_band": self.screen_band,
                "screen_above_designs": self.screen_above_designs,
                "motor_envelope": self.motor_envelope,
                "stiction": float(f.stiction_N), "coulomb": float(f.coulomb_N),
                "noise_std": se.noise_std_N, "quantization": se.quantization_N,
                "deflection_resolution_SI": se.deflection_resolution_m,
                "deflection_noise_std_SI": se.deflection_noise_std_m,
                "seed": self.seed, "scenarios": list(self.scenarios),
                "step_amplitude": self.step.amplitude_N, "step_horizon_s": self.step.horizon_s,
                "sine_amplitude": self.sine.amplitude_N,
                "sine_frequency_hz": self.sine.frequency_hz,
                "sine_horizon_s": self.sine.horizon_s,
                "impedance_amplitude_SI": self.impedance.amplitude_m,
                "impedance_frequency_hz": self.impedance.frequency_hz,
                "stiction_ramp_rate_per_s": self.stiction.rate_N_per_s,
                "stiction_horizon_s": self.stiction.horizon_s,
                "limits": {"step_overshoot_max": self.step_overshoot_max,
                           "step_settling_time_max_s": self.step_settling_time_max_s,
                           "sine_amplitude_error_max": self.sine_amplitude_error_max,
                           "static_error_max": self.static_error_max,
                           "impedance_max": self.impedance_max},
                **({"drivetrain": self.drivetrain.describe()} if self.drivetrain else {})}


def settings(c: dict, path, rotary: bool, req: model.Requirements, lim) -> VerifySettings | None:
    """[verify] of a resolved config → VerifySettings (None when the stage is off).

    Errors name the file and key (ConfigError).
    """
    v = c["verify"]
    if not v["enabled"]:
        return None
    f = "N_m" if rotary else "N"
    x = "deg" if rotary else "mm"
    ctl = c["controller"]

    def pick(key, fallback):
        return v[key] if v[key] is not None else fallback

    def fail(key, why):
        raise ConfigError(f"{path}: verify.{key} {why}")

    rate = pick("sample_rate_hz", ctl["sample_rate_hz"] if ctl["sample_rate_hz"] else 1000.0)
    try:
        controller = Controller(sample_rate_hz=float(rate), substeps=v["substeps"],
                                derivative_cutoff_hz=float(pick("derivative_cutoff_hz",
                                                                ctl["derivative_cutoff_hz"])),
                                delay_samples=pick("delay_samples", ctl["delay_samples"]))
    except ValueError as exc:
        raise ConfigError(f"{path}: [verify]: {exc}") from None
    stiction = float(pick(f"stiction_{f}", float(req.stiction_force)))
    coulomb = float(pick(f"coulomb_{f}", stiction))
    if coulomb > stiction:
        fail(f"coulomb_{f}", f"({coulomb:g}) must not exceed verify.stiction_{f} "
             f"({stiction:g}): breakaway is at least the kinetic friction")
    sensor = _sensor(c, rotary, v, f)
    F_req = float(req.force_required)
    f_o = float(lim.omega_o) / TWO_PI
    T = controller.period_s
    scen = v["scenarios"]

    step_amp = float(pick(f"step_amplitude_{f}", F_req))
    if v["step_horizon_s"] < 10 * T:
        fail("step_horizon_s", f"must hold at least 10 control periods ({10 * T:g} s)")
    step = Step(amplitude_N=step_amp, horizon_s=v["step_horizon_s"])

    f_sine = pick("sine_frequency_hz", f_o)
    if "sine" in scen and not f_sine > 0:
        fail("sine_frequency_hz", "is required: requirements.operational_bandwidth_hz is 0")
    f_sine = f_sine if f_sine > 0 else 1.0
    n = v["sine_periods"]
    sine = Sine(amplitude_N=float(pick(f"sine_amplitude_{f}", F_req)), frequency_hz=f_sine,
                horizon_s=n / f_sine, settle_s=(n - n // 2) / f_sine)

    f_imp = pick("impedance_frequency_hz", float(req.impedance_band) / TWO_PI)
    if not f_imp > 0:
        f_imp = f_o
    if "impedance" in scen and not f_imp > 0:
        fail("impedance_frequency_hz", "is required: no impedance band or operational "
             "bandwidth to default to")
    f_imp = f_imp if f_imp > 0 else 1.0
    amp = v[f"impedance_amplitude_{x}"]
    amp_si = math.radians(amp) if rotary else amp * 1e-3
    n = v["impedance_periods"]
    imp = LoadMotion(amplitude_m=amp_si, frequency_hz=f_imp, horizon_s=n / f_imp,
                     settle_s=(n - n // 2) / f_imp)

    rate_key = f"stiction_ramp_rate_{f}_per_s"
    ramp_rate = pick(rate_key, 10.0 * stiction if stiction > 0 else 0.1 * F_req)
    h = v["stiction_horizon_s"]
    if h < 10 * T:
        fail("stiction_horizon_s", f"must hold at least 10 control periods ({10 * T:g} s)")
    ramp = Ramp(rate_N_per_s=float(ramp_rate), horizon_s=h, settle_s=0.2 * h)
    return VerifySettings(
        scenarios=tuple(scen), max_candidates=v["max_candidates"],
        neighbourhood_k_s_steps=v["neighbourhood_k_s_steps"], chunk_size=v["chunk_size"],
        controller=controller, friction=Friction(coulomb_N=coulomb, stiction_N=stiction),
        sensor=sensor, seed=pick("seed", c["study"]["seed"]), step=step, sine=sine,
        impedance=imp, stiction=ramp, step_overshoot_max=v["step_overshoot_max"],
        step_settling_time_max_s=v["step_settling_time_max_s"],
        sine_amplitude_error_max=v["sine_amplitude_error_max"],
        static_error_max=float(lim.stiction_error_max), impedance_max=float(lim.impedance_max),
        spring_travel=float(lim.travel), objectives=tuple(v["objectives"]),
        reference_substeps=v["reference_substeps"], reference_runs=v["reference_runs"],
        screen_band=float(v["screen_band"]),
        screen_above_designs=v["screen_above_designs"], motor_envelope=v["motor_envelope"],
        load=_load_range(c, rotary))


def _load_range(c: dict, rotary: bool):
    """[load] → sea_opt.coupled.LoadRange (None without the section)."""

    ld = c["load"]
    if not ld["present"]:
        return None
    m, k, b = ("kg_m2", "N_m_per_rad", "N_m_s_per_rad") if rotary else ("kg", "N_per_m",
                                                                          "N_s_per_m")
    return LoadRange(mass=(ld[f"mass_min_{m}"], ld[f"mass_max_{m}"]),
                     mass_count=ld["mass_count"],
                     stiffness=(ld[f"stiffness_min_{k}"], ld[f"stiffness_max_{k}"]),
                     stiffness_count=ld["stiffness_count"],
                     damping=tuple(float(x) for x in ld[f"damping_{b}"]))


def _sensor(c: dict, rotary: bool, v: dict, f: str) -> Sensor:
    """The rollouts' sensor: the study's [sensor] (a deflection sensor reads k_s × a
    quantized, noisy deflection: quantum and noise per design) or, without it, the
    verify.quantization / noise_std keys (a load cell)."""
    sn = c["sensor"]
    if not sn["present"]:
        return Sensor(noise_std_N=v[f"noise_std_{f}"], quantization_N=v[f"quantization_{f}"])
    if sn["kind"] == "load_cell":
        return Sensor(noise_std_N=sn[f"force_noise_std_{f}"],
                      quantization_N=sn[f"force_resolution_{f}"])
    to_si = math.radians if rotary else (lambda mm: mm * 1e-3)
    x = "deg" if rotary else "mm"
    return Sensor(deflection_resolution_m=to_si(sn[f"resolution_{x}"]),
                  deflection_noise_std_m=to_si(sn[f"noise_std_{x}"]))
