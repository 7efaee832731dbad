"""The seasize peer case (studies/seasize-case.toml): motor torque RMS and peak, motor speed
peak, mechanical power peak and feasibility at each (N, K) point the peer evaluates, and the
feasible gear-ratio range, under the peer's model options and limits and under sea-opt's
fuller model.

Peer model (sea_opt.task with J = rotor inertia, η = 1, no friction; K = inf is the rigid
actuator, c = 0): τ_m = J N (α_l + τ̈_l/K) + τ_l/N, ω_m = N (ω_l + τ̇_l/K). Peer limits: RMS
torque ≤ nominal × 1.38, |τ_m| ≤ nominal × 2.07, |ω_m| ≤ no-load speed, and |τ_m| under the
larger of two lines: (nominal speed, nominal torque)-(no-load speed, 0) and
(0, stall torque)-(nominal speed, nominal torque). Fuller model: the [task] section's limits
(current, voltage line from K_t, R and the bus, thermal node) with Coulomb friction.

Run: python -m sea_opt.seasize_case studies/seasize-case.toml
"""

from __future__ import annotations

import json
import math
import sys
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import task, task_config
from .errors import UserError
from .io import atomic_directory, csv_text, format_float, read_csv_table
from .study.keys import NUM, REQUIRED, Key
from .task_profile import Profile

RPM = 2.0 * math.pi / 60.0


def load(path: Path) -> dict:
    """The case file, its [task] validated with the study schema, the peer's files read."""
    try:
        cfg = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"{path}: cannot read the case file ({exc})") from None
    keys = task_config.task_keys(Key, REQUIRED, NUM)
    given = cfg.get("task", {})
    bad = [k for k in given if k not in keys]
    if bad:
        raise UserError(f"{path}: unknown key(s) {', '.join('task.' + k for k in bad)}")
    t = {k: given.get(k, v.default) for k, v in keys.items()}
    case = cfg.get("case", {})
    base = path.parent

    def rel(key):
        if key not in case:
            raise UserError(f"{path}: case.{key} is required")
        return base / case[key]

    def toml(key):
        f = rel(key)
        try:
            return tomllib.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise UserError(f"{path}: case.{key} {f}: cannot read it ({exc})") from None

    peer = toml("case_toml")
    motor = toml("motor_toml").get("motor")
    if not isinstance(motor, dict):
        raise UserError(f"{path}: case.motor_toml has no [motor] table")
    header, rows = read_csv_table(rel("actuators_csv"))
    row = next((dict(zip(header, r, strict=True)) for r in rows
                if r[header.index("NAME")] == motor["NAME"]), None)
    if row is None:
        raise UserError(f"{rel('actuators_csv')}: no row named {motor['NAME']!r}")
    profile = task_config.profiles(t, path)[0]
    return {"task": t, "peer": peer, "motor": motor, "row": row, "profile": profile,
            "out": rel("out")}


def peer_limits(m: dict) -> dict[str, float]:
    """The peer's limits from its motor record (SI)."""
    return {"rms_torque": m["NOMINALTORQUENm"] * m["overloadfactor"],
            "peak_torque": m["NOMINALTORQUENm"] * m["peakfactor"],
            "speed": m["NOLOADSPEEDrpm"] * RPM * m["speedfactor"],
            "nominal_speed": m["NOMINALSPEEDrpm"] * RPM * m["speedfactor"],
            "nominal_torque": m["NOMINALTORQUENm"], "stall_torque": m["STALLTORQUENm"]}


def envelope(speed: np.ndarray, lim: dict[str, float]) -> np.ndarray:
    """The peer's torque-speed envelope [N m] at |speed| [rad/s] (0 beyond no-load)."""
    w = np.abs(speed)
    wn, w0, tn, ts = lim["nominal_speed"], lim["speed"], lim["nominal_torque"], lim["stall_torque"]
    line1 = tn * (w0 - w) / (w0 - wn)
    line2 = ts + (tn - ts) * w / wn
    return np.where(w <= w0, np.maximum(np.maximum(line1, line2), 0.0), 0.0)


def drives(c: dict, ratios: np.ndarray, fuller: bool) -> task.Drive:
    """Drive records (one per ratio) of the peer model or the fuller model (see module)."""
    m, row, t = c["motor"], c["row"], c["task"]
    kt = m["TORQUECFNmA"]
    r = kt * m["NOMINALVOLTAGEV"] / m["STALLTORQUENm"]
    lim = peer_limits(m)
    rise = t["winding_temperature_max_C"] - t["ambient_temperature_C"]
    r_th = rise / (r * m["NOMINALCURRENTA"] ** 2)
    n = ratios.size

    def full(x):
        return jnp.full(n, float(x))

    return task.Drive(
        ratio=jnp.asarray(ratios, dtype=jnp.float64), efficiency_forward=full(1.0),
        efficiency_backward=full(1.0), inertia=full(m["INERTIAkgm"]), viscous=full(0.0),
        coulomb=full(kt * float(row["IDLECURRENTA"]) if fuller else 0.0),
        torque_constant=full(kt), resistance=full(r if fuller else 0.0),
        bus_voltage=full(t["bus_voltage_V"] if fuller else np.inf),
        current_limit=full(lim["peak_torque"] / kt), peak_torque=full(lim["peak_torque"]),
        thermal_resistance=full(r_th if fuller else 0.0),
        winding_time_constant=full(m["WINDTCs"]), ambient_C=full(t["ambient_temperature_C"]),
        winding_max_C=full(t["winding_temperature_max_C"]), max_deflection=full(np.inf))


def evaluate(c: dict, ratios: np.ndarray, k: np.ndarray, fuller: bool) -> dict[str, np.ndarray]:
    """Figures and verdicts at points (N, K) (K may be inf: rigid)."""
    p: Profile = c["profile"]
    prof = task.stack_profiles([p])
    d = drives(c, ratios, fuller)

    def one(di, ki):
        return task.trajectories(di, ki, prof.angle[0], prof.velocity[0],
                                 prof.acceleration[0], prof.torque[0], prof.torque_rate[0],
                                 prof.torque_accel[0], False)

    tr = jax.device_get(jax.jit(jax.vmap(one))(d, jnp.asarray(k, dtype=jnp.float64)))
    tau, w = np.asarray(tr["motor_torque"]), np.asarray(tr["motor_speed"])
    lim = peer_limits(c["motor"])
    out = {"N": ratios, "K_N_m_per_rad": k,
           "torque_rms_N_m": np.sqrt(np.mean(tau**2, axis=1)),
           "torque_peak_N_m": np.max(np.abs(tau), axis=1),
           "speed_peak_rad_s": np.max(np.abs(w), axis=1),
           "mech_power_peak_W": np.max(np.abs(tau * w), axis=1)}
    if not fuller:
        out["ok_rms_torque"] = out["torque_rms_N_m"] <= lim["rms_torque"]
        out["ok_peak_torque"] = out["torque_peak_N_m"] <= lim["peak_torque"]
        out["ok_speed"] = out["speed_peak_rad_s"] <= lim["speed"]
        out["ok_envelope"] = np.all(np.abs(tau) <= envelope(w, lim), axis=1)
        names = ("ok_rms_torque", "ok_peak_torque", "ok_speed", "ok_envelope")
    else:
        g, _, s = jax.device_get(task.evaluate(d, jnp.asarray(k, dtype=jnp.float64), prof,
                                               False))
        g = np.asarray(g)
        out["winding_peak_C"] = np.asarray(s["peak_temperature"])[:, 0]
        out["voltage_peak_V"] = np.asarray(s["peak_voltage"])[:, 0]
        out["energy_per_cycle_J"] = np.asarray(s["energy_regen"])[:, 0]
        out["copper_energy_J"] = np.asarray(s["copper_energy"])[:, 0]
        for j, n in enumerate(task.TASK_CONSTRAINTS[:3]):
            out["ok_" + n.removeprefix("task_")] = g[:, j] <= 0
        names = tuple("ok_" + n.removeprefix("task_") for n in task.TASK_CONSTRAINTS[:3])
    out["feasible"] = np.all(np.stack([out[n] for n in names]), axis=0)
    return out


def gear_range(c: dict, k: float, fuller: bool) -> dict:
    """Feasible N over the peer's N scan at one K: the intervals of feasible scan values."""
    e = c["peer"]["eval"]
    scan = np.linspace(1.0, e["Nmax"], e["nN"])
    ok = evaluate(c, scan, np.full(scan.size, k), fuller)["feasible"]
    runs, start = [], None
    for i, f in enumerate(np.append(ok, False)):
        if f and start is None:
            start = i
        if not f and start is not None:
            runs.append([float(scan[start]), float(scan[i - 1])])
            start = None
    return {"K_N_m_per_rad": "inf" if math.isinf(k) else k, "feasible_N": runs}


def points(c: dict, rigid_range: dict) -> tuple[np.ndarray, np.ndarray]:
    """The peer's listed (N, K) points, minN/maxN read from the rigid feasible range."""
    p = c["peer"]["points"]
    runs = rigid_range["feasible_N"]
    lo, hi = (runs[0][0], runs[-1][1]) if runs else (math.nan, math.nan)
    n = [lo if v == "minN" else hi if v == "maxN" else float(v) for v in p["N"]]
    k = [math.inf if v == "inf" else float(v) for v in p["K"]]
    return np.array(n), np.array(k)


def _table(rows: dict[str, np.ndarray]) -> str:
    cols = []
    for name, v in rows.items():
        cells = [("true" if x else "false") if v.dtype == bool else
                 ("inf" if np.isinf(x) else format_float(float(x))) for x in v]
        cols.append([name] + cells)
    return csv_text(cols)


def _readme(summary: dict) -> str:
    r = summary["feasible_gear_ratio_rigid"]
    k = summary["feasible_gear_ratio_at_selected_K"]

    def span(x):
        return ", ".join(f"{a:.1f}-{b:.1f}" for a, b in x["feasible_N"]) or "none"

    changed = summary["points_where_the_fuller_model_changes_the_verdict"]
    return (
        "# seasize peer case (written by `python -m sea_opt.seasize_case`)\n\n"
        f"Motor {summary['motor']}; the peer's example profile as given. Models and limits: "
        "docs/task.md (section \"The peer case\").\n\n"
        "- points_peer_model.csv: each listed (N, K) point under the peer's options (rotor "
        "inertia only, efficiency 1, no friction; K = inf rigid): motor torque RMS and peak "
        "[N m], speed peak [rad/s], mechanical power peak [W], and the peer's four checks.\n"
        "- points_fuller_model.csv: the same points with Coulomb friction, copper loss, the "
        "bus voltage line, the current limit and the thermal node.\n"
        "- summary.json: limits, feasible gear-ratio ranges, verdict changes.\n\n"
        f"Feasible N over the peer's scan, rigid: peer {span(r['peer'])}, fuller "
        f"{span(r['fuller'])}; at K = {k['peer']['K_N_m_per_rad']} N m/rad: peer "
        f"{span(k['peer'])}, fuller {span(k['fuller'])}. Listed points whose verdict the "
        f"fuller model changes: {len(changed)}.\n")


def run(path: Path) -> dict:
    """Compute the case and write its results folder (atomically)."""
    jax.config.update("jax_enable_x64", True)
    c = load(path)
    ranges = {"peer": gear_range(c, math.inf, False), "fuller": gear_range(c, math.inf, True)}
    n, k = points(c, ranges["peer"])
    peer, fuller = evaluate(c, n, k, False), evaluate(c, n, k, True)
    sel = c["peer"]["selected"]
    ranges_at_k = {"peer": gear_range(c, float(sel["K"]), False),
                   "fuller": gear_range(c, float(sel["K"]), True)}
    changed = [i for i in range(n.size) if peer["feasible"][i] != fuller["feasible"][i]]
    summary = {"case": str(path), "motor": c["motor"]["NAME"],
               "peer_limits": peer_limits(c["motor"]),
               "feasible_gear_ratio_rigid": ranges,
               "feasible_gear_ratio_at_selected_K": ranges_at_k,
               "points_where_the_fuller_model_changes_the_verdict": [
                   {"N": float(n[i]), "K": str(k[i]), "peer": bool(peer["feasible"][i]),
                    "fuller": bool(fuller["feasible"][i])} for i in changed]}
    with atomic_directory(c["out"], "seasize-case", "peer-case", "case.out") as tmp:
        (tmp / "points_peer_model.csv").write_text(_table(peer), encoding="utf-8")
        (tmp / "points_fuller_model.csv").write_text(_table(fuller), encoding="utf-8")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n",
                                          encoding="utf-8")
        (tmp / "README.md").write_text(_readme(summary), encoding="utf-8")
    return summary


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m sea_opt.seasize_case CASE.toml", file=sys.stderr)
        return 2
    try:
        s = run(Path(args[0]))
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(s["feasible_gear_ratio_rigid"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
