"""The design-sweep study: catalog parts × k_s × gains → constraints → Pareto front → outputs.

Flow (one way): config (sweep_config) → DesignSpace (space) → one-candidate kernel
(`candidate`, reusing sea_opt.model and sea_opt.constraints), vmapped once and jitted, run
over fixed-size chunks of flat indices → per-constraint counts, a deterministic plot sample,
and a running Pareto front merged chunk by chunk (memory bounded by chunk + front, whatever
N) → the paper's closed-form k_s intervals per (motor, transmission, ω_c, ζ_c) → the chosen
designs (knee point and the best design per objective) and their curves → results folder
written atomically (summary.json, pareto.csv, ks_intervals.csv, plots).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import resource
import sys
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import (
    batching,
    catalog,
    constraints,
    design,
    infeasibility,
    jobsize,
    kernel,
    model,
    pareto,
    quality,
    refine_study,
    report,
    space,
    spring_mass,
    task_config,
    task_study,
    transmission,
)
from . import checkpoint as ckpt
from . import verify as verify_stage
from ._types import TWO_PI
from .errors import ConfigError, Interrupted, UserError
from .hardware import Gearbox, Plant, Spring, motor_envelope
from .io import atomic_directory, format_float
from .objectives import OBJECTIVES
from .plots import study as plots_study
from .plots import task as plots_task
from .progress import Progress
from .report import points as report_points
from .results import StudySummary, config_hash
from .rows import csv_text as _csv_text
from .rows import design_rows, grid_evals, verify_cells, write_rows_csv  # noqa: F401
from .sampled import Controller
from .sweep_config import resolve

CONSTRAINT_NAMES = kernel.CONSTRAINT_NAMES
METRIC_NAMES = kernel.METRIC_NAMES


# ---------------------------------------------------------------------------------------------
# Setup: config → space, requirements, limits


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
    """A sea_opt.rollout.Controller when [controller] sets a sample rate (the sampled-loop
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
        """The study as a sea_opt.kernel.DesignProblem (float64 device arrays, built once)."""
        return kernel.DesignProblem.from_space(self.space, self.req, self.lim,
                                               self.sensor_resolution, self.objectives,
                                               self.controller)

    @functools.cached_property
    def axes(self) -> dict:
        """The grid's k_s, g1, g2 axes as float64 device arrays (sea_opt.kernel.grid_axes)."""
        return kernel.grid_axes(self.space)


def design_space_hash(ds: space.DesignSpace, peak_current_A: float | None = None) -> str:
    """SHA-256 of the swept space itself: every (motor, transmission) pair's catalog-derived
    figures, the k_s values and the gain axes. The config hash names the parts; this one
    changes when a catalog row behind them changes. `peak_current_A` [A] (the amplifier cap,
    `[parts] peak_current_A`) is hashed when set, even where it caps no motor."""
    h = hashlib.sha256(repr(ds.combos).encode())
    for axis in (ds.k_s, ds.g1, ds.g2):
        h.update(np.ascontiguousarray(axis, dtype=np.float64).tobytes())
    h.update(ds.gain_mode.encode())
    if ds.task is not None:
        h.update(ds.task.digest())
    if peak_current_A is not None:
        h.update(f"peak_current_A={float(peak_current_A)!r}".encode())
    return h.hexdigest()


def cap_peak_current(m: catalog.CatalogMotor, peak_current_A: float) -> catalog.CatalogMotor:
    """The motor as an amplifier limited to `peak_current_A` [A] drives it: peak torque
    min(T_peak, K_t I_peak) [N m], continuous torque min(T_cont, K_t I_peak); other fields
    unchanged. F_sat = eta 2pi/lead min(T_peak, K_t I_peak) then follows from `lump`."""
    limit = m.motor.torque_constant_N_m_per_A * peak_current_A
    if limit >= m.motor.peak_torque_N_m:
        return m
    motor = dataclasses.replace(m.motor, peak_torque_N_m=limit,
                                continuous_torque_N_m=min(m.motor.continuous_torque_N_m, limit))
    return dataclasses.replace(m, motor=motor, peak_torque_basis=(
        f"K_t x {peak_current_A!r} A amplifier peak current (below the {m.peak_torque_basis})"))


def at_bus_voltage(m: catalog.CatalogMotor, bus_voltage_V: float) -> catalog.CatalogMotor:
    """The motor on a drive bus of `bus_voltage_V` [V] (hardware.motor_envelope): no-load
    speed V/K_t [rad/s], peak torque min(T_peak, K_t V/R) [N m] (continuous torque capped
    likewise); the bases say so."""
    tau0, omega0 = motor_envelope(m.motor, bus_voltage_V, m.terminal_resistance_ohm)
    motor = dataclasses.replace(m.motor, peak_torque_N_m=tau0, no_load_speed_rad_s=omega0,
                                continuous_torque_N_m=min(m.motor.continuous_torque_N_m, tau0))
    peak_basis = m.peak_torque_basis if tau0 >= m.motor.peak_torque_N_m else (
        f"stall torque K_t x {bus_voltage_V!r} V / R (below the {m.peak_torque_basis})")
    return dataclasses.replace(m, motor=motor, peak_torque_basis=peak_basis, speed_basis=(
        f"no-load speed {bus_voltage_V!r} V / K_t (bus voltage; printed: {m.speed_basis})"))


def _spring_mass_coefficient(sp: dict, r: dict, rotary: bool) -> float:
    """C [kg N/m or kg N m/rad] of the spring-mass model m = C/k_s (sea_opt.spring_mass) from
    the resolved [spring] and [requirements] sections; 0 for kind 'fixed'."""
    if sp["kind"] == "fixed":
        return 0.0
    unit = "N_m" if rotary else "N"
    force = sp[f"design_force_{unit}"]
    if force is None:
        peak = r["peak_torque_N_m"] if rotary else r["peak_force_N"]
        force = peak if peak > 0 else (r["torque_required_N_m"] if rotary
                                       else r["force_required_N"])
    shear = sp["kind"] in spring_mass.SHEAR_KINDS
    modulus = sp["modulus_GPa"] * 1e9 if sp["modulus_GPa"] is not None else (
        spring_mass.MUSIC_WIRE.modulus_Pa if shear else None)
    stress = sp["allowable_stress_MPa"] * 1e6 if sp["allowable_stress_MPa"] is not None else (
        spring_mass.MUSIC_WIRE.allowable_stress_Pa if shear else None)
    material = spring_mass.SpringMaterial(modulus_Pa=modulus, allowable_stress_Pa=stress,
                                          density_kg_m3=sp["density_kg_m3"])
    return spring_mass.mass_coefficient(sp["kind"], force, material)


def _screws(t: dict, path: Path) -> list[tuple]:
    """(Ballscrew, lead_mm, ratings, k_t, doubtful note) of the study's screws: the `leads_mm`
    list (solid steel shaft of screw_diameter_mm, no ratings) or catalog `ballscrews` rows
    (their own diameter, nut mass where printed, efficiencies, ratings, axial stiffness)."""
    if t["leads_mm"] is not None:
        leads = catalog.load_leads_mm() if t["leads_mm"] == "catalog" else t["leads_mm"]
        return [(space.screw(lead, t["efficiency"], t["screw_diameter_mm"],
                             t["screw_length_mm"], t["nut_mass_g"] * 1e-3,
                             t["viscous_friction_N_s_per_m"]), float(lead), None, math.inf, "")
                for lead in leads]
    rows = catalog.load_ballscrews()
    if t["ballscrews_csv"]:
        rows.update(catalog.load_ballscrews(_paths(path, t["ballscrews_csv"])))
    names = _select(t["ballscrews"], rows, "ballscrew", "transmission.ballscrews", path)
    out = []
    for name in names:
        b = rows[name]
        nut_g = b.nut_mass_g if b.nut_mass_g is not None else t["nut_mass_g"]
        eff = b.efficiency_forward if b.efficiency_forward is not None else t["efficiency"]
        screw = dataclasses.replace(
            space.screw(b.lead_mm, eff, b.nominal_diameter_mm, t["screw_length_mm"],
                        nut_g * 1e-3, t["viscous_friction_N_s_per_m"]),
            name=name, backdrive_efficiency=b.efficiency_backdrive)
        ratings, k_t = transmission.ballscrew_ratings(b, t["screw_length_mm"],
                                                      t["screw_mounting"])
        out.append((screw, b.lead_mm, ratings, k_t, b.doubtful))
    return out


def _paths(cfg_path: Path, value: str) -> Path:
    p = Path(value)
    return p if p.is_absolute() else cfg_path.parent / p


def _select(names, available: dict, what: str, key: str, path: Path) -> list[str]:
    if names == "all":
        return list(available)
    missing = [n for n in names if n not in available]
    if missing:
        raise ConfigError(f"{path}: {key}: unknown {what} {', '.join(map(repr, missing))}; "
                          f"known: {', '.join(available)}")
    return list(names)


def _fitted_plant(c: dict, path: Path, rotary: bool) -> list:
    """[parts] plant: the design file's plant as the study's one pair (sea_opt.design)."""
    used = [n for n in c["objectives"]["names"] if n in design.PAIR_ONLY_OBJECTIVES]
    if used:
        raise ConfigError(f"{path}: objectives.names: {', '.join(used)} need the parts' mass "
                          "and continuous force, which [parts] plant (a fitted plant) lacks")
    rms = c["requirements"].get("rms_torque_N_m" if rotary else "rms_force_N")
    if rms:
        raise ConfigError(f"{path}: requirements.{'rms_torque_N_m' if rotary else 'rms_force_N'}"
                          " needs the continuous force, which [parts] plant lacks")
    return [design.plant_combo(_paths(path, c["parts"]["plant"]),
                               "rotary" if rotary else "linear")]


def setup(config: dict, path: Path) -> Setup:
    """Validate the config and build the design space (no candidate evaluated yet)."""
    c = resolve(config, path)
    rotary = c["study"]["actuator"] == "rotary"
    motors: dict = {}
    if c["parts"]["use_catalog"]:
        motors.update(catalog.load_motors())
    if c["parts"]["motors_csv"]:
        extra = catalog.load_motors(_paths(path, c["parts"]["motors_csv"]))
        clash = [n for n in extra if n in motors]
        if clash:
            raise UserError(f"{c['parts']['motors_csv']}: motor name(s) {clash} already in "
                            "the catalog")
        motors.update(extra)
    if not motors and not c["parts"]["plant"]:
        raise ConfigError(f"{path}: parts: no motors (use_catalog = false and no motors_csv)")
    chosen = _select(c["parts"]["motors"], motors, "motor", "parts.motors", path)
    if c["parts"]["bus_voltage_V"] is not None:
        motors = {n: at_bus_voltage(motors[n], c["parts"]["bus_voltage_V"]) for n in chosen}
    if c["parts"]["peak_current_A"] is not None:
        motors = {n: cap_peak_current(motors[n], c["parts"]["peak_current_A"]) for n in chosen}
    sp, r, t = c["spring"], c["requirements"], c["transmission"]
    spring_coeff = _spring_mass_coefficient(sp, r, rotary)
    combos = []
    task_fields = []  # per pair, with a [task] section (sea_opt.task_config)
    doubtful: dict[str, str] = {}
    if rotary:
        boxes = catalog.load_gearboxes()
        if t["gearboxes_csv"]:
            boxes.update(catalog.load_gearboxes(_paths(path, t["gearboxes_csv"])))
        names = _select(t["gearboxes"], boxes, "gearbox", "transmission.gearboxes", path)
        spring = Spring(k_s_N_per_m=1.0, mass_kg=sp["mass_g"] * 1e-3,
                        max_deflection_m=1.0)
        for mname in chosen:
            for gname in names:
                gb = boxes[gname]
                eff = gb.efficiency if gb.efficiency is not None else t["efficiency_assumed"]
                if eff is None:
                    raise ConfigError(f"{path}: transmission.efficiency_assumed is required: "
                                      f"gearbox {gname!r} has no datasheet efficiency")
                box = Gearbox(name=gname, ratio=gb.ratio, efficiency=eff,
                              inertia_kg_m2=gb.input_inertia_kg_m2, mass_kg=gb.mass_kg,
                              viscous_friction_N_m_s_per_rad=t["viscous_friction_N_m_s_per_rad"])
                ratings, k_t = transmission.gearbox_ratings(gb.ratings, gb.ratio,
                                                            r["torque_required_N_m"])
                if gb.doubtful:
                    doubtful[gname] = gb.doubtful
                combos.append(_combo(path, c, motors[mname], box, spring, 0.0, None,
                                     ratings=ratings, k_t=k_t, spring_mass_coeff=spring_coeff))
                if "task" in c:
                    task_fields.append(task_config.drive_fields(
                        motors[mname], box, c["task"], math.radians(sp["max_deflection_deg"]),
                        path, c["parts"]["bus_voltage_V"]))
        k_lo, k_hi = sp["k_s_min_N_m_per_rad"], sp["k_s_max_N_m_per_rad"]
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
        resolution = math.radians(r["sensor_resolution_deg"])
    else:
        spring = Spring(k_s_N_per_m=1.0, mass_kg=sp["mass_g"] * 1e-3, max_deflection_m=1.0)
        screws = _screws(t, path)
        doubtful.update({sc[0].name: sc[4] for sc in screws if sc[4]})
        for mname in chosen:
            for screw, lead, ratings, k_t, _ in screws:
                combos.append(_combo(path, c, motors[mname], screw, spring,
                                     sp["effective_mass_fraction"], lead,
                                     ratings=ratings, k_t=k_t,
                                     spring_mass_coeff=spring_coeff))
        k_lo, k_hi = sp["k_s_min_N_per_m"], sp["k_s_max_N_per_m"]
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
        resolution = r["sensor_resolution_mm"] * 1e-3
    if c["parts"]["plant"]:
        combos, chosen = _fitted_plant(c, path, rotary), []
    g = c["gains"]
    if g["mode"] == "targets":
        g1 = np.array(g["omega_c_hz"], dtype=np.float64) * TWO_PI
        g2 = np.array(g["zeta_c"], dtype=np.float64)
    else:
        g1 = np.array(g["K_p"], dtype=np.float64)
        g2 = np.array(g["K_d_s"], dtype=np.float64)
    try:
        _check_axis_sizes(c, len(combos), g1.size * g2.size)
    except UserError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    task = None
    if "task" in c:
        task = task_config.TaskData(drive=task_config.drive_table(task_fields),
                                    profiles=tuple(task_config.profiles(c["task"], path)),
                                    quadrant_efficiency=c["task"]["quadrant_efficiency"])
    ds = space.DesignSpace(combos=tuple(combos), k_s=space.log_grid(k_lo, k_hi, sp["k_s_count"]),
                           gain_mode=g["mode"], g1=g1, g2=g2, task=task)
    controller = None
    if c["controller"]["sample_rate_hz"] is not None:
        try:
            controller = Controller(sample_rate_hz=c["controller"]["sample_rate_hz"],
                                    derivative_cutoff_hz=c["controller"]["derivative_cutoff_hz"],
                                    delay_samples=c["controller"]["delay_samples"])
        except ValueError as exc:
            raise ConfigError(f"{path}: [controller]: {exc}") from None
    resolution = sensor_resolution(c, rotary, resolution)
    vs = verify_stage.settings(c, path, rotary, req, lim)
    _check_stage_sizes(c, path, controller, vs)
    doubtful.update({n: motors[n].doubtful for n in chosen if motors[n].doubtful})
    return Setup(config=c, path=path, space=ds, req=req, lim=lim, sensor_resolution=resolution,
                 objectives=tuple(c["objectives"]["names"]), rotary=rotary,
                 motors={n: motors[n] for n in chosen}, controller=controller, verify=vs,
                 doubtful=doubtful)


def _combo(path: Path, c: dict, motor: catalog.CatalogMotor, transmission, spring: Spring,
           fraction: float, lead_mm: float | None, **extra) -> space.Combo:
    """space.make_combo (`extra`: its ratings, k_t, spring_mass_coeff), with a figure that
    overflows the lumped plant (a catalog cell of 1e308) reported as the motor's row, not a
    traceback. Ratings and k_t may be inf (unrated, rigid)."""
    where = c["parts"]["motors_csv"] or "the shipped catalog"
    head = f"{path}: motor {motor.motor.name!r} ({where}) with {transmission.name}"
    try:
        combo = space.make_combo(motor.motor, transmission, spring, fraction, lead_mm,
                                 **extra)
    except (ValueError, OverflowError) as exc:
        raise ConfigError(f"{head}: the lumped plant is out of range ({exc}); check that "
                          "row's figures") from None
    big = float(np.finfo(np.float32).max)
    # The lumped plant's own figures; stiffness and ratings may be inf by design (rigid, no
    # rating).
    for name in ("m_m", "b_m", "F_sat", "V_sat", "F_cont", "mass"):
        value = getattr(combo, name)
        if name in space.UNBOUNDED_FIELDS and value == math.inf:
            continue
        if not abs(value) < big:
            raise ConfigError(f"{head}: lumped {name} = {value:.3g} is outside the float32 "
                              f"range (the time-domain stage runs in float32); check that "
                              "row's figures")
    return combo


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


# ---------------------------------------------------------------------------------------------
# The sweep


@dataclass(frozen=True)
class PairCounts:
    """Per (motor, transmission) pair (rows in DesignSpace.combos order): valid candidates,
    feasible ones, and the valid ones violating each constraint (columns: constraint names)."""

    valid: np.ndarray
    feasible: np.ndarray
    violations: np.ndarray


def _count_pairs(st: _State, combo: np.ndarray, valid: np.ndarray, feas: np.ndarray,
                 viol: np.ndarray) -> None:
    """Add one chunk's per-pair counts to the running state (combo: pair of each row)."""
    n_pairs = st.pair_valid.size
    st.pair_valid += np.bincount(combo[valid], minlength=n_pairs)
    st.pair_feasible += np.bincount(combo[feas], minlength=n_pairs)
    for j in range(viol.shape[1]):
        st.pair_violations[:, j] += np.bincount(combo[viol[:, j]], minlength=n_pairs)


@dataclass
class SweepResult:
    n: int
    n_valid: int
    n_feasible: int
    violations: dict[str, int]
    sole_violations: dict[str, int]
    pair_counts: PairCounts
    front_index: np.ndarray
    front_f: np.ndarray
    sample_index: np.ndarray
    sample_f: np.ndarray
    sample_feasible: np.ndarray
    timings: dict[str, float]
    candidates: dict[str, np.ndarray] | None
    feasible_index: np.ndarray | None = None
    """Every feasible flat index (sorted) when run_sweep was asked to collect up to
    `collect_feasible` and there were no more than that; else None."""
    devices: int = 1
    """JAX devices each chunk was split over."""
    resumed_from: int = 0
    """First candidate this process evaluated (> 0 when continued from a checkpoint)."""


MERGE_ROWS = 1 << 16
"""Chunk fronts wait in a buffer until at least this many rows (or one chunk) are there; then
they are merged with the running front in one non-dominated filter."""


@dataclass(frozen=True)
class Checkpointing:
    """How run_sweep checkpoints: the file (sea_opt.checkpoint), the seconds between writes
    (0: after every chunk; inf: never) and whether to continue from the file if present."""

    path: Path
    interval_s: float
    resume: bool = False


def checkpoint_key(s: Setup) -> str:
    """What a checkpoint must have been written for: every resolved config key but
    outputs.checkpoint_interval_s, the design space's hash, the candidate count, the
    constraint and objective names, x64, and the sea-opt, jax and jaxlib versions and backend
    (chunks computed by another compiler would not give the same bytes)."""
    cfg = {sec: dict(v) for sec, v in _json_safe(s.config).items()}
    cfg["outputs"].pop("checkpoint_interval_s", None)
    return ckpt.key({"config": cfg, "design_space_sha256": design_space_hash(s.space),
                           "candidates": s.space.size, "constraints": list(s.constraint_names),
                           "objectives": list(s.objectives),
                           "x64": bool(jax.config.jax_enable_x64),
                           "sea_opt": _versions()["sea-opt"], "jax": jax.__version__,
                           "jaxlib": _jaxlib_version(), "backend": jax.default_backend()})


def _jaxlib_version() -> str:
    try:
        return metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return "not installed"


TRIM_EVERY_CHUNKS = 50
"""How often the sweep hands freed heap memory back to the OS (glibc malloc_trim)."""


@functools.lru_cache(maxsize=1)
def _malloc_trim():
    """glibc's malloc_trim, or None where there is none (not Linux, another libc)."""
    import ctypes

    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


def _trim_heap() -> None:
    """Return freed heap pages to the OS. Each chunk's many chunk-sized temporaries leave the
    heap fragmented; without this the peak resident memory of a 10^8-candidate sweep creeps up
    by about a quarter over its 1526 chunks; with it the peak is the same as at 10^6
    (docs/scaling.md)."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


class _State:
    """The running state of a sweep: everything a checkpoint holds and a resume restores."""

    def __init__(self, n_constraints: int, n_objectives: int, collect: bool,
                 n_pairs: int = 1) -> None:
        self.start = 0
        self.n_valid = self.n_feasible = 0
        self.violations = np.zeros(n_constraints, dtype=np.int64)
        self.sole = np.zeros(n_constraints, dtype=np.int64)
        # Per (motor, transmission) pair: valid candidates, feasible ones, and the valid ones
        # violating each constraint (to say which constraints emptied a pair).
        self.pair_valid = np.zeros(n_pairs, dtype=np.int64)
        self.pair_feasible = np.zeros(n_pairs, dtype=np.int64)
        self.pair_violations = np.zeros((n_pairs, n_constraints), dtype=np.int64)
        self.front_i = np.empty(0, dtype=np.int64)
        self.front_f = np.empty((0, n_objectives))
        self.buf_i: list[np.ndarray] = []
        self.buf_f: list[np.ndarray] = []
        self.buffered = 0
        self.samp_i: list[np.ndarray] = []
        self.samp_f: list[np.ndarray] = []
        self.samp_ok: list[np.ndarray] = []
        self.feas_i: list[np.ndarray] | None = [] if collect else None
        self.t_eval = self.t_front = 0.0

    def to_checkpoint(self) -> tuple[dict, dict[str, np.ndarray]]:
        k = self.front_f.shape[1]
        meta = {"next_start": self.start, "n_valid": self.n_valid,
                "n_feasible": self.n_feasible, "buffered": self.buffered,
                "feasible_collected": self.feas_i is not None,
                "evaluate_s": self.t_eval, "pareto_s": self.t_front}
        arrays = {
            "violations": self.violations, "sole_violations": self.sole,
            "pair_valid": self.pair_valid, "pair_feasible": self.pair_feasible,
            "pair_violations": self.pair_violations,
            "front_index": self.front_i, "front_f": self.front_f,
            "buffer_index": np.concatenate([np.empty(0, dtype=np.int64), *self.buf_i]),
            "buffer_f": np.concatenate([np.empty((0, k)), *self.buf_f]),
            "sample_index": np.concatenate([np.empty(0, dtype=np.int64), *self.samp_i]),
            "sample_f": np.concatenate([np.empty((0, k)), *self.samp_f]),
            "sample_feasible": np.concatenate([np.empty(0, dtype=bool), *self.samp_ok]),
        }
        if self.feas_i is not None:
            arrays["feasible_index"] = np.concatenate([np.empty(0, dtype=np.int64),
                                                       *self.feas_i])
        return meta, arrays

    def restore(self, meta: dict, a: dict[str, np.ndarray]) -> None:
        self.start = int(meta["next_start"])
        self.n_valid, self.n_feasible = int(meta["n_valid"]), int(meta["n_feasible"])
        self.buffered = int(meta["buffered"])
        self.t_eval, self.t_front = float(meta["evaluate_s"]), float(meta["pareto_s"])
        self.violations, self.sole = a["violations"], a["sole_violations"]
        self.pair_valid, self.pair_feasible = a["pair_valid"], a["pair_feasible"]
        self.pair_violations = a["pair_violations"]
        self.front_i, self.front_f = a["front_index"], a["front_f"]
        self.buf_i, self.buf_f = [a["buffer_index"]], [a["buffer_f"]]
        self.samp_i, self.samp_f = [a["sample_index"]], [a["sample_f"]]
        self.samp_ok = [a["sample_feasible"]]
        self.feas_i = [a["feasible_index"]] if meta["feasible_collected"] else None


def run_sweep(s: Setup, quiet: bool = True, keep_candidates: bool = False,
              collect_feasible: int = 0, checkpoint: Checkpointing | None = None,
              devices: list | None = None) -> SweepResult:
    """Evaluate every candidate in chunks; return counts, the front and a plot sample.

    collect_feasible > 0: also keep the feasible flat indices while there are at most that
    many (memory bounded by it); SweepResult.feasible_index is None if there were more.
    Each chunk is split over `devices` (default: every JAX device) along a one-axis Mesh
    (sea_opt.batching); the kernel is elementwise, so the device count changes no bit.
    checkpoint: write the running state every `interval_s` and, with `resume`, continue
    from a checkpoint written for the same config and design space (sea_opt.checkpoint);
    ignored with keep_candidates (those rows are not checkpointed) or several processes."""
    t0 = time.perf_counter()
    ds = s.space
    n = ds.size
    sharding = batching.batch_sharding(devices)
    n_dev = batching.device_count(sharding)
    requested = s.config["outputs"]["chunk_size"]
    if ds.task is not None:  # a task candidate holds P x n samples: bound the chunk's memory
        requested = min(requested, ds.task.max_chunk)
    chunk = batching.plan_chunk(requested, max(n, 1), n_dev)
    problem = dataclasses.replace(s.problem, pairs=batching.replicate(s.problem.pairs, sharding),
                                  task=batching.replicate(s.problem.task, sharding))
    axes = batching.replicate(s.axes, sharding)
    stride = max(1, math.ceil(n / s.config["outputs"]["plot_sample"]))
    names = s.constraint_names
    st = _State(len(names), len(s.objectives), collect_feasible > 0, ds.shape[0])
    per_pair = int(np.prod(ds.shape[1:], dtype=np.int64))
    merge_at = max(chunk, MERGE_ROWS)
    keep: dict[str, list] = {"index": [], "metrics": [], "margins": [], "status": []}
    if checkpoint is not None and (keep_candidates or jax.process_count() > 1):
        if checkpoint.resume and checkpoint.path.exists():
            why = ("outputs.candidates_parquet is on" if keep_candidates
                   else "the run has several JAX processes")
            raise UserError(f"--resume: {checkpoint.path} cannot be used because {why} "
                            f"(such runs are not checkpointed); remove the file or run "
                            f"without --resume")
        checkpoint = None
    key = checkpoint_key(s) if checkpoint is not None else None
    resumed_from = 0
    if checkpoint is not None and checkpoint.path.exists():
        if checkpoint.resume:
            st.restore(*ckpt.load(checkpoint.path, key))
            resumed_from = st.start
        else:
            print(f"note: {checkpoint.path} exists; starting over (pass --resume to continue "
                  "from it); it will be replaced", file=sys.stderr)
    last_save = time.perf_counter()
    bar = Progress(f"{s.config['study']['name']}: closed-form sweep", total=n, unit="candidates",
                   quiet=quiet, initial=st.start)
    stop_request = _InterruptAtChunkEnd()
    try:
        for start in range(st.start, n, chunk):
            stop = min(start + chunk, n)
            idx = np.arange(start, start + chunk, dtype=np.int64)
            idx[stop - start:] = start  # pad: reuse one compiled shape, padded rows dropped below
            ta = time.perf_counter()
            e = batching.fetch(kernel.evaluate_grid_batch(problem, axes,
                                                          batching.shard_batch(idx, sharding)))
            metrics, g, status, f, feas = (e.metrics, e.margins, e.status, e.objectives,
                                           e.feasible)
            st.t_eval += time.perf_counter() - ta
            m = stop - start
            g, status, f, feas = g[:m], status[:m], f[:m], feas[:m]
            valid = status == 0
            st.n_valid += int(valid.sum())
            viol = (g > 0) & valid[:, None]
            st.violations += viol.sum(axis=0)
            one = viol.sum(axis=1) == 1
            st.sole += (viol & one[:, None]).sum(axis=0)
            st.n_feasible += int(feas.sum())
            _count_pairs(st, idx[:m] // per_pair, valid, feas, viol)
            if st.feas_i is not None:
                st.feas_i = (None if st.n_feasible > collect_feasible
                             else st.feas_i + [idx[:m][feas]])
            tb = time.perf_counter()
            if feas.any():
                # Filter the chunk's own front first, buffer it, and merge with the running front
                # when the buffer is full (bounded: at most `merge_at` rows wait).
                mask = pareto.non_dominated(f[feas])
                st.buf_i.append(idx[:m][feas][mask])
                st.buf_f.append(f[feas][mask])
                st.buffered += int(mask.sum())
            if st.buffered >= merge_at or (stop == n and st.buffered):
                cand_i = np.concatenate([st.front_i, *st.buf_i])
                cand_f = np.concatenate([st.front_f, *st.buf_f])
                mask = pareto.non_dominated(cand_f)
                st.front_i, st.front_f = cand_i[mask], cand_f[mask]
                st.buf_i, st.buf_f, st.buffered = [], [], 0
            st.t_front += time.perf_counter() - tb
            pick = (idx[:m] % stride) == 0
            st.samp_i.append(idx[:m][pick])
            st.samp_f.append(np.where(np.isfinite(f[pick]), f[pick], np.nan))
            st.samp_ok.append(feas[pick])
            if keep_candidates:
                keep["index"].append(idx[:m])
                keep["metrics"].append(metrics[:m])
                keep["margins"].append(g)
                keep["status"].append(status)
            st.start = stop
            # The last chunk is checkpointed too when the sweep took longer than the interval:
            # a failure in the stages after it then resumes without sweeping again.
            now = time.perf_counter()
            if checkpoint is not None and ((stop < n and now - last_save >= checkpoint.interval_s)
                                           or (stop == n and now - t0 >= checkpoint.interval_s)):
                meta, state = st.to_checkpoint()
                ckpt.save(checkpoint.path, key, {**meta, "candidates": n, "chunk": chunk,
                                                 "devices": n_dev}, state)
                last_save = time.perf_counter()
            if (start // chunk) % TRIM_EVERY_CHUNKS == TRIM_EVERY_CHUNKS - 1:
                _trim_heap()
            bar.update(m)
            if stop_request.requested:  # Ctrl-C: the state is whole here; save it and stop
                bar.close("interrupted")
                _raise_interrupted(s, st, n, chunk, n_dev, checkpoint, key)
    finally:
        stop_request.restore()
    bar.close()
    order = np.argsort(st.front_i, kind="stable")
    cands = None
    if keep_candidates:
        cands = {k: np.concatenate(v) for k, v in keep.items()}
    k = len(s.objectives)
    return SweepResult(
        n=n, n_valid=st.n_valid, n_feasible=st.n_feasible,
        violations=dict(zip(names, map(int, st.violations), strict=True)),
        sole_violations=dict(zip(names, map(int, st.sole), strict=True)),
        pair_counts=PairCounts(st.pair_valid, st.pair_feasible, st.pair_violations),
        front_index=st.front_i[order], front_f=st.front_f[order],
        sample_index=np.concatenate([np.empty(0, dtype=np.int64), *st.samp_i]),
        sample_f=np.concatenate([np.empty((0, k)), *st.samp_f]),
        sample_feasible=np.concatenate([np.empty(0, dtype=bool), *st.samp_ok]),
        timings={"evaluate_s": st.t_eval, "pareto_s": st.t_front,
                 "sweep_total_s": time.perf_counter() - t0, "peak_rss_mib_after_sweep": _rss()},
        candidates=cands,
        feasible_index=None if st.feas_i is None else np.concatenate(
            [np.empty(0, dtype=np.int64), *st.feas_i]),
        devices=n_dev, resumed_from=resumed_from)


class _InterruptAtChunkEnd:
    """The first Ctrl-C (SIGINT) during a sweep is held until the chunk in flight is done,
    so the checkpoint written then is whole; a second one interrupts at once."""

    def __init__(self) -> None:
        import signal
        import threading

        self.requested = False
        self._previous = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)

    def _handler(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def restore(self) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


def _raise_interrupted(s: Setup, st: _State, n: int, chunk: int, n_dev: int,
                       checkpoint: Checkpointing | None, key: str | None) -> None:
    """Write the checkpoint of an interrupted sweep (when the run checkpoints) and raise
    Interrupted saying where it is and how to continue."""
    if checkpoint is None:
        raise Interrupted(f"interrupted at candidate {st.start:,} of {n:,}; this run is not "
                          "checkpointed (outputs.candidates_parquet or several processes), "
                          "so nothing was written; previous results are untouched")
    meta, state = st.to_checkpoint()
    ckpt.save(checkpoint.path, key, {**meta, "candidates": n, "chunk": chunk,
                                     "devices": n_dev}, state)
    raise Interrupted(f"interrupted at candidate {st.start:,} of {n:,}; checkpoint written to "
                      f"{checkpoint.path}; previous results are untouched; continue with the "
                      "same command and --resume")


def evaluate_indices(s: Setup, index: np.ndarray, with_objectives: bool = False) -> tuple:
    """(metrics, margins, status) of chosen flat indices (host arrays; sea_opt.kernel);
    with_objectives: also the objectives (minimization form) as a fourth array."""
    e = grid_evals(s, index)
    out = (e.metrics, e.margins, e.status, e.objectives)
    return out if with_objectives else out[:3]


# ---------------------------------------------------------------------------------------------
# The paper's design procedure: closed-form k_s intervals


@dataclass
class IntervalTable:
    rows: list[dict]


def ks_intervals(s: Setup) -> IntervalTable | None:
    """One row per (motor, transmission, ω_c, ζ_c): the open k_s interval and what binds.

    Only for gains from targets (eqs 19-20); with a K_p/K_d grid the gains do not scale with
    k_s and there is no closed form (None).
    """
    ds = s.space
    if ds.gain_mode != "targets":
        return None
    a = ds.combo_arrays
    nc, n1, n2 = len(ds.combos), ds.g1.size, ds.g2.size
    ic, i1, i2 = np.meshgrid(np.arange(nc), np.arange(n1), np.arange(n2), indexing="ij")
    ic, i1, i2 = ic.ravel(), i1.ravel(), i2.ravel()

    def one(m_m, b_m, F_sat, V_sat, F_cont, ratings, wc, z):
        plant = Plant(m_m=m_m, b_m=b_m, k_s=m_m, F_sat=F_sat, V_sat=V_sat)
        return constraints.ks_interval(plant, wc, z, F_cont, s.req, s.lim, ratings)

    f = jax.jit(jax.vmap(one))
    res = jax.device_get(f(*(jnp.asarray(a[k][ic]) for k in ("m_m", "b_m", "F_sat", "V_sat",
                                                                "F_cont")),
                           space.ratings_of({k: jnp.asarray(v[ic]) for k, v in a.items()}),
                           jnp.asarray(ds.g1[i1]), jnp.asarray(ds.g2[i2])))
    lower, upper, fixed = np.array(res.lower), np.array(res.upper), np.asarray(res.fixed)
    # The bounds hold for the series stiffness of spring and transmission; the spring's own
    # k_s is k/(1 - k/k_t) (inf where k >= k_t). Spring travel (column 1) bounds k_s itself.
    lower[:, 0] = space.spring_from_series(lower[:, 0], a["k_t"][ic])
    upper[:] = space.spring_from_series(upper, a["k_t"][ic][:, None])
    rows = []
    lo_names = constraints.INTERVAL_BOUNDS[:2]
    hi_names = constraints.INTERVAL_BOUNDS[2:]
    for j in range(ic.size):
        combo = ds.combos[ic[j]]
        k_min = float(lower[j].max())
        k_max = float(upper[j].min())
        failed = [constraints.FIXED_CHECKS[q] for q in range(fixed.shape[1]) if fixed[j, q] > 0]
        binding_lo = lo_names[int(np.argmax(lower[j]))] if k_min > 0 else "none"
        binding_hi = hi_names[int(np.argmin(upper[j]))] if np.isfinite(k_max) else "none"
        empty = bool(failed) or not (k_min <= k_max)
        if failed:
            why = "fails " + " and ".join(failed) + " whatever k_s"
        elif not np.isfinite(k_min):
            why = "F_sat below F_req: no k_s reaches the large-force bandwidth"
        elif k_min > k_max:
            why = f"{binding_lo} lower bound exceeds {binding_hi} upper bound"
        else:
            why = ""
        rows.append({
            "motor": combo.motor, "transmission": combo.transmission, "lead_mm": combo.lead_mm,
            "omega_c_hz": float(s.config["gains"]["omega_c_hz"][i1[j]]),
            "zeta_c": float(ds.g2[i2[j]]),
            "k_min": k_min, "k_max": k_max, "empty": empty, "binding_lower": binding_lo,
            "binding_upper": binding_hi, "reason": why,
            **{f"k_{n}": float(lower[j, q]) for q, n in enumerate(lo_names)},
            **{f"k_{n}": float(upper[j, q]) for q, n in enumerate(hi_names)},
        })
    return IntervalTable(rows=rows)


# ---------------------------------------------------------------------------------------------
# Chosen designs and their curves (computed here; plots only draw them)


def choose(front_f: np.ndarray, names: tuple[str, ...]) -> list[tuple[str, int]]:
    """(label, row in front) for the knee point (closest to the ideal in normalized
    objectives) and the best row per objective, without repeats."""
    if front_f.shape[0] == 0:
        return []
    ideal, nadir = front_f.min(axis=0), front_f.max(axis=0)
    z = pareto.normalize(front_f, ideal, nadir)
    picks = [("knee", int(np.argmin(np.linalg.norm(z, axis=1))))]
    for j, n in enumerate(names):
        # Best in objective j; ties broken by the smallest normalized sum.
        r = int(np.lexsort((z.sum(axis=1), front_f[:, j]))[0])
        picks.append((f"best {n.replace('_', ' ')}", r))
    out, seen = [], set()
    for label, r in picks:
        if r not in seen:
            seen.add(r)
            out.append((label, r))
    return out


@dataclass(frozen=True)
class ChosenDesigns:
    """The chosen designs of a front whose rows are grid designs, then (with [refine])
    off-grid ones: one entry per label (knee, best per objective).

    labels: the `choose` labels; row: row in the front; combo: (motor, transmission) pair
    index; values (n × 3): k_s [N/m or N m/rad], then ω_c [rad/s] and ζ_c, or K_p and
    K_d [s] (the study's gain mode); index: flat grid index, −1 for an off-grid design;
    refined_row: row among the front's off-grid designs (sea_opt.refine.StudyRefinement's
    combo, values, verified), −1 for a grid design; f: objectives, minimization form.
    """

    labels: tuple[str, ...]
    row: np.ndarray
    combo: np.ndarray
    values: np.ndarray
    index: np.ndarray
    refined_row: np.ndarray
    f: np.ndarray

    @property
    def on_grid(self) -> np.ndarray:
        return self.index >= 0


def grid_design_values(ds: space.DesignSpace, index: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(pair index, values (n × 3): k_s, g1, g2 in SI) of flat grid indices."""
    ic, ik, i1, i2 = ds.unravel(np.asarray(index, dtype=np.int64))
    return (np.asarray(ic, dtype=np.int64),
            np.stack([ds.k_s[ik], ds.g1[i1], ds.g2[i2]], axis=1).reshape(-1, 3))


def chosen_designs(s: Setup, front_f: np.ndarray, grid_index: np.ndarray,
                   refined_combo: np.ndarray | None = None,
                   refined_values: np.ndarray | None = None) -> ChosenDesigns:
    """`choose` on a front of grid rows (flat indices `grid_index`, first) and off-grid rows
    (`refined_combo`, `refined_values`, after them), rows of `front_f` in that order; the
    picks as (pair, values) for everything computed from them. O(front) (the choice itself
    is a few passes over front_f)."""
    n_grid = int(grid_index.size)
    if refined_combo is None:
        refined_combo = np.empty(0, dtype=np.int64)
        refined_values = np.empty((0, 3))
    if front_f.shape[0] != n_grid + refined_combo.size:
        raise ValueError(f"front_f has {front_f.shape[0]} rows, expected {n_grid} grid + "
                         f"{refined_combo.size} off-grid rows")
    picks = choose(front_f, s.objectives)
    rows = np.array([r for _, r in picks], dtype=np.int64)
    on_grid = rows < n_grid
    index = np.full(rows.size, -1, dtype=np.int64)
    index[on_grid] = np.asarray(grid_index, dtype=np.int64)[rows[on_grid]]
    refined_row = np.where(on_grid, -1, rows - n_grid).astype(np.int64)
    gc, gv = grid_design_values(s.space, index[on_grid])
    combo = np.zeros(rows.size, dtype=np.int64)
    values = np.zeros((rows.size, 3))
    combo[on_grid], values[on_grid] = gc, gv
    off = ~on_grid
    combo[off] = np.asarray(refined_combo, dtype=np.int64)[refined_row[off]]
    values[off] = np.asarray(refined_values, dtype=np.float64)[refined_row[off]]
    return ChosenDesigns(labels=tuple(lab for lab, _ in picks), row=rows, combo=combo,
                         values=values, index=index, refined_row=refined_row,
                         f=front_f[rows].reshape(rows.size, front_f.shape[1]))


def design_curves(s: Setup, index: np.ndarray, freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """|G_cl(jω)|, |Z(jω)| and F_l,max(ω) of grid designs (flat indices) on a frequency grid
    [Hz]; see `design_curves_at`."""
    combo, values = grid_design_values(s.space, index)
    return design_curves_at(s, combo, values, freq_hz)


def design_curves_at(s: Setup, combo: np.ndarray, values: np.ndarray,
                     freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """|G_cl(jω)| [-], |Z(jω)| [N/m or N m/rad] and F_l,max(ω) [N or N m] of designs given as
    (pair index, values = (k_s, g1, g2), SI, the study's gain mode), grid or off-grid, on a
    frequency grid [Hz] (rows: designs, columns: frequencies)."""
    ds = s.space
    a = ds.combo_arrays
    ic = np.asarray(combo, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64).reshape(-1, 3)

    def col(x):  # designs down the rows, frequencies across: plain broadcasting, no compile
        return np.asarray(x, dtype=np.float64).reshape(-1, 1)

    m_m, k_series = space.lumped_at(a, ic, values[:, 0])
    plant = Plant(m_m=col(m_m), b_m=col(a["b_m"][ic]), k_s=col(k_series),
                  F_sat=col(a["F_sat"][ic]), V_sat=col(a["V_sat"][ic]))
    gains = model.gains_for(plant, col(values[:, 1]), col(values[:, 2])) \
        if ds.gain_mode == "targets" else model.Gains(K_p=col(values[:, 1]),
                                                      K_d=col(values[:, 2]))
    g = model.groups(plant, gains)
    w = np.asarray(freq_hz, dtype=np.float64).reshape(1, -1) * TWO_PI
    gcl = np.asarray(model.closed_loop(1j * w, plant, gains))
    z = np.abs(np.asarray(model.impedance(1j * w, plant, gains)))
    lfb = np.asarray(plant.F_sat * model.lfb_ratio(w / np.asarray(g.omega_n),
                                                   np.asarray(g.B_emf)))
    return {"freq_hz": freq_hz, "gcl": np.abs(gcl), "gcl_phase_deg": np.degrees(np.angle(gcl)),
            "impedance": z, "lfb_force": lfb}


# ---------------------------------------------------------------------------------------------
# Outputs


def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for pkg in ("sea-opt", "jax", "numpy", "matplotlib", "pyarrow", "pymoo"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def run_sweep_study(config: dict, path: Path, out_dir: Path, quiet: bool = False,
                    resume: bool = False) -> StudySummary:
    """The `sea-opt run` job for kind = 'design-sweep'. Results replace `out_dir` atomically.

    The sweep checkpoints to `<out_dir>.checkpoint.npz` every outputs.checkpoint_interval_s;
    resume=True continues from it (see docs/scaling.md); it is removed once results are in."""
    t_start = time.perf_counter()
    s = setup(config, path)
    estimate_s, how = time_estimate_s(s)
    jobsize.note_if_long(f"{s.config['study']['name']} ({how})", estimate_s, quiet)
    o = s.config["outputs"]
    want_parquet = o["candidates_parquet"]
    if want_parquet and s.space.size > o["candidates_parquet_max"]:
        raise ConfigError(f"{path}: outputs.candidates_parquet with {s.space.size} candidates "
                          f"exceeds outputs.candidates_parquet_max = {o['candidates_parquet_max']}")
    vs = s.verify
    ck = Checkpointing(path=ckpt.path_for(out_dir), interval_s=o["checkpoint_interval_s"],
                       resume=resume)
    res = run_sweep(s, quiet=quiet, keep_candidates=want_parquet,
                    collect_feasible=vs.max_candidates if vs is not None else 0, checkpoint=ck)
    t_post = time.perf_counter()
    vr = verify_summary = None
    if vs is not None:
        cf_front, cf_front_f = res.front_index, res.front_f
        vr = verify_stage.verify(s, vs, res.feasible_index, cf_front, quiet=quiet)
        res.front_index, res.front_f = verify_stage.verified_front(s, vr)
        verify_summary = verify_stage.summary(s, vr, cf_front, res.front_index)
        res.timings.update(vr.timings)
    post = Progress(f"{s.config['study']['name']}: post-processing (refine, k_s intervals, "
                    "chosen designs)", quiet=quiet)
    refined = None
    if s.config["refine"]["enabled"]:  # gradient refinement merged into pareto.csv
        refined = refine_study.for_study(s, res.front_index, res.front_f, vr)
    t_post = time.perf_counter()  # post_s excludes the time-domain stage (timed above)
    intervals = ks_intervals(s)
    header, _ = design_rows(s, res.front_index[:0], vr)
    # The chosen designs come from the front pareto.csv holds: the grid front, or with
    # [refine] the merged front (grid rows first, then refined rows).
    if refined is None:
        front_f = res.front_f
        chosen = chosen_designs(s, front_f, res.front_index)
    else:
        front_f = refined.front_f
        chosen = chosen_designs(s, front_f, refined.grid_index, refined.combo, refined.values)
    chosen_index = chosen.index
    freq = np.geomspace(0.1, 1000.0, 400)
    curves = design_curves_at(s, chosen.combo, chosen.values, freq) if chosen.row.size \
        else None
    ideal = front_f.min(axis=0) if front_f.size else None
    nadir = front_f.max(axis=0) if front_f.size else None
    # One exact dispatch for the grid front and the merged (refined) front alike.
    hv = quality.normalized_hypervolume(front_f, ideal, nadir) if front_f.shape[0] else 0.0
    hv_err, hv_method = 0.0, "exact"
    # The refinement block's two hypervolumes keep the sweep front's normalization.
    grid_ideal = res.front_f.min(axis=0) if res.front_f.size else None
    grid_nadir = res.front_f.max(axis=0) if res.front_f.size else None
    nothing = _nothing_feasible(s, res, verify_summary, int(front_f.shape[0]))
    post.close()
    t_plots = time.perf_counter()
    rss_post = _rss()
    with atomic_directory(out_dir, s.config["study"]["name"], "design-sweep") as tmp:
        if refined is None:
            write_rows_csv(tmp / "pareto.csv", s, res.front_index, vr=vr)
        else:
            refine_study.write_pareto(tmp / "pareto.csv", s, refined, vr)
        if vr is not None:
            # The closed-form front's designs the time domain rejected, with the reasons.
            # With [refine], also the refined designs the time domain rejected (column source).
            rej = vr.index[~vr.passed]
            rej = rej[np.isin(rej, cf_front)]
            if refined is None:
                write_rows_csv(tmp / "time_domain_rejected.csv", s, rej, vr=vr)
            else:
                refine_study.write_rejected(tmp / "time_domain_rejected.csv", s, refined, rej, vr)
        if intervals is not None:
            (tmp / "ks_intervals.csv").write_text(_intervals_csv(intervals, s.rotary),
                                                  encoding="utf-8")
        if want_parquet:
            _write_parquet(tmp / "candidates.parquet", s, res)
        task_block = task_results = None
        if s.space.task is not None:  # the [task] outputs (sea_opt.task_study)
            task_results, task_block = task_study.write(tmp, s, chosen)
        plots = []
        report_traj = (None, [])
        if o["plots"]:
            drawing = Progress(f"{s.config['study']['name']}: plots", quiet=quiet)

            if refined is None:
                plots = plots_study.draw_all(tmp, s, res, intervals, chosen, curves)
            else:
                plots = plots_study.draw_all(tmp, s, res, intervals, chosen, curves,
                                             front_f=refined.grid_f, refined_f=refined.f)
            if task_results is not None:
                plots += plots_task.draw_all(tmp, task_results)
            if vr is not None:
                # The chosen designs, and the closed-form knee when the time domain rejected it.
                shown = _shown_designs(s, vr, chosen, refined)
                cf_picks = choose(cf_front_f, s.objectives)
                if cf_picks:
                    knee = int(cf_front[cf_picks[0][1]])
                    p = vr.lookup(np.array([knee]))[0]
                    if p >= 0 and not vr.passed[p] and knee not in chosen_index:
                        kc, kv = grid_design_values(s.space, np.array([knee]))
                        shown.append(_Shown("closed-form knee", knee, int(kc[0]), kv[0], knee,
                                            _grid_check(vr, knee)))
                shown_index = np.array([d.index for d in shown], dtype=np.int64)
                # One batch of trajectories: the drawn designs, then the front's grid designs
                # (report.html shows them on click).
                extra = res.front_index[:report_points.ROLLOUT_CAP]
                ec, ev = grid_design_values(s.space, extra)
                traj_all = verify_stage.design_trajectories(
                    s, vs, np.concatenate([[d.combo for d in shown], ec]).astype(np.int64),
                    np.concatenate([np.array([d.values for d in shown]).reshape(-1, 3), ev]),
                    np.concatenate([[d.key for d in shown], extra]).astype(np.uint32))
                traj = report_points.take(traj_all, slice(0, len(shown)))
                report_traj = (report_points.take(traj_all, slice(len(shown), None)),
                               [str(int(i)) for i in extra])
                # With [refine], a chosen design may be off the grid: its verdict is the
                # refined rollout's (same scenarios, its own noise key).
                checks = note = None
                if refined is not None:
                    checks = [d.check for d in shown]
                    rs = refined.summary
                    note = (f"refined on the merged front: {rs['refined_on_closed_form_front']}\n"
                            f"rolled out, {rs['refined_rejected_by_time_domain'] or 0} rejected")
                names = [plots_study.design_name(s, d.label, d.combo, d.values[0])
                         for d in shown]
                plots += plots_study.draw_verify(tmp, s, vr, cf_front, names, shown_index, traj,
                                                 checks=checks, note=note)
            report_points.write(tmp, s, res, *report_traj, vs=vs if vr is not None else None)
            plots.append(report.REPORT_FILE)  # built from the folder once summary.json is in
            drawing.close()
        t_end = time.perf_counter()
        summary = {
            "study": s.config["study"]["name"],
            "config": _json_safe(s.config), "config_hash": config_hash(_json_safe(s.config)),
            "design_space_sha256": design_space_hash(
                s.space, s.config["parts"]["peak_current_A"]),
            "versions": _versions(),
            "devices": res.devices, "resumed_from_candidate": res.resumed_from,
            "candidates": res.n, "valid": res.n_valid, "feasible": res.n_feasible,
            "violations": res.violations, "sole_violations": res.sole_violations,
            "front_size": int(front_f.shape[0]),
            **({} if nothing is None else {"nothing_feasible": nothing}),
            "objectives": {n: {"sense": OBJECTIVES[n][0], "unit": OBJECTIVES[n][1]}
                           for n in s.objectives},
            "normalization": None if ideal is None else {
                "ideal": [float(x) for x in ideal], "nadir": [float(x) for x in nadir],
                "note": "minimization form (maximized objectives negated); ideal and nadir "
                        "are the front's extremes; reference point 1.1"
                        + ("" if refined is None else
                           "; the front is the merged front of pareto.csv (grid and refined "
                           "rows)")},
            "hypervolume": hv, "hypervolume_std_error": hv_err,
            "hypervolume_method": hv_method,
            "chosen": _flag_doubtful(s, _chosen_entries(s, chosen, header, vr, refined)),
            "doubtful_parts": s.doubtful or {},
            "ks_intervals": _interval_summary(intervals),
            "plots": plots,
            "refinement": refined.summary_for(grid_ideal, grid_nadir)
            if refined is not None else "not run: set [refine] enabled = true",
            "time_domain": verify_summary if verify_summary is not None else
            "not run: add a [verify] section to roll out the closed-form-feasible designs",
            "sampled_loop_stability": (
                "applied: spectral radius of the linear sampled loop < 1 at "
                f"{s.controller.sample_rate_hz:g} Hz (sea_opt.rollout)" if s.controller is not None
                else "not applied: set [controller] sample_rate_hz to apply it"),
            "timings": {**res.timings, "post_s": t_plots - t_post, "plots_s": t_end - t_plots,
                        "total_s": t_end - t_start, "peak_rss_mib_after_post": rss_post,
                        "peak_rss_mib_after_plots": _rss()},
        }
        if task_block is not None:
            summary["task"] = task_block
        (tmp / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2) + "\n",
                                          encoding="utf-8")
        if o["plots"]:
            report.build(tmp)
    ck.path.unlink(missing_ok=True)
    lines = [
        f"{s.config['study']['name']}: {res.n} candidates, {res.n_valid} valid, "
        f"{res.n_feasible} feasible; Pareto front {front_f.shape[0]} designs "
        + ("" if refined is None else
           f"(merged: {refined.grid_index.size} grid + {refined.combo.size} refined) ")
        + f"(hypervolume {hv:.4g})",
        "removed by (any violation): " + ", ".join(
            f"{k} {v}" for k, v in res.violations.items() if v),
        f"results and plots in {out_dir}/",
    ]
    if nothing is not None:
        lines[2:2] = infeasibility.lines(nothing)
    if s.doubtful:
        lines.insert(-1, f"doubtful datasheet values in {len(s.doubtful)} swept part(s) "
                         "(summary.json doubtful_parts; chosen designs flag theirs)")
    if res.resumed_from:
        lines.insert(1, f"resumed from {ck.path} at candidate {res.resumed_from}")
    if verify_summary is not None:
        v = verify_summary
        lines.insert(2, f"time domain: {v['verified']} designs rolled out ({v['mode']}), "
                        f"{v['rejected']} rejected: " + (", ".join(
                            f"{k} {n}" for k, n in v["rejected_by_reason"].items()) or "none")
                     + f"; front {v['closed_form_front_size']} -> "
                       f"{v['front_size_after_time_domain']}")
    if refined is not None:
        lines.insert(2, refined.line())
    if intervals is not None:
        open_rows = [r for r in intervals.rows if not r["empty"]]
        lines.insert(2, f"k_s intervals: {len(open_rows)} of {len(intervals.rows)} "
                        "(motor, transmission, omega_c, zeta_c) open (ks_intervals.csv)")
    return StudySummary(out_dir=out_dir, lines=lines)


def _nothing_feasible(s: Setup, res: SweepResult, verify_summary: dict | None,
                      front_size: int) -> dict | None:
    """The summary's explanation when the front is empty (None otherwise)."""
    if front_size:
        return None
    if res.n_feasible and verify_summary is not None:
        return infeasibility.time_domain(verify_summary)
    if res.n_feasible:
        return None
    labels = [f"{c.motor} + {c.transmission}" for c in s.space.combos]
    pc = res.pair_counts
    return infeasibility.explain(s.constraint_names, labels, pc.valid, pc.violations,
                                 res.n - res.n_valid)


@dataclass(frozen=True)
class _Shown:
    """A design drawn in verify_responses.png: label, flat index (−1 off the grid), pair,
    values (k_s, g1, g2; SI), noise key, and (identification, failing rollout margins)."""

    label: str
    index: int
    combo: int
    values: np.ndarray
    key: int
    check: tuple[str, list[str]]


def _flag_doubtful(s: Setup, entries: list[dict]) -> list[dict]:
    """A chosen design whose motor or transmission carries a catalog doubt gets `doubtful`
    (part name → note); designs built from undoubted parts have no such key."""
    notes = s.doubtful or {}
    for e in entries:
        parts = (e["row"]["motor"], e["row"]["transmission"])
        doubts = {p: notes[p] for p in parts if p in notes}
        if doubts:
            e["doubtful"] = doubts
    return entries


def _chosen_entries(s: Setup, chosen: ChosenDesigns, header: list[str], vr,
                    refined) -> list[dict]:
    """summary.json → chosen: label, flat index (None off the grid), the row in pareto.csv's
    columns; with [refine] also `source` (grid or refined, as pareto.csv's last column)."""
    grid_rows = iter(design_rows(s, chosen.index[chosen.on_grid], vr)[1])
    if refined is None:
        return [{"label": lab, "index": int(i), "row": dict(zip(header, next(grid_rows),
                                                                strict=True))}
                for lab, i in zip(chosen.labels, chosen.index, strict=True)]
    sel = chosen.refined_row[~chosen.on_grid]
    sub = dataclasses.replace(refined, combo=refined.combo[sel], values=refined.values[sel],
                              f=refined.f[sel], verified=None if refined.verified is None
                              else refine_study.verify_rows(refined.verified, sel))
    refined_rows = iter(refine_study.refined_rows(s, sub, vr))
    out = []
    for lab, i in zip(chosen.labels, chosen.index, strict=True):
        source = "grid" if i >= 0 else "refined"
        row = next(grid_rows) if i >= 0 else next(refined_rows)
        out.append({"label": lab, "index": int(i) if i >= 0 else None, "source": source,
                    "row": dict(zip([*header, "source"], [*row, source], strict=True))})
    return out


def _failing(names, margins) -> list[str]:
    return [n.removeprefix("rollout_") for n, g in zip(names, margins, strict=True)
            if not g <= 0]


def _grid_check(vr, index: int) -> tuple[str, list[str]]:
    p = int(vr.lookup(np.array([index], dtype=np.int64))[0])
    if p < 0:
        return f"index {index}", ["not verified"]
    return f"index {index}", _failing(vr.constraint_names, vr.margins[p])


def _shown_designs(s: Setup, vr, chosen: ChosenDesigns, refined) -> list[_Shown]:
    """The chosen designs as drawn by the time-domain figures: a grid design with its flat
    index as noise key and vr's verdict; an off-grid one with the key and verdict of its
    refined rollout (sea_opt.refine.StudyRefinement.verified), so the drawn trajectory is the
    one judged."""
    out = []
    for q, lab in enumerate(chosen.labels):
        i = int(chosen.index[q])
        if i >= 0:
            key, check = i, _grid_check(vr, i)
        else:
            r = int(chosen.refined_row[q])
            rv = refined.verified if refined is not None else None
            if rv is None:  # not rolled out (cannot happen while [verify] is on): said so
                key, check = 0, (f"refined, row {chosen.row[q] + 1} of pareto.csv",
                                 ["not verified"])
            else:
                key = int(rv.noise_keys[r])
                check = (f"refined, row {int(chosen.row[q]) + 1} of pareto.csv",
                         _failing(rv.constraint_names, rv.margins[r]))
        out.append(_Shown(lab, i, int(chosen.combo[q]), chosen.values[q], key, check))
    return out


def _rss() -> float:
    """Peak resident memory of this process so far [MiB] (ru_maxrss is in KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _interval_summary(t: IntervalTable | None):
    if t is None:
        return "not applicable: gains on a K_p/K_d grid do not scale with k_s (no closed form)"
    open_rows = [r for r in t.rows if not r["empty"]]
    return {"rows": len(t.rows), "open": len(open_rows), "empty": len(t.rows) - len(open_rows)}


def _intervals_csv(t: IntervalTable, rotary: bool) -> str:
    unit = "N_m_per_rad" if rotary else "N_per_m"
    keys = ["motor", "transmission", "lead_mm", "omega_c_hz", "zeta_c", "k_min", "k_max",
            "empty", "binding_lower", "binding_upper", "reason",
            *[f"k_{n}" for n in constraints.INTERVAL_BOUNDS]]
    header = [k if not k.startswith("k_") else f"{k}_{unit}" for k in keys]
    rows = []
    for r in t.rows:
        row = []
        for k in keys:
            v = r[k]
            if isinstance(v, bool):
                row.append("true" if v else "false")
            elif isinstance(v, float):
                row.append(format_float(v) if math.isfinite(v) else ("inf" if v > 0 else ""))
            elif v is None:
                row.append("")
            else:
                row.append(str(v))
        rows.append(row)
    return _csv_text(header, rows)


def _write_parquet(path: Path, s: Setup, res: SweepResult) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    c = res.candidates
    cols = {"index": c["index"], "status": c["status"]}
    for j, n in enumerate(METRIC_NAMES):
        cols[n] = c["metrics"][:, j]
    for j, n in enumerate(s.constraint_names):
        cols[f"g_{n}"] = c["margins"][:, j]
    pq.write_table(pa.table(cols), path)
