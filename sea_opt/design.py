"""One concrete design (`Design`) and the design file every command reads and writes.

A design is a lumped plant (m_m, b_m, k_s, F_sat, V_sat), PD gains (K_p, K_d), optional dry
friction and sampled controller, linear or rotary. The design file (docs/design-file.md) is
TOML with the unit in every key:

    [design]     units = "linear" | "rotary"; optional motor, transmission, source (text)
    [plant]      m_m_kg, b_m_N_s_per_m, k_s_N_per_m, F_sat_N, V_sat_m_per_s        (linear)
                 m_m_kg_m2, b_m_N_m_s_per_rad, k_s_N_m_per_rad, F_sat_N_m,
                 V_sat_rad_per_s                                                   (rotary)
                 delay_s [s], command_gain [-] (optional: a fitted plant's)
    [gains]      K_p [-], K_d_s [s]
    [friction]   coulomb_N, stiction_N (rotary: coulomb_N_m, stiction_N_m)
    [controller] sample_rate_hz, delay_samples, derivative_cutoff_hz
    [bounds]     <plant key>_min / <plant key>_max: what the data give for a parameter they do
                 not determine (the key itself is then absent from [plant])

`sea-opt design export` writes one from a pareto.csv row, `sea-opt fit --plant-out` from a
fit; `sea-opt simulate --design` and studies (`[parts] plant`) read it.
Units: SI and rad/s inside; rotary designs read kg as kg m², N as N m, m as rad.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigError, UserError
from .hardware import Plant
from .io import format_float, read_csv_table
from .model import Gains, closed_loop, impedance, open_loop
from .space import Combo

PLANT_FIELDS = ("m_m", "b_m", "k_s", "F_sat", "V_sat")

PLANT_KEYS = {
    "linear": {"m_m": "m_m_kg", "b_m": "b_m_N_s_per_m", "k_s": "k_s_N_per_m",
               "F_sat": "F_sat_N", "V_sat": "V_sat_m_per_s"},
    "rotary": {"m_m": "m_m_kg_m2", "b_m": "b_m_N_m_s_per_rad", "k_s": "k_s_N_m_per_rad",
               "F_sat": "F_sat_N_m", "V_sat": "V_sat_rad_per_s"},
}
"""Plant field → file key (and pareto.csv column) per actuator kind."""

FRICTION_KEYS = {"linear": {"coulomb": "coulomb_N", "stiction": "stiction_N"},
                 "rotary": {"coulomb": "coulomb_N_m", "stiction": "stiction_N_m"}}
CONTROLLER_KEYS = ("sample_rate_hz", "delay_samples", "derivative_cutoff_hz")
PLANT_EXTRA_KEYS = ("delay_s", "command_gain")
TEXT_KEYS = ("units", "motor", "transmission", "source")


@dataclass(frozen=True)
class Design:
    """One concrete design (SI; rotary: kg m², N m s/rad, N m/rad, N m, rad/s).

    plant fields may be None where the data behind a fitted design do not determine them;
    `bounds` then gives what they do (field → (lower or None, upper or None)); K_p, K_d are
    None for a fitted plant (no controller chosen yet)."""

    m_m: float
    b_m: float
    k_s: float
    F_sat: float | None
    V_sat: float | None
    K_p: float | None
    K_d: float | None
    rotary: bool = False
    coulomb: float | None = None
    stiction: float | None = None
    sample_rate_hz: float | None = None
    delay_samples: int | None = None
    derivative_cutoff_hz: float | None = None
    delay_s: float | None = None
    command_gain: float | None = None
    bounds: dict[str, tuple[float | None, float | None]] = field(default_factory=dict)
    motor: str = ""
    transmission: str = ""
    source: str = ""

    @property
    def units(self) -> str:
        return "rotary" if self.rotary else "linear"

    def plant(self, dtype=np.float64) -> Plant:
        """The lumped Plant (scalars of `dtype`, float64 unless asked); a parameter the data
        did not determine is an error naming it and its bound."""
        missing = [f for f in PLANT_FIELDS if getattr(self, f) is None]
        if missing:
            raise ValueError(f"design: {', '.join(missing)} not known "
                             f"(bounds: {self._bounds_text(missing)})")
        return Plant(**{f: dtype(getattr(self, f)) for f in PLANT_FIELDS})

    def gains(self, dtype=np.float64) -> Gains:
        return Gains(K_p=dtype(self.K_p), K_d=dtype(self.K_d))

    def _bounds_text(self, names) -> str:
        out = []
        for n in names:
            lo, hi = self.bounds.get(n, (None, None))
            out.append(f"{n} " + (f">= {lo!r}" if lo is not None else "")
                       + (" and " if lo is not None and hi is not None else "")
                       + (f"<= {hi!r}" if hi is not None else "" if lo is not None
                          else "unbounded"))
        return "; ".join(out)

    def transfer_functions(self) -> dict:
        """python-control TransferFunctions (needs the `control` package):

        open_loop = F_l/F_m with the load fixed (eq 4), k_s/(m_m s² + b_m s + k_s);
        closed_loop = F_l/F_d with the load fixed, PD with unity feed-forward (eq 5);
        impedance = F_l/x_l with zero force command (eq 6), −(m_m s² + b_m s)/(m_m/k_s s² +
        (b_m + k_s K_d)/k_s s + K_p + 1). Sign convention: F_l = k_s (x_m − x_l) is the spring
        force, positive in tension toward the load, and x_l the imposed load displacement; so
        a load pushed into the actuator (x_l > 0) at low frequency meets Z ≈ −(m_m s² + b_m
        s)/(K_p + 1): the minus sign is the spring pulling back. |Z| is the paper's Fig. 6."""
        import control  # optional: only this method needs python-control

        m, b, k = float(self.m_m), float(self.b_m), float(self.k_s)
        kp, kd = float(self.K_p), float(self.K_d)
        den_cl = [m / k, (b + k * kd) / k, kp + 1.0]
        return {"open_loop": control.tf([k], [m, b, k]),
                "closed_loop": control.tf([kd, kp + 1.0], den_cl),
                "impedance": control.tf([-m, -b, 0.0], den_cl)}

    def frequency_response(self, freq_hz: np.ndarray) -> dict[str, np.ndarray]:
        """The closed forms of sea_opt.model at s = j 2π f (complex arrays; f [Hz])."""
        s = 1j * 2.0 * np.pi * np.asarray(freq_hz, dtype=np.float64)
        p, g = self.plant(), self.gains()
        return {"open_loop": np.asarray(open_loop(s, p)),
                "closed_loop": np.asarray(closed_loop(s, p, g)),
                "impedance": np.asarray(impedance(s, p, g))}

    def to_toml(self) -> str:
        """The design file text (deterministic: shortest round-trip floats)."""
        return design_toml(self)


def _num(x: float) -> str:
    return format_float(float(x)) if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def _text(x: str) -> str:
    return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'


def design_toml(d: Design, comment: str = "") -> str:
    """A Design as design-file TOML; `comment` lines go on top."""
    keys = PLANT_KEYS[d.units]
    lines = [f"# {c}" for c in comment.splitlines()] + ["[design]", f"units = {_text(d.units)}"]
    lines += [f"{k} = {_text(getattr(d, k))}" for k in ("motor", "transmission", "source")
              if getattr(d, k)]
    lines += ["", "[plant]"]
    lines += [f"{keys[f]} = {_num(getattr(d, f))}" for f in PLANT_FIELDS
              if getattr(d, f) is not None]
    lines += [f"{k} = {_num(getattr(d, k))}" for k in PLANT_EXTRA_KEYS
              if getattr(d, k) is not None]
    if d.K_p is not None and d.K_d is not None:
        lines += ["", "[gains]", f"K_p = {_num(d.K_p)}", f"K_d_s = {_num(d.K_d)}"]
    fk = FRICTION_KEYS[d.units]
    friction = [f"{fk[k]} = {_num(getattr(d, k))}" for k in ("coulomb", "stiction")
                if getattr(d, k) is not None]
    if friction:
        lines += ["", "[friction]", *friction]
    ctrl = [(k, getattr(d, k)) for k in CONTROLLER_KEYS if getattr(d, k) is not None]
    if ctrl:
        lines += ["", "[controller]"] + [f"{k} = {v}" if isinstance(v, int) else
                                         f"{k} = {_num(v)}" for k, v in ctrl]
    if d.bounds:
        lines += ["", "[bounds]"]
        for f, (lo, hi) in d.bounds.items():
            if lo is not None:
                lines.append(f"{keys[f]}_min = {_num(lo)}")
            if hi is not None:
                lines.append(f"{keys[f]}_max = {_num(hi)}")
    return "\n".join(lines) + "\n"


def _number(p: Path, where: str, value, integer: bool = False, allow_inf: bool = False):
    """A finite number (a whole one with `integer`; +inf too with `allow_inf`) or a
    ConfigError naming the file and key."""
    what = "a whole number" if integer else "a finite number"
    if isinstance(value, bool) or not isinstance(value, int | float) or (
            integer and not isinstance(value, int)):
        raise ConfigError(f"{p}: {where} must be {what}, got {value!r}")
    if not integer and not (math.isfinite(value) or (allow_inf and value == math.inf)):
        raise ConfigError(f"{p}: {where} must be {what}, got {value!r}")
    return value


def _units_of(p: Path, data: dict) -> str:
    units = data.get("design", {}).get("units") if isinstance(data.get("design"), dict) \
        else None
    if units is None:  # no [design] units: the plant keys say which
        plant = data.get("plant", {})
        units = "rotary" if any(k in plant for k in PLANT_KEYS["rotary"].values()) \
            else "linear"
    if units not in PLANT_KEYS:
        raise ConfigError(f"{p}: design.units must be 'linear' or 'rotary', got {units!r}")
    return units


def parse_design(data: dict, p: Path) -> tuple[Design, dict[str, str]]:
    """A Design from parsed design-file tables, and where each value came from (field →
    'file: table.key'). Unknown tables and keys, non-numbers and keys of the other unit
    system are ConfigErrors naming them."""
    units = _units_of(p, data)
    pk, fk = PLANT_KEYS[units], FRICTION_KEYS[units]
    allowed = {"design": TEXT_KEYS, "plant": (*pk.values(), *PLANT_EXTRA_KEYS),
               "gains": ("K_p", "K_d_s"), "friction": tuple(fk.values()),
               "controller": CONTROLLER_KEYS,
               "bounds": tuple(f"{k}_{e}" for k in pk.values() for e in ("min", "max"))}
    for table, body in data.items():
        if table not in allowed:
            raise ConfigError(f"{p}: unknown table [{table}]; expected "
                              + ", ".join(f"[{t}]" for t in allowed))
        if not isinstance(body, dict):
            raise ConfigError(f"{p}: {table} must be a table [{table}]")
        for key in body:
            if key not in allowed[table]:
                raise ConfigError(f"{p}: unknown key {table}.{key} for a {units} design; "
                                  f"[{table}] takes {', '.join(allowed[table])}")
    vals: dict = {}
    where: dict[str, str] = {}

    def take(table, key, name, integer=False):
        body = data.get(table, {})
        if key in body:
            vals[name] = _number(p, f"{table}.{key}", body[key], integer,
                                 allow_inf=key == "derivative_cutoff_hz")
            where[name] = f"{p}: {table}.{key}"

    for f, key in pk.items():
        take("plant", key, f)
    for key in PLANT_EXTRA_KEYS:
        take("plant", key, key)
    take("gains", "K_p", "K_p")
    take("gains", "K_d_s", "K_d")
    take("friction", fk["coulomb"], "coulomb")
    take("friction", fk["stiction"], "stiction")
    for key in CONTROLLER_KEYS:
        take("controller", key, key, integer=key == "delay_samples")
    bounds: dict = {}
    for f, key in pk.items():
        b = data.get("bounds", {})
        lo, hi = b.get(f"{key}_min"), b.get(f"{key}_max")
        if lo is not None or hi is not None:
            bounds[f] = (None if lo is None else float(_number(p, f"bounds.{key}_min", lo)),
                         None if hi is None else float(_number(p, f"bounds.{key}_max", hi)))
    text = {k: str(data.get("design", {}).get(k, "")) for k in ("motor", "transmission",
                                                              "source")}
    d = Design(m_m=vals.get("m_m"), b_m=vals.get("b_m"), k_s=vals.get("k_s"),
               F_sat=vals.get("F_sat"), V_sat=vals.get("V_sat"), K_p=vals.get("K_p"),
               K_d=vals.get("K_d"), rotary=units == "rotary",
               coulomb=vals.get("coulomb"), stiction=vals.get("stiction"),
               sample_rate_hz=vals.get("sample_rate_hz"),
               delay_samples=vals.get("delay_samples"),
               derivative_cutoff_hz=vals.get("derivative_cutoff_hz"),
               delay_s=vals.get("delay_s"), command_gain=vals.get("command_gain"),
               bounds=bounds, **text)
    return d, where


def read_design_file(path: str | Path) -> tuple[Design, dict[str, str]]:
    """`parse_design` of a design file; unreadable or invalid TOML is a UserError/ConfigError
    naming the file."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{p}: no such design file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read design file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    return parse_design(data, p)


EFFECTIVE_STIFFNESS = {"linear": "k_effective_N_per_m", "rotary": "k_effective_N_m_per_rad"}
"""pareto.csv's plant stiffness: the spring in series with the transmission's compliance. Where
a unit-named file has it, it (not the spring's own k_s) is the plant's k_s."""


GAIN_COLUMNS = ("K_p", "K_d_s")
"""pareto.csv's actual gains (whatever the study's gain mode)."""


def design_from_csv_row(path: str | Path, row: int) -> Design:
    """The design on data row `row` (1 = the first row under the header) of a pareto.csv or
    any CSV with the unit-named plant columns (linear or rotary) and K_p, K_d_s. Where the file
    has k_effective (pareto.csv: the spring in series with the transmission's compliance),
    that is the plant's k_s."""
    p = Path(path)
    header, rows = read_csv_table(p)
    units = "rotary" if PLANT_KEYS["rotary"]["k_s"] in header else "linear"
    need = [*PLANT_KEYS[units].values(), *GAIN_COLUMNS]
    missing = [c for c in need if c not in header]
    if missing:
        raise UserError(f"{p}: missing column(s) {', '.join(map(repr, missing))}; a design "
                        f"CSV has {', '.join(need)}")
    if not (isinstance(row, int) and 1 <= row <= len(rows)):
        raise UserError(f"{p}: row {row!r} out of range: the file has {len(rows)} design "
                        f"row(s), numbered from 1")
    cells = dict(zip(header, rows[row - 1], strict=False))
    vals = {}
    for c in need:
        try:
            vals[c] = float(cells.get(c, ""))
        except ValueError:
            raise UserError(f"{p}: row {row}, column {c!r}: expected a number, got "
                            f"{cells.get(c, '')!r}") from None
        if not math.isfinite(vals[c]):
            raise UserError(f"{p}: row {row}, column {c!r}: expected a finite number, got "
                            f"{cells.get(c)!r}")
    pk = PLANT_KEYS[units]
    effective = EFFECTIVE_STIFFNESS[units]
    if effective in header:  # the plant's stiffness: the spring in series with the transmission
        try:
            vals[pk["k_s"]] = float(cells.get(effective, ""))
        except ValueError:
            raise UserError(f"{p}: row {row}, column {effective!r}: expected a number, got "
                            f"{cells.get(effective, '')!r}") from None
        if not (math.isfinite(vals[pk["k_s"]]) and vals[pk["k_s"]] > 0):
            raise UserError(f"{p}: row {row}, column {effective!r}: expected a positive "
                            f"finite number, got {cells.get(effective)!r}")
    return Design(**{f: vals[pk[f]] for f in PLANT_FIELDS}, K_p=vals["K_p"],
                  K_d=vals["K_d_s"], rotary=units == "rotary",
                  motor=cells.get("motor", ""), transmission=cells.get("transmission", ""),
                  source=f"{p.name} row {row}")


PAIR_ONLY_OBJECTIVES = ("actuator_mass", "continuous_force")
"""Objectives a fitted plant cannot give: its mass and continuous force are not in the logs."""


def plant_combo(path: str | Path, actuator: str, key: str = "parts.plant") -> Combo:
    """A design file's plant as the one (motor, transmission) pair of a study: m_m, b_m,
    F_sat, V_sat from the file (its k_s and gains are ignored: the study sweeps them);
    mass and continuous force unknown (NaN: no objective or limit may use them). Errors
    name `key`, the file and what is missing."""
    d, _ = read_design_file(path)
    if d.units != actuator:
        raise ConfigError(f"{key}: {path} is a {d.units} design; the study is {actuator}")
    missing = [f for f in ("m_m", "b_m", "F_sat", "V_sat") if getattr(d, f) is None]
    if missing:
        keys = PLANT_KEYS[d.units]
        raise ConfigError(f"{key}: {path} has no " + ", ".join(
            f"plant.{keys[f]}" + (f" (the data bound it: {d._bounds_text([f])})"
                                  if f in d.bounds else "") for f in missing)
            + "; add the value to the file to sweep around this plant")
    name = Path(path).name
    return Combo(motor=d.motor or f"fitted plant ({name})", transmission=d.transmission
                 or "as fitted", reduction=math.nan, lead_mm=math.nan, m_m=float(d.m_m),
                 b_m=float(d.b_m), F_sat=float(d.F_sat), V_sat=float(d.V_sat),
                 F_cont=math.nan, mass=math.nan)
