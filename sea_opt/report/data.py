"""What the study report shows, read from a results folder (no re-evaluation).

The report carries:
- every row of pareto.csv (all columns, numbers as numbers);
- the study's plot sample from report_points.json (written by `sea-opt run`): the designs of
  the deterministic sample (outputs.plot_sample) with their objectives, feasibility and
  (motor, transmission) pair; at most CLOUD_CAP feasible and CLOUD_CAP infeasible of them;
- the k_s intervals of ks_intervals.csv (the widest open interval over the gain targets per
  pair) and the headline answer;
- with a time-domain stage, the rollout trajectories report_points.json holds (by flat index).
"""

from __future__ import annotations

import csv
import functools
import importlib.util
import json
import math
from pathlib import Path

from ..errors import UserError
from ..objectives import OBJECTIVES, VERIFY_OBJECTIVES

POINTS_FILE = "report_points.json"
CLOUD_CAP = 5000
"""At most this many feasible and this many infeasible sample designs are drawn (a
deterministic stride over the plot sample); the front is always drawn whole."""

# Objective name -> pareto.csv column stem (the unit suffix follows the study's units).
_COLUMN = {
    "actuator_mass": "actuator_mass_kg", "large_force_bandwidth": "lfb_hz",
    "impedance_max": "impedance_max_", "stiction_error": "stiction_error_",
    "closed_loop_bandwidth": "cl_bandwidth_hz", "dynamic_range": "dynamic_range",
    "continuous_force": "F_cont_", "rollout_static_error": "rollout_static_error_",
    "rollout_sine_held_amplitude": "rollout_sine_held_amplitude_",
    "rollout_step_overshoot": "rollout_step_overshoot",
    "rollout_step_settling_time": "rollout_step_settling_time_s",
    "rollout_impedance": "rollout_impedance_",
    "task_energy_per_cycle": "task_energy_per_cycle_J",
    "task_energy_per_cycle_no_regen": "task_energy_per_cycle_no_regen_J",
    "task_peak_electrical_power": "task_peak_electrical_power_W",
    "task_rms_current": "task_rms_current_A",
}
LOG_OBJECTIVES = ("impedance_max", "stiction_error", "dynamic_range", "rollout_static_error",
                  "rollout_impedance")


def _number(text: str):
    """A pareto.csv cell as a JSON value: float, or the strings 'inf', '-inf', 'nan' for
    non-finite values, or None for an empty cell."""
    if text == "":
        return None
    x = float(text)
    if math.isfinite(x):
        return x
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


@functools.lru_cache(maxsize=8)
def _read_table_cached(path: Path, mtime_ns: int, size: int) -> tuple[list[str], dict]:
    return _read_table(path)


def read_table(path: Path) -> tuple[list[str], dict[str, list]]:
    """A sea-opt CSV as (header, columns); a column whose every non-empty cell is a number
    holds JSON numbers (non-finite as strings), else strings. Read once per file version
    (the page reads ks_intervals.csv for the chart and the headline); do not mutate."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise UserError(f"{path}: missing (not a sea-opt design-sweep results folder?)") \
            from None
    return _read_table_cached(path, st.st_mtime_ns, st.st_size)


def _read_table(path: Path) -> tuple[list[str], dict[str, list]]:
    try:
        with path.open(encoding="utf-8", newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise UserError(f"{path}: missing (not a sea-opt design-sweep results folder?)") \
            from None
    if not rows:
        raise UserError(f"{path}: empty file, expected a header row")
    header, body = rows[0], rows[1:]
    cols: dict[str, list] = {}
    for j, name in enumerate(header):
        cells = [r[j] if j < len(r) else "" for r in body]
        try:
            cols[name] = [_number(c) for c in cells]
        except ValueError:
            cols[name] = cells
    return header, cols


def objective_column(name: str, header: list[str]) -> str:
    """The pareto.csv column of an objective."""
    stem = _COLUMN.get(name, name)
    hits = [h for h in header if h == stem or (stem.endswith("_") and h.startswith(stem))]
    if not hits:
        raise UserError(f"pareto.csv: no column for objective {name!r} (expected {stem}...)")
    return hits[0]


def requirement(name: str, req: dict, verify: dict | None) -> float | None:
    """The requirement an objective is held to (a line on its axis), None where none."""
    def key(stem):
        for k, v in req.items():
            if k.startswith(stem) and isinstance(v, (int, float)) and math.isfinite(v):
                return float(v)
        return None

    if name == "large_force_bandwidth":
        return key("operational_bandwidth_hz")
    if name == "impedance_max":
        return key("impedance_max_")
    if name in ("stiction_error", "rollout_static_error"):
        return key("stiction_error_max_")
    if name == "continuous_force":
        return key("rms_force_") or key("rms_torque_")
    if name == "rollout_step_overshoot" and verify:
        v = verify.get("step_overshoot_max")
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None
    return None


def _objectives(summary: dict, header: list[str], rotary: bool) -> list[dict]:
    cfg = summary["config"]
    names = list(summary.get("objectives") or cfg["objectives"]["names"])
    td = summary.get("time_domain")
    if isinstance(td, dict) and isinstance(td.get("objectives"), dict):
        names += [n for n in td["objectives"] if n not in names]  # the front's rollout objectives
    out = []
    for n in names:
        sense, unit, meaning = (OBJECTIVES[n] if n in OBJECTIVES else VERIFY_OBJECTIVES[n][:3])
        unit = summary.get("objectives", {}).get(n, {}).get("unit", unit)
        if rotary:
            unit = {"kg": "kg", "N/m": "N m/rad", "N": "N m"}.get(unit, unit)
        out.append({"name": n, "column": objective_column(n, header), "sense": sense,
                    "unit": unit, "meaning": meaning, "log": n in LOG_OBJECTIVES,
                    "requirement": requirement(n, cfg["requirements"],
                                                cfg.get("verify") if isinstance(
                                                    cfg.get("verify"), dict) else None)})
    return out


def _intervals(path: Path, rotary: bool) -> list[dict]:
    """One bar per (motor, transmission): the widest open interval over the gain targets,
    else the pair's first (empty) row with its reason."""
    if not path.exists():
        return []
    header, cols = read_table(path)
    unit = "N_m_per_rad" if rotary else "N_per_m"
    best: dict = {}
    for r in range(len(cols["motor"])):
        row = {h: cols[h][r] for h in header}
        lo, hi = row[f"k_min_{unit}"], row[f"k_max_{unit}"]
        empty = row["empty"] == "true"
        width = (math.log(hi / lo) if not empty and isinstance(lo, float) and lo > 0
                 and isinstance(hi, float) else -math.inf)
        key = (row["motor"], row["transmission"])
        if key not in best or width > best[key][0]:
            best[key] = (width, {"motor": row["motor"], "transmission": row["transmission"],
                                 "omega_c_hz": row["omega_c_hz"], "zeta_c": row["zeta_c"],
                                 "k_min": lo, "k_max": hi, "empty": empty,
                                 "binding_lower": row["binding_lower"],
                                 "binding_upper": row["binding_upper"],
                                 "reason": row["reason"]})
    return [b for _, b in best.values()]


def headline(summary: dict, intervals_path: Path, rotary: bool) -> str:
    """The study's answer in words: with outputs.reference_motor, reference_transmission and
    reference_omega_c_hz, that design's k_s interval (each ζ_c target) and whether the
    reference k_s lies in it; else how many pairs have an open interval and the widest."""
    cfg = summary["config"]
    o = cfg["outputs"]
    unit = "N m/rad" if rotary else "N/m"
    u = "N_m_per_rad" if rotary else "N_per_m"
    ref = o.get(f"reference_k_s_{u}")
    head = (f"{summary['candidates']} candidates, {summary['feasible']} feasible, Pareto "
            f"front of {summary['front_size']} designs.")
    if not intervals_path.exists():
        return head
    header, cols = read_table(intervals_path)
    rows = [{h: cols[h][r] for h in header} for r in range(len(cols["motor"]))]
    lo, hi = f"k_min_{u}", f"k_max_{u}"
    open_rows = [r for r in rows if r["empty"] != "true"]
    n_pairs = len({(r["motor"], r["transmission"]) for r in rows})
    n_open = len({(r["motor"], r["transmission"]) for r in open_rows})
    text = (f"{head} {n_open} of {n_pairs} (motor, transmission) pairs have an open k_s "
            "interval for some gain target.")
    motor, trans, w_c = (o.get("reference_motor"), o.get("reference_transmission"),
                         o.get("reference_omega_c_hz"))
    if motor is None or trans is None or w_c is None:
        if open_rows:
            r = max(open_rows, key=lambda r: math.log(r[hi] / r[lo]) if r[lo] > 0 else math.inf)
            text += (f" Widest: {r['motor']} / {r['transmission']} at ω_c = "
                     f"{r['omega_c_hz']:g} Hz, {_k(r[lo], unit)}-{_k(r[hi], unit)}.")
        return text
    mine = [r for r in rows if r["motor"] == motor and r["transmission"] == trans
            and r["omega_c_hz"] == float(w_c)]
    if not mine:
        return text + (f" The reference design ({motor} / {trans} at ω_c = {w_c:g} Hz) is not "
                       "among the swept pairs and gain targets.")
    parts = []
    for r in mine:
        where = f"ζ_c = {r['zeta_c']:g}: "
        if r["empty"] == "true":
            parts.append(where + f"empty ({r['reason']})")
            continue
        s = (f"{where}{_k(r[lo], unit)}-{_k(r[hi], unit)} (lower end set by {r['binding_lower']}, "
             f"upper by {r['binding_upper']})")
        if ref is not None:
            s += (", so the reference k_s = " + _k(ref, unit) + " lies "
                  + ("inside it" if r[lo] <= ref <= r[hi] else "OUTSIDE it"))
        parts.append(s)
    return (f"With {motor} on {trans} at ω_c = {w_c:g} Hz the open k_s interval is: "
            + "; ".join(parts) + ". " + text)


def _k(x: float, unit: str) -> str:
    """A stiffness in readable form: 185227 N/m -> '185.2 kN/m'."""
    return f"{x / 1e3:.4g} k{unit}" if abs(x) >= 1e4 else f"{x:.4g} {unit}"


def load(folder: Path) -> dict:
    """Everything report.html shows, from a results folder (summary.json, pareto.csv,
    ks_intervals.csv, report_points.json), as JSON-ready values."""
    folder = Path(folder)
    try:
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{folder}: no summary.json (not a sea-opt results folder)") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{folder / 'summary.json'}: not valid JSON ({exc})") from None
    cfg = summary.get("config", {})
    if cfg.get("study", {}).get("kind", "design-sweep") != "design-sweep" \
            or "front_size" not in summary:
        raise UserError(f"{folder}: not a design-sweep results folder (summary.json has no "
                        "front_size); a report is drawn for design sweeps only")
    rotary = cfg["study"].get("actuator") == "rotary"
    header, front = read_table(folder / "pareto.csv")
    points = {}
    pts = folder / POINTS_FILE
    if pts.exists():
        points = json.loads(pts.read_text(encoding="utf-8"))
    margins = [h for h in header if h.startswith("g_")]
    req = cfg["requirements"]
    verify = cfg.get("verify") if isinstance(cfg.get("verify"), dict) else None
    timed = isinstance(summary.get("time_domain"), dict)
    return {
        "study": summary["study"], "description": cfg["study"].get("description", ""),
        "rotary": rotary, "candidates": summary["candidates"], "feasible": summary["feasible"],
        "front_size": summary["front_size"], "headline": headline(
            summary, folder / "ks_intervals.csv", rotary),
        "objectives": _objectives(summary, header, rotary), "columns": header,
        "front": front, "margins": margins,
        "cloud": points.get("cloud"), "pairs": points.get("pairs", []),
        "trajectories": points.get("trajectories", {}),
        "windows": points.get("windows", {}), "scenario_info": points.get("scenario_info", {}),
        "intervals": _intervals(folder / "ks_intervals.csv", rotary),
        "requirements": {
            "force_required": _req(req, "force_required_") or _req(req, "torque_required_"),
            "operational_bandwidth_hz": _req(req, "operational_bandwidth_hz"),
            "impedance_band_hz": _req(req, "impedance_band_hz"),
            "impedance_max": _req(req, "impedance_max_"),
        },
        "reference_k_s": cfg["outputs"].get("reference_k_s_N_m_per_rad" if rotary
                                            else "reference_k_s_N_per_m"),
        "friction": {"coulomb": verify.get("coulomb_N", verify.get("coulomb_N_m")) if verify
                     else None,
                     "stiction": verify.get("stiction_N", verify.get("stiction_N_m")) if verify
                     else None},
        "time_domain": timed,
        "design_format": "design-file" if importlib.util.find_spec("sea_opt.design")
        else "simulate-toml",
        "chosen": [{"label": c["label"], "index": c.get("index")}
                   for c in summary.get("chosen", [])],
    }


def _req(req: dict, stem: str):
    for k, v in req.items():
        if k.startswith(stem):
            return v if isinstance(v, (int, float)) and math.isfinite(v) else None
    return None
