"""A design-sweep study set up from its config: the design space (pairs × k_s × gains), the
requirements and limits, the controller, the sensor and the time-domain settings; no
candidate is evaluated here. `Setup` is what every later stage reads."""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np

from .. import constraints, jobsize, kernel, model, space, task_config, verify_drivetrain
from .. import verify as verify_stage
from .._types import TWO_PI
from ..errors import ConfigError, UserError
from ..sampled import Controller
from . import parts
from .schema import resolve

CONSTRAINT_NAMES = kernel.CONSTRAINT_NAMES


@dataclass(frozen=True)
class Setup:
    config: dict
    path: Path
    space: space.DesignSpace
    req: model.Requirements
    lim: constraints.Limits
    sensor_resolution: np.ndarray
    """(deflection step [m or rad], force step [N or N m]): `sensor_resolution`."""
    objectives: tuple[str, ...]
    rotary: bool
    motors: dict
    controller: object = None
    """A sea_opt.sampled.Controller when [controller] sets a sample rate (the sampled-loop
    stability constraint is then applied), else None."""
    verify: object = None
    """sea_opt.verify.VerifySettings when [verify] is on (the time-domain stage), else None."""
    doubtful: dict | None = None
    """Swept part name → the catalog's doubtful-value note (summary.json doubtful_parts)."""

    @property
    def constraint_names(self) -> tuple[str, ...]:
        extra = ("sampled_loop_stability",) if self.controller is not None else ()
        tasks = task_config.TASK_CONSTRAINTS if self.space.task is not None else ()
        return CONSTRAINT_NAMES + extra + tasks

    @functools.cached_property
    def problem(self) -> kernel.DesignProblem:
        """The study as a sea_opt.kernel.DesignProblem (float64 device arrays, built once;
        concrete even when first asked for inside a jit trace, so the cached arrays are
        never that trace's tracers)."""
        with jax.ensure_compile_time_eval():
            return kernel.DesignProblem.from_space(self.space, self.req, self.lim,
                                                   self.sensor_resolution, self.objectives,
                                                   self.controller)

    @functools.cached_property
    def axes(self) -> dict:
        """The grid's k_s, g1, g2 axes as float64 device arrays (sea_opt.kernel.grid_axes)."""
        return kernel.grid_axes(self.space)



def setup(config: dict, path: Path) -> Setup:
    """Validate the config and build the design space (no candidate evaluated yet)."""
    c = resolve(config, path)
    rotary = c["study"]["actuator"] == "rotary"
    motors, chosen = parts.load_motors(c, path)
    pairs = parts.rotary_pairs if rotary else parts.linear_pairs
    combos, task_fields, doubtful = pairs(c, path, motors, chosen)
    req, lim, resolution = (_rotary_limits if rotary else _linear_limits)(c)
    if c["parts"]["plant"]:
        combos, chosen = parts.fitted_plant(c, path, rotary), []
    g1, g2 = _gain_axes(c)
    try:
        _check_axis_sizes(c, len(combos), g1.size * g2.size)
    except UserError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    task = None
    if "task" in c:
        task = task_config.TaskData(drive=task_config.drive_table(task_fields),
                                    profiles=tuple(task_config.profiles(c["task"], path)),
                                    quadrant_efficiency=c["task"]["quadrant_efficiency"])
    sp = c["spring"]
    k_lo, k_hi = ((sp["k_s_min_N_m_per_rad"], sp["k_s_max_N_m_per_rad"]) if rotary
                  else (sp["k_s_min_N_per_m"], sp["k_s_max_N_per_m"]))
    ds = space.DesignSpace(combos=tuple(combos), k_s=space.log_grid(k_lo, k_hi, sp["k_s_count"]),
                           gain_mode=c["gains"]["mode"], g1=g1, g2=g2, task=task)
    controller = _controller(c, path)
    resolution = sensor_resolution(c, rotary, resolution)
    vs = verify_stage.settings(c, path, rotary, req, lim)
    if vs is not None:  # backlash and a spring table of the rollouts (per pair)
        dt = verify_drivetrain.resolve(c["verify"], path, rotary,
                                       [x.transmission for x in combos],
                                       parts.catalog_backlash_arcmin(c, path),
                                       [x.lead_mm for x in combos])
        vs = dataclasses.replace(vs, drivetrain=dt)
    _check_stage_sizes(c, path, controller, vs)
    doubtful.update({n: motors[n].doubtful for n in chosen if motors[n].doubtful})
    return Setup(config=c, path=path, space=ds, req=req, lim=lim, sensor_resolution=resolution,
                 objectives=tuple(c["objectives"]["names"]), rotary=rotary,
                 motors={n: motors[n] for n in chosen}, controller=controller, verify=vs,
                 doubtful=doubtful)


def _rotary_limits(c: dict) -> tuple[model.Requirements, constraints.Limits, float]:
    """(requirements, limits, the legacy deflection resolution [rad]) of a rotary study."""
    sp, r = c["spring"], c["requirements"]
    travel = math.radians(sp["max_deflection_deg"])
    req = model.Requirements(force_required=r["torque_required_N_m"],
                             stiction_force=r["stiction_torque_N_m"],
                             impedance_band=TWO_PI * (r["impedance_band_hz"]
                                                      if r["impedance_band_hz"] is not None
                                                      else r["operational_bandwidth_hz"]))
    lim = constraints.Limits(
        omega_o=TWO_PI * r["operational_bandwidth_hz"],
        stiction_error_max=r["stiction_error_max_N_m"],
        impedance_max=r["impedance_max_N_m_per_rad"], peak_force=r["peak_torque_N_m"],
        task_speed=r["task_speed_rad_per_s"], rms_force=r["rms_torque_N_m"], travel=travel,
        zeta_min=r["zeta_c_min"], zeta_max=r["zeta_c_max"],
        force_at_speed=float(r["force_at_speed"]),
        average_speed=r["average_speed_rad_per_s"])
    return req, lim, math.radians(r["sensor_resolution_deg"])


def _linear_limits(c: dict) -> tuple[model.Requirements, constraints.Limits, float]:
    """(requirements, limits, the legacy deflection resolution [m]) of a linear study."""
    sp, r = c["spring"], c["requirements"]
    travel = sp["max_deflection_mm"] * 1e-3
    band = r["impedance_band_hz"] if r["impedance_band_hz"] is not None \
        else r["operational_bandwidth_hz"]
    req = model.Requirements(force_required=r["force_required_N"],
                             stiction_force=r["stiction_force_N"],
                             impedance_band=TWO_PI * band)
    lim = constraints.Limits(
        omega_o=TWO_PI * r["operational_bandwidth_hz"],
        stiction_error_max=r["stiction_error_max_N"],
        impedance_max=r["impedance_max_N_per_m"], peak_force=r["peak_force_N"],
        task_speed=r["task_speed_m_per_s"], rms_force=r["rms_force_N"], travel=travel,
        zeta_min=r["zeta_c_min"], zeta_max=r["zeta_c_max"],
        force_at_speed=float(r["force_at_speed"]),
        average_speed=r["average_speed_m_per_s"], life_h=r["life_h"],
        life_mean_force=(r["life_mean_force_N"] if r["life_mean_force_N"] is not None
                         else r["rms_force_N"]))
    return req, lim, r["sensor_resolution_mm"] * 1e-3


def _gain_axes(c: dict) -> tuple[np.ndarray, np.ndarray]:
    """The two gain axes: ω_c [rad/s] and ζ_c (mode 'targets'), or K_p and K_d [s]."""
    g = c["gains"]
    if g["mode"] == "targets":
        return (np.array(g["omega_c_hz"], dtype=np.float64) * TWO_PI,
                np.array(g["zeta_c"], dtype=np.float64))
    return np.array(g["K_p"], dtype=np.float64), np.array(g["K_d_s"], dtype=np.float64)


def _controller(c: dict, path: Path) -> Controller | None:
    """The sampled controller of [controller] (None without a sample rate)."""
    if c["controller"]["sample_rate_hz"] is None:
        return None
    try:
        return Controller(sample_rate_hz=c["controller"]["sample_rate_hz"],
                          derivative_cutoff_hz=c["controller"]["derivative_cutoff_hz"],
                          delay_samples=c["controller"]["delay_samples"])
    except ValueError as exc:
        raise ConfigError(f"{path}: [controller]: {exc}") from None


def _check_axis_sizes(c: dict, n_combos: int, n_gains: int) -> None:
    """Refuse a design space whose axes cannot be held (the candidates themselves stream:
    memory is set by outputs.chunk_size, not by their count)."""
    n_k = c["spring"]["k_s_count"]
    # The k_s axis lives on the host and the device, and np.geomspace makes two temporaries.
    jobsize.check_memory(f"spring.k_s_count = {n_k}", 4.0 * 8.0 * n_k,
                         f"the k_s axis of {n_k} float64 values, on the host and the device")
    n = n_combos * n_k * n_gains
    if n >= 2**62:
        raise UserError(f"spring.k_s_count = {n_k}: {n_combos} pairs x {n_k} x {n_gains} "
                          f"gain points = {n:.3g} candidates; at most 2^62 can be indexed")
    jobsize.check_memory(f"outputs.chunk_size = {c['outputs']['chunk_size']}",
                         2000.0 * min(c["outputs"]["chunk_size"], n),
                         "about 2 kB of metrics, margins and objectives per candidate in a chunk")


def _check_stage_sizes(c: dict, path: Path, controller, vs) -> None:
    """Refuse sampled-loop and time-domain settings whose programs cannot fit in memory."""
    try:
        if controller is not None:
            jobsize.check_delay("controller.delay_samples", controller.delay_samples,
                                c["outputs"]["chunk_size"])
        if vs is not None:
            jobsize.check_substeps("verify.substeps", vs.controller.substeps)
            jobsize.check_delay("verify.delay_samples", vs.controller.delay_samples,
                                vs.chunk_size)
            nyquist = vs.controller.sample_rate_hz / 2.0
            for name, key, f in (("sine", "verify.sine_frequency_hz", vs.sine.frequency_hz),
                                 ("impedance", "verify.impedance_frequency_hz",
                                  vs.impedance.frequency_hz)):
                if name in vs.scenarios and f >= nyquist:
                    raise UserError(f"{key} = {f:g}: at or above the Nyquist frequency "
                                    f"{nyquist:g} Hz of the {vs.controller.sample_rate_hz:g} Hz "
                                    "controller; the sampled loop would see an alias; lower "
                                    "it or raise verify.sample_rate_hz")
    except UserError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def time_estimate_s(s: Setup) -> tuple[float, str]:
    """Rough wall time of the sweep and the time-domain stage [s], and how it was reckoned."""
    n = s.space.size
    sweep_s = n / jobsize.CLOSED_FORM_PER_S
    parts = [f"{n:,} candidates"]
    if s.controller is not None:
        sweep_s += jobsize.eigen_seconds(s.controller.delay_samples, n)
        parts.append(f"a {4 + s.controller.delay_samples}-state eigenproblem each")
    vs = s.verify
    if vs is not None:
        designs = min(n, vs.max_candidates)
        scenarios = {"step": vs.step, "sine": vs.sine, "impedance": vs.impedance,
                     "stiction": vs.stiction}
        steps = sum(vs.controller.steps(scenarios[name].horizon_s) for name in vs.scenarios)
        sweep_s += designs * steps * vs.controller.substeps / jobsize.ROLLOUT_SUBSTEPS_PER_S
        sweep_s += jobsize.eigen_seconds(vs.controller.delay_samples, designs)
        parts.append(f"up to {designs:,} designs x {steps:,} control steps x "
                     f"{vs.controller.substeps} sub-steps in the time domain")
    return sweep_s, ", ".join(parts)


def sensor_resolution(c: dict, rotary: bool, legacy: float) -> np.ndarray:
    """(deflection step [m or rad], force step [N or N m]) of the study's one sensor
    ([sensor]; without it requirements.sensor_resolution_*, a deflection step): the force
    resolution of a design is k_s × the first plus the second (one of them is 0)."""
    sn = c["sensor"]
    if not sn["present"]:
        return np.array([legacy, 0.0])
    if sn["kind"] == "load_cell":
        return np.array([0.0, sn["force_resolution_N_m" if rotary else "force_resolution_N"]])
    step = math.radians(sn["resolution_deg"]) if rotary else sn["resolution_mm"] * 1e-3
    return np.array([step, 0.0])
