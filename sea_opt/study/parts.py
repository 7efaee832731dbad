"""The parts of a design-sweep study: catalog motors (on the study's bus and amplifier),
ballscrews or gearboxes, the spring-mass model, and every (motor, transmission) pair lumped
into a sea_opt.space.Combo; or, with `[parts] plant`, a fitted plant as the one pair."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .. import catalog, design, space, spring_mass, task_config, transmission
from ..errors import ConfigError, UserError
from ..hardware import Gearbox, Spring, motor_envelope


def load_motors(c: dict, path: Path) -> tuple[dict, list[str]]:
    """(name → CatalogMotor, the swept names) of a resolved config: the shipped catalog
    and/or `motors_csv`, at `bus_voltage_V` and capped at `peak_current_A` when set."""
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
    return motors, chosen


def rotary_pairs(c: dict, path: Path, motors: dict, chosen: list[str]
                 ) -> tuple[list[space.Combo], list, dict[str, str]]:
    """(pairs, [task] drive fields per pair, doubtful gearbox notes) of a rotary study:
    every swept motor on every swept gearbox, with a torsion spring."""
    sp, r, t = c["spring"], c["requirements"], c["transmission"]
    spring_coeff = _spring_mass_coefficient(sp, r, True)
    combos, task_fields, doubtful = [], [], {}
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
    return combos, task_fields, doubtful


def catalog_backlash_arcmin(c: dict, path: Path) -> dict[str, float | None]:
    """Gearbox name → its catalog backlash [arcmin] (None where not printed), over the shipped
    catalog and transmission.gearboxes_csv (rotary studies; linear ones have ballscrews
    only, whose catalog has no backlash column: empty)."""
    if c["study"]["actuator"] != "rotary":
        return {}
    t = c["transmission"]
    boxes = catalog.load_gearboxes()
    if t["gearboxes_csv"]:
        boxes.update(catalog.load_gearboxes(_paths(path, t["gearboxes_csv"])))
    return {name: gb.ratings.get("backlash_arcmin") for name, gb in boxes.items()}


def linear_pairs(c: dict, path: Path, motors: dict, chosen: list[str]
                 ) -> tuple[list[space.Combo], list, dict[str, str]]:
    """(pairs, [task] drive fields (none: [task] is rotary), doubtful ballscrew notes) of a
    linear study: every swept motor on every screw, with a compression spring."""
    sp, r, t = c["spring"], c["requirements"], c["transmission"]
    spring_coeff = _spring_mass_coefficient(sp, r, False)
    spring = Spring(k_s_N_per_m=1.0, mass_kg=sp["mass_g"] * 1e-3, max_deflection_m=1.0)
    screws = _screws(t, path)
    doubtful = {sc[0].name: sc[4] for sc in screws if sc[4]}
    combos = []
    for mname in chosen:
        for screw, lead, ratings, k_t, _ in screws:
            combos.append(_combo(path, c, motors[mname], screw, spring,
                                 sp["effective_mass_fraction"], lead,
                                 ratings=ratings, k_t=k_t,
                                 spring_mass_coeff=spring_coeff))
    return combos, [], doubtful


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


def fitted_plant(c: dict, path: Path, rotary: bool) -> list:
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

