"""`sea-opt simulate`'s drive train and load: the design file's [load], [transmission] and
[spring] tables and their flags, turned into the rollout's Drivetrain and Load."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from .. import coupled
from .. import rollout as ro
from ..errors import ConfigError, UserError
from ..hardware import Plant
from ..model import Gains
from ..spring_table import read_spring_table_csv

EXTRA_TABLES = {
    "load": {"linear": {"mass_kg": "m_l", "stiffness_N_per_m": "k_e",
                        "damping_N_s_per_m": "b_e"},
             "rotary": {"mass_kg_m2": "m_l", "stiffness_N_m_per_rad": "k_e",
                        "damping_N_m_s_per_rad": "b_e"}},
    "transmission": {"linear": {"backlash_mm": "backlash_mm", "backlash_arcmin":
                                "backlash_arcmin", "lead_mm": "lead_mm"},
                     "rotary": {"backlash_arcmin": "backlash_arcmin"}},
    "spring": {"linear": {"table": "spring_table"}, "rotary": {"table": "spring_table"}},
}
"""Design-file tables `sea-opt simulate` reads besides sea_opt.design's (units in the keys)."""


def extra_tables(extra: dict, p: Path, rotary: bool) -> tuple[dict, dict[str, str]]:
    """Values and origins of a design file's [load], [transmission], [spring]; unknown keys
    and bad values are errors naming the file and key."""
    units = "rotary" if rotary else "linear"
    values, where = {}, {}
    for table, body in extra.items():
        keys = EXTRA_TABLES[table][units]
        if not isinstance(body, dict):
            raise ConfigError(f"{p}: {table} must be a table [{table}]")
        for key, value in body.items():
            if key not in keys:
                raise ConfigError(f"{p}: unknown key {table}.{key} for a {units} design; "
                                  f"[{table}] takes {', '.join(keys)}")
            name = keys[key]
            if name == "spring_table":
                if not isinstance(value, str) or not value:
                    raise ConfigError(f"{p}: spring.table must be a CSV file name, "
                                      f"got {value!r}")
                value = str(p.parent / value)
            elif isinstance(value, bool) or not isinstance(value, int | float) or \
                    not math.isfinite(value) or value < 0 or (name == "m_l" and value <= 0):
                kind = "positive" if name == "m_l" else "non-negative"
                raise ConfigError(f"{p}: {table}.{key} must be a {kind} finite number, "
                                  f"got {value!r}")
            values[name] = value
            where[name] = f"{p}: {table}.{key}"
    return values, where


def drivetrain_and_load(args: argparse.Namespace, values: dict, scenario):
    """The rollout's Drivetrain (backlash at the spring, a spring table) and Load from the
    flags and the design file's [transmission], [spring], [load]."""
    rotary = values["rotary"]
    if "backlash_mm" in values and "backlash_arcmin" in values:
        raise UserError(f"{values_where(values, 'backlash_mm')} and "
                        f"{values_where(values, 'backlash_arcmin')}: give one backlash")
    backlash = 0.0
    if "backlash_mm" in values:
        backlash = values["backlash_mm"] * 1e-3
    elif "backlash_arcmin" in values:
        if rotary:
            backlash = ro.backlash_at_output(values["backlash_arcmin"])
        elif "lead_mm" in values:
            backlash = ro.backlash_at_output(values["backlash_arcmin"], values["lead_mm"] * 1e-3)
        else:
            raise UserError("--backlash-arcmin on a linear design needs --lead-mm (the "
                            "ballscrew that turns the gearbox's angle into travel), or give "
                            "--backlash-mm")
    table = None
    if "spring_table" in values:
        table = read_spring_table_csv(values["spring_table"], rotary=rotary)
    drivetrain = ro.Drivetrain(backlash_m=backlash, spring=table)
    load = None
    if scenario.couples_load:
        if "m_l" not in values:
            raise UserError(f"--scenario {args.scenario} needs --load-mass-kg (or [load] "
                            f"{'mass_kg_m2' if rotary else 'mass_kg'} in --design)")
        load = ro.Load(values["m_l"], values.get("k_e", 0.0), values.get("b_e", 0.0))
    return drivetrain, load


def coupled_report(values: dict, load, controller) -> str:
    """The coupled sampled loop's spectral radius for this design and load (sea_opt.coupled:
    the linear loop; > 1 means the released load's force grows)."""
    r = float(coupled.radius(values["m_m"], values["b_m"], values["k_s"], values["K_p"],
                             values["K_d"], float(load.mass_kg), float(load.stiffness_N_per_m),
                             float(load.damping_N_s_per_m), controller.period_s,
                             controller.filter_time_constant_s, controller.delay_samples))
    return f"coupled_radius={r:.6g} ({'stable' if r < 1 else 'UNSTABLE'} with this load)"


def values_where(values: dict, name: str) -> str:
    return values.get("where", {}).get(name, name)


def passivity_report(values: dict, controller) -> str:
    """The output impedance's passivity for this design (sea_opt.coupled): continuous
    (K_d ≥ 0) and the sampled loop's minimum of Re Z_s over frequency."""
    one = lambda v: np.asarray([v], np.float64)  # noqa: E731
    plant = Plant(*(one(values[k]) for k in ("m_m", "b_m", "k_s", "F_sat", "V_sat")))
    gains = Gains(one(values["K_p"]), one(values["K_d"]))
    lo, f = coupled.sampled_passivity_batch(plant, gains, controller)
    cont = bool(np.asarray(coupled.passive_continuous(plant, gains))[0])
    unit = "N_m_s_per_rad" if values["rotary"] else "N_s_per_m"
    return (f"passive_continuous={int(cont)}, sampled_passivity_min_{unit}="
            f"{float(np.asarray(lo)[0]):.6g} at {float(np.asarray(f)[0]):.6g} Hz")
