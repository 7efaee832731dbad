"""Component catalogs shipped with sea-opt: motors, rotary gearboxes, ballscrew leads.

Every row is a datasheet fact with its source (manufacturer, part number, document, URL). The
CSV columns carry the datasheet's own units in their names (`rotor_inertia_g_cm2`,
`peak_torque_mN_m`, `no_load_speed_rpm`, `mass_g`); the loader converts to SI once:

    1 g cm² = 1e-7 kg m²,  1 mN m = 1e-3 N m,  1 rpm = 2π/60 rad/s,  1 g = 1e-3 kg.

A figure a datasheet does not print is left blank. Blank is allowed only where the model does
not need the number (winding resistance, thermal resistance, gearbox efficiency); a
gearbox efficiency left blank must then be given by the study (`efficiency_assumed`).

`peak_torque_mN_m` is the torque behind the paper's force limit F_sat (eq 12): for maxon
motors it is the stall torque at nominal voltage (the end point of the linear speed-torque
line the paper's saturation model describes); for Kollmorgen frameless motors it is the
printed peak stall torque. `no_load_speed_rpm` is V_sat's source; where a datasheet prints
only the speed at rated power, that speed is used and `speed_basis` says so (it under-states
V_sat, so speed constraints err on the safe side).

A user adds parts with a CSV of the same columns, named in the study (`parts.motors_csv`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..errors import UserError
from ..hardware import Motor
from ..io import read_csv_table

G_CM2 = 1e-7
"""kg m² per g cm²."""
MILLI = 1e-3
RPM = 2.0 * math.pi / 60.0
"""rad/s per rpm."""

MOTOR_COLUMNS = ("name", "manufacturer", "part_number", "construction", "nominal_voltage_V",
                 "rotor_inertia_g_cm2", "torque_constant_mN_m_per_A", "continuous_torque_mN_m",
                 "peak_torque_mN_m", "peak_torque_basis", "no_load_speed_rpm", "speed_basis",
                 "mass_g", "terminal_resistance_ohm", "thermal_resistance_K_per_W", "source",
                 "source_url", "winding_thermal_time_constant_s", "max_winding_temperature_C",
                 "doubtful")
"""The shipped file's columns, in order; MOTOR_OPTIONAL_COLUMNS may be absent from a user's."""
_MOTOR_REQUIRED = ("nominal_voltage_V", "rotor_inertia_g_cm2", "torque_constant_mN_m_per_A",
                   "continuous_torque_mN_m", "peak_torque_mN_m", "no_load_speed_rpm", "mass_g")
_MOTOR_OPTIONAL = ("terminal_resistance_ohm",
                   "thermal_resistance_K_per_W", "winding_thermal_time_constant_s",
                   "max_winding_temperature_C")
MOTOR_OPTIONAL_COLUMNS = ("winding_thermal_time_constant_s", "max_winding_temperature_C",
                          "doubtful")
"""Columns a motors CSV may omit (read as blank): older user files stay valid."""

GEARBOX_COLUMNS = ("name", "manufacturer", "part_number", "ratio", "input_inertia_g_cm2",
                   "mass_g", "efficiency", "source", "source_url")
GEARBOX_RATING_COLUMNS = ("rated_torque_N_m", "repeated_peak_torque_N_m",
                          "average_torque_limit_N_m", "momentary_peak_torque_N_m",
                          "max_input_speed_rpm", "average_input_speed_limit_rpm",
                          "stiffness_T1_N_m", "stiffness_T2_N_m", "stiffness_K1_N_m_per_rad",
                          "stiffness_K2_N_m_per_rad", "stiffness_K3_N_m_per_rad",
                          "backlash_arcmin")
"""Optional gearbox columns (blank: not printed, not checked); output-side torques [N m],
input speeds [rpm], piecewise torsional stiffness K1/K2/K3 [N m/rad] with knees T1/T2 [N m],
backlash [arcmin]."""
GEARBOX_OPTIONAL_COLUMNS = GEARBOX_RATING_COLUMNS + ("doubtful",)
BALLSCREW_COLUMNS = ("name", "manufacturer", "part_number", "lead_mm", "nominal_diameter_mm",
                     "thread_minor_diameter_mm", "ball_circle_diameter_mm",
                     "dynamic_load_rating_N", "static_load_rating_N", "rigidity_N_per_um",
                     "nut_mass_g", "DN_limit_mm_rpm", "max_speed_rpm", "efficiency_forward",
                     "efficiency_backdrive", "doubtful", "source", "source_url")
_BALLSCREW_REQUIRED = ("lead_mm", "nominal_diameter_mm", "dynamic_load_rating_N",
                       "static_load_rating_N")
_BALLSCREW_OPTIONAL = ("thread_minor_diameter_mm", "ball_circle_diameter_mm",
                       "rigidity_N_per_um", "nut_mass_g", "DN_limit_mm_rpm", "max_speed_rpm",
                       "efficiency_forward", "efficiency_backdrive")
LEAD_COLUMNS = ("lead_mm", "source", "source_url")


@dataclass(frozen=True)
class CatalogMotor:
    """A catalog motor: the `Motor` record (SI) plus what the datasheet says about it.

    nominal_voltage_V [V]; terminal_resistance_ohm [Ω], thermal_resistance_K_per_W [K/W]
    (winding to ambient) and winding_thermal_time_constant_s [s] are None where the datasheet
    does not print them. `doubtful` says which of the row's values the source makes doubtful
    ("" when none); `sea-opt catalog` and study results repeat it.
    """

    motor: Motor
    manufacturer: str
    part_number: str
    construction: str
    nominal_voltage_V: float
    terminal_resistance_ohm: float | None
    thermal_resistance_K_per_W: float | None
    peak_torque_basis: str
    speed_basis: str
    source: str
    source_url: str
    origin: str
    """The file the row came from."""
    winding_thermal_time_constant_s: float | None = None
    max_winding_temperature_C: float | None = None
    """Printed maximum winding temperature [°C] (None where not printed)."""
    doubtful: str = ""

    @property
    def name(self) -> str:
        return self.motor.name

    @property
    def torque_constant_N_m_per_A(self) -> float:
        """K_t [N m/A] (SI; the CSV holds mN m/A)."""
        return self.motor.torque_constant_N_m_per_A

    @property
    def rotor_inertia_kg_m2(self) -> float:
        """Rotor inertia [kg m²] (SI; the CSV holds g cm²)."""
        return self.motor.rotor_inertia_kg_m2


@dataclass(frozen=True)
class CatalogGearbox:
    """A rotary reduction from a datasheet: ratio [-], input inertia [kg m²], mass [kg];
    efficiency [-] or None when the datasheet gives it only as curves."""

    name: str
    manufacturer: str
    part_number: str
    ratio: float
    input_inertia_kg_m2: float
    mass_kg: float
    efficiency: float | None
    source: str
    source_url: str
    origin: str
    ratings: dict[str, float | None] = dataclasses.field(default_factory=dict)
    """GEARBOX_RATING_COLUMNS → value in the column's unit, None where blank."""
    doubtful: str = ""


@dataclass(frozen=True)
class CatalogBallscrew:
    """A ballscrew row: lead and diameters [mm], load ratings C_a (dynamic) and C_0a (static)
    [N], nut rigidity [N/µm], nut mass [g], DN limit [mm rpm], printed max speed [rpm],
    forward and back-drive efficiency [-]; None where the catalogue prints nothing."""

    name: str
    manufacturer: str
    part_number: str
    lead_mm: float
    nominal_diameter_mm: float
    thread_minor_diameter_mm: float | None
    ball_circle_diameter_mm: float | None
    dynamic_load_rating_N: float
    static_load_rating_N: float
    rigidity_N_per_um: float | None
    nut_mass_g: float | None
    DN_limit_mm_rpm: float | None
    max_speed_rpm: float | None
    efficiency_forward: float | None
    efficiency_backdrive: float | None
    doubtful: str
    source: str
    source_url: str
    origin: str


def _default(name: str) -> Path:
    return Path(str(resources.files(__package__).joinpath(name)))


def _number(path: Path, row: int, column: str, text: str, *, optional: bool,
            positive: bool = True) -> float | None:
    cell = text.strip()
    if not cell:
        if optional:
            return None
        raise UserError(f"{path}: row {row}, column {column!r}: a value is required "
                        "(leave rows out rather than guess a figure)")
    try:
        value = float(cell)
    except ValueError:
        raise UserError(f"{path}: row {row}, column {column!r}: expected a number, "
                        f"got {cell!r}") from None
    if not math.isfinite(value) or (positive and value <= 0):
        raise UserError(f"{path}: row {row}, column {column!r}: expected a positive finite "
                        f"number, got {cell!r}")
    return value


def _table(path: Path, columns: tuple[str, ...],
           optional: tuple[str, ...] = ()) -> list[dict[str, str]]:
    """Rows of `path` as dicts; `optional` columns may be absent from the header (read "")."""
    header, rows = read_csv_table(path)
    missing = [c for c in columns if c not in header and c not in optional]
    if missing:
        raise UserError(f"{path}: missing column(s) {', '.join(repr(c) for c in missing)}")
    extra = [c for c in header if c not in columns and c not in optional]
    if extra:
        raise UserError(f"{path}: unknown column(s) {', '.join(repr(c) for c in extra)}; "
                        f"expected {', '.join(dict.fromkeys(columns + optional))}")
    blank = {c: "" for c in optional if c not in header}
    return [{**blank, **dict(zip(header, r, strict=True))} for r in rows]


def load_motors(path: str | os.PathLike | None = None) -> dict[str, CatalogMotor]:
    """Motors from `path` (default: the shipped catalog), keyed by name, in file order.

    Errors (UserError) name the file, the row (the header is row 1) and the column.
    """
    p = Path(path) if path is not None else _default("motors.csv")
    out: dict[str, CatalogMotor] = {}
    for i, row in enumerate(_table(p, MOTOR_COLUMNS, MOTOR_OPTIONAL_COLUMNS), start=2):
        name = row["name"].strip()
        if not name:
            raise UserError(f"{p}: row {i}, column 'name': a name is required")
        if name in out:
            raise UserError(f"{p}: row {i}, column 'name': {name!r} appears twice")
        v = {c: _number(p, i, c, row[c], optional=False) for c in _MOTOR_REQUIRED}
        o = {c: _number(p, i, c, row[c], optional=True) for c in _MOTOR_OPTIONAL}
        if v["continuous_torque_mN_m"] > v["peak_torque_mN_m"]:
            raise UserError(f"{p}: row {i}: continuous_torque_mN_m exceeds peak_torque_mN_m")
        motor = Motor(
            name=name,
            rotor_inertia_kg_m2=v["rotor_inertia_g_cm2"] * G_CM2,
            torque_constant_N_m_per_A=v["torque_constant_mN_m_per_A"] * MILLI,
            peak_torque_N_m=v["peak_torque_mN_m"] * MILLI,
            continuous_torque_N_m=v["continuous_torque_mN_m"] * MILLI,
            no_load_speed_rad_s=v["no_load_speed_rpm"] * RPM,
            mass_kg=v["mass_g"] * MILLI,
        )
        out[name] = CatalogMotor(
            motor=motor, manufacturer=row["manufacturer"].strip(),
            part_number=row["part_number"].strip(), construction=row["construction"].strip(),
            nominal_voltage_V=v["nominal_voltage_V"],
            terminal_resistance_ohm=o["terminal_resistance_ohm"],
            thermal_resistance_K_per_W=o["thermal_resistance_K_per_W"],
            winding_thermal_time_constant_s=o["winding_thermal_time_constant_s"],
            max_winding_temperature_C=o["max_winding_temperature_C"],
            doubtful=row["doubtful"].strip(),
            peak_torque_basis=row["peak_torque_basis"].strip(),
            speed_basis=row["speed_basis"].strip(), source=row["source"].strip(),
            source_url=row["source_url"].strip(), origin=str(p))
        if not out[name].source:
            raise UserError(f"{p}: row {i}, column 'source': every part needs its source")
    return out


def load_gearboxes(path: str | os.PathLike | None = None) -> dict[str, CatalogGearbox]:
    """Rotary gearboxes from `path` (default: the shipped catalog), keyed by name."""
    p = Path(path) if path is not None else _default("gearboxes.csv")
    out: dict[str, CatalogGearbox] = {}
    for i, row in enumerate(_table(p, GEARBOX_COLUMNS, GEARBOX_OPTIONAL_COLUMNS), start=2):
        name = row["name"].strip()
        if not name or name in out:
            raise UserError(f"{p}: row {i}, column 'name': missing or repeated name {name!r}")
        eff = _number(p, i, "efficiency", row["efficiency"], optional=True)
        if eff is not None and eff > 1:
            raise UserError(f"{p}: row {i}, column 'efficiency': must lie in (0, 1], got {eff}")
        out[name] = CatalogGearbox(
            name=name, manufacturer=row["manufacturer"].strip(),
            part_number=row["part_number"].strip(),
            ratio=_number(p, i, "ratio", row["ratio"], optional=False),
            input_inertia_kg_m2=_number(p, i, "input_inertia_g_cm2", row["input_inertia_g_cm2"],
                                        optional=False) * G_CM2,
            mass_kg=_number(p, i, "mass_g", row["mass_g"], optional=False) * MILLI,
            efficiency=eff, source=row["source"].strip(), source_url=row["source_url"].strip(),
            origin=str(p), doubtful=row["doubtful"].strip(),
            ratings={c: _number(p, i, c, row[c], optional=True)
                     for c in GEARBOX_RATING_COLUMNS})
        _check_stiffness_knees(p, i, out[name].ratings)
    return out


def _check_stiffness_knees(p: Path, i: int, r: dict[str, float | None]) -> None:
    keys = ("stiffness_T1_N_m", "stiffness_T2_N_m", "stiffness_K1_N_m_per_rad",
            "stiffness_K2_N_m_per_rad", "stiffness_K3_N_m_per_rad")
    given = [r[k] is not None for k in keys]
    if any(given) and not all(given):
        raise UserError(f"{p}: row {i}: the torsional stiffness needs all of "
                        f"{', '.join(keys)} or none")
    if all(given) and r["stiffness_T1_N_m"] >= r["stiffness_T2_N_m"]:
        raise UserError(f"{p}: row {i}: stiffness_T1_N_m must be below stiffness_T2_N_m")


def load_ballscrews(path: str | os.PathLike | None = None) -> dict[str, CatalogBallscrew]:
    """Ballscrews from `path` (default: the shipped catalog), keyed by name, in file order."""
    p = Path(path) if path is not None else _default("ballscrews.csv")
    out: dict[str, CatalogBallscrew] = {}
    for i, row in enumerate(_table(p, BALLSCREW_COLUMNS), start=2):
        name = row["name"].strip()
        if not name or name in out:
            raise UserError(f"{p}: row {i}, column 'name': missing or repeated name {name!r}")
        v = {c: _number(p, i, c, row[c], optional=False) for c in _BALLSCREW_REQUIRED}
        o = {c: _number(p, i, c, row[c], optional=True) for c in _BALLSCREW_OPTIONAL}
        for c in ("efficiency_forward", "efficiency_backdrive"):
            if o[c] is not None and o[c] > 1:
                raise UserError(f"{p}: row {i}, column {c!r}: must lie in (0, 1], got {o[c]}")
        if not row["source"].strip():
            raise UserError(f"{p}: row {i}, column 'source': every part needs its source")
        out[name] = CatalogBallscrew(
            name=name, manufacturer=row["manufacturer"].strip(),
            part_number=row["part_number"].strip(), **v, **o, doubtful=row["doubtful"].strip(),
            source=row["source"].strip(), source_url=row["source_url"].strip(), origin=str(p))
    return out


def load_leads_mm(path: str | os.PathLike | None = None) -> list[float]:
    """Ballscrew leads [mm/rev] offered as standard, from `path` (default: shipped list)."""
    p = Path(path) if path is not None else _default("ballscrew_leads.csv")
    return [_number(p, i, "lead_mm", row["lead_mm"], optional=False)
            for i, row in enumerate(_table(p, LEAD_COLUMNS), start=2)]
