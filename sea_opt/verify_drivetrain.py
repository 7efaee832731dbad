"""The drive train of the time-domain stage's rollouts: transmission backlash and a nonlinear
spring table (sea_opt.rollout_records.Drivetrain), per design.

- Backlash (`verify.backlash = "catalog"`, or one figure `verify.backlash_arcmin` rotary /
  `verify.backlash_mm` linear): a deadband of total width b at the spring (rotary: the
  gearbox's catalog arcmin at its output shaft, in rad; linear: the axial play in m). Default
  none: the rollouts are then exactly those of a linear spring.
- A spring table (`verify.spring_table`, or a designed one, sea_opt.study.spring_rollout):
  the spring's force-deflection curve, put in series with the transmission's stiffness k_t
  (δ_total(F) = δ_table(F) + F/k_t), so that the table of a linear k_s reproduces the series
  stiffness the closed forms used. The table replaces k_s in the rollouts only: the closed
  forms, the gain rules, the sampled-loop spectral radius and passivity, the coupled-load
  radius and a deflection sensor's force quantum still use the design's k_s (the plant's).

The designs' drive train travels as columns of sea_opt.verify.plant_columns ("backlash_SI",
and "table_deflection_SI" / "table_force_SI" of shape (designs, points)), so the
confirmation's repeats and batches carry it like the plant's own columns. Units: SI (rotary
rad and N m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .errors import ConfigError
from .rollout_records import Drivetrain, backlash_at_output
from .spring_table import SpringTable, read_spring_table_csv

BACKLASH_COLUMN = "backlash_SI"
TABLE_COLUMNS = ("table_deflection_SI", "table_force_SI")


@dataclass(frozen=True)
class DrivetrainSettings:
    """The rollouts' drive train of a study: backlash per (motor, transmission) pair [m or
    rad at the spring], a spring table or None, and where the backlash came from (summary)."""

    backlash_by_combo: np.ndarray
    table: SpringTable | None
    backlash_source: str
    label: str = ""
    """The drive train in a few words, for figure titles ("backlash 1 arcmin, spring table")."""

    @property
    def has_backlash(self) -> bool:
        return bool(np.any(self.backlash_by_combo > 0))

    @property
    def active(self) -> bool:
        return self.has_backlash or self.table is not None

    def describe(self) -> dict:
        """For summary.json's verify settings."""
        out = {"backlash": self.backlash_source,
               "backlash_SI_by_pair": [float(b) for b in self.backlash_by_combo]}
        if self.table is not None:
            out["spring_table_points"] = int(self.table.deflection_m.size)
        return out


def resolve(v: dict, path: Path, rotary: bool, transmissions: list[str],
            catalog_arcmin: dict[str, float | None], lead_mm: list[float | None]
            ) -> DrivetrainSettings | None:
    """[verify]'s backlash and spring_table keys → DrivetrainSettings (None: neither set).

    transmissions: the pairs' transmission names; catalog_arcmin: transmission name → its
    catalog backlash [arcmin] (None or absent: not printed); lead_mm: the pairs' ballscrew
    leads (None for a gearbox). Errors name the file and key (ConfigError)."""
    key = "backlash_arcmin" if rotary else "backlash_mm"
    figure, source = v.get(key), v["backlash"]
    if figure is not None and source != "none":
        raise ConfigError(f"{path}: verify.backlash = {source!r} and verify.{key} both set: "
                          "give one")
    if figure is not None:
        one = backlash_at_output(figure) if rotary else figure * 1e-3
        backlash = np.full(len(transmissions), float(one))
        source = f"{key} = {figure:g}"
        words = [f"backlash {figure:g} {'arcmin' if rotary else 'mm'}"] if figure > 0 else []
    elif source == "catalog":
        backlash = np.array([_catalog(path, name, catalog_arcmin, lead, rotary)
                             for name, lead in zip(transmissions, lead_mm, strict=True)])
        words = ["catalog backlash"]
    else:
        backlash = np.zeros(len(transmissions))
        words = []
    table = None
    if v["spring_table"] is not None:
        file = Path(path).parent / v["spring_table"]
        table = read_spring_table_csv(file, rotary=rotary)
        words.append("spring table")
    settings = DrivetrainSettings(backlash, table, source, ", ".join(words))
    return settings if settings.active else None


def _catalog(path: Path, name: str, arcmin: dict, lead: float | None, rotary: bool) -> float:
    value = arcmin.get(name)
    if value is None:
        what = ("has no backlash_arcmin in the catalog" if rotary or lead is None else
                "is a ballscrew, whose catalog has no backlash column")
        key = "backlash_arcmin" if rotary else "backlash_mm"
        raise ConfigError(f"{path}: verify.backlash = 'catalog': transmission {name!r} {what}; "
                          f"give verify.{key} instead")
    return backlash_at_output(value) if rotary else backlash_at_output(value, lead * 1e-3)


def series_table(table: SpringTable, k_t: float) -> SpringTable:
    """The table in series with a linear transmission stiffness k_t [N/m or N m/rad] (inf:
    the table itself)."""
    if not math.isfinite(k_t):
        return table
    d = np.asarray(table.deflection_m, float)
    f = np.asarray(table.force_N, float)
    return SpringTable(d + f / k_t, f)


def columns(dt: DrivetrainSettings, k_t: np.ndarray, combo: np.ndarray,
            tables: list[SpringTable] | None = None) -> dict[str, np.ndarray]:
    """The drive-train columns of designs (pair indices `combo`; k_t: every pair's stiffness).
    tables: one table per design in place of the study's (a designed spring), or None."""
    combo = np.asarray(combo, dtype=np.int64)
    out = {BACKLASH_COLUMN: np.asarray(dt.backlash_by_combo, float)[combo]}
    if tables is None and dt.table is not None:
        per_pair = {int(i): series_table(dt.table, float(k_t[i])) for i in np.unique(combo)}
        tables = [per_pair[int(i)] for i in combo]
    if tables is not None:
        width = {t.deflection_m.size for t in tables}
        if len(width) > 1:
            raise ValueError("columns: every design's table must have one length")
        n = combo.size
        w = width.pop() if tables else 2
        out[TABLE_COLUMNS[0]] = np.stack([t.deflection_m for t in tables]) if n else \
            np.empty((0, w))
        out[TABLE_COLUMNS[1]] = np.stack([t.force_N for t in tables]) if n else np.empty((0, w))
    return out


def drivetrain_of(cols: dict, has_backlash: bool, dtype) -> Drivetrain | None:
    """The batched Drivetrain of `cols` (batch axis first), or None where the columns carry
    no drive train (the linear spring). has_backlash (static): whether the deadband is
    modelled, the same for every batch of a study (the settings', not the batch's)."""
    if BACKLASH_COLUMN not in cols:
        return None
    table = None
    if TABLE_COLUMNS[0] in cols:  # batched (2-d): device arrays, validated when made
        table = SpringTable(jnp.asarray(cols[TABLE_COLUMNS[0]], dtype),
                            jnp.asarray(cols[TABLE_COLUMNS[1]], dtype))
    return Drivetrain(backlash_m=np.asarray(cols[BACKLASH_COLUMN], dtype), spring=table,
                      has_backlash=has_backlash)


def has_backlash(vs, cols: dict) -> bool:
    """Whether the rollouts of `cols` model a deadband: the study's settings decide where
    they have a drive train (so every batch and confirmation round runs one program)."""
    dt = getattr(vs, "drivetrain", None)
    if dt is not None:
        return dt.has_backlash
    return BACKLASH_COLUMN in cols and bool(np.any(np.asarray(cols[BACKLASH_COLUMN]) > 0))
