"""`sea-opt simulate`: roll one design through one scenario; write a trajectory CSV and a plot."""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
import tomllib
from pathlib import Path

from ..errors import ConfigError, UserError
from . import (
    enable_x64,
    finite_float,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
)

SCENARIO_KINDS = ("step", "ramp", "sine", "chirp", "recorded", "load-motion", "load-release",
                  "wall-impact")

HELP = "simulate one design in the time domain (sampled control, saturation, friction)"

TRAJECTORY_COLUMNS = ("t", "F_d", "F_m_cmd", "F_m", "F_l", "F_l_meas", "x_m", "v_m", "x_l")
"""Trajectory CSV: t [s], F_d, F_m_cmd (controller output), F_m (after saturation), F_l (true
spring force), F_l_meas (sensor) [N], x_m [m], v_m [m/s], x_l [m]."""

LOG_COLUMNS = ("t", "F_m_cmd", "F_l", "x_m")
"""--log-format: the identification module's log columns; F_l is the MEASURED force and x_m
the encoder reading."""

DESIGN_KEYS = {
    "plant": {"m_m_kg": "m_m", "b_m_N_s_per_m": "b_m", "k_s_N_per_m": "k_s",
              "F_sat_N": "F_sat", "V_sat_m_per_s": "V_sat"},
    "friction": {"coulomb_N": "coulomb", "stiction_N": "stiction"},
    "gains": {"K_p": "K_p", "K_d_s": "K_d"},
}
"""design.toml tables and keys (units in the names) → internal names."""

DESCRIPTION = textwrap.dedent("""\
    Roll one lumped design through one scenario with the sampled PD controller of eq 2 and
    the plant's nonlinearities (eq 12 saturation, Coulomb/stiction friction, sensor noise and
    quantization, optional spring hard stop); write the trajectory and a plot.

    Design: --design DESIGN.toml (docs/design-file.md: the file `sea-opt design export` and
    `sea-opt fit --plant-out` write), or --design results/<study>/pareto.csv --row N, and/or
    flags (flags override the file; linear designs only):
      [plant]    m_m_kg, b_m_N_s_per_m, k_s_N_per_m, F_sat_N, V_sat_m_per_s   (required)
                 rotary: m_m_kg_m2, b_m_N_m_s_per_rad, k_s_N_m_per_rad, F_sat_N_m,
                 V_sat_rad_per_s
      [friction] coulomb_N, stiction_N (rotary: coulomb_N_m, stiction_N_m)    (optional)
      [gains]    K_p [-], K_d_s [s]      (or --omega-c-hz with --zeta-c, eqs 19-20)
      [controller] sample_rate_hz, delay_samples, derivative_cutoff_hz       (optional)
    A rotary design is simulated in rotary units throughout: forces are torques [N m],
    positions angles [rad] (the CSV columns and the --amplitude-N of a scenario included).

      [load]     mass_kg, stiffness_N_per_m, damping_N_s_per_m (rotary: mass_kg_m2,
                 stiffness_N_m_per_rad, damping_N_m_s_per_rad)       (load scenarios)
      [transmission] backlash_mm (linear), backlash_arcmin (rotary; linear with lead_mm)
      [spring]   table = "SPRING.csv" (relative to the design file)   (optional)

    Scenarios (--scenario): step, ramp, sine, chirp (fixed load, force command), recorded
    (--trajectory CSV with columns t [s], F_d [N]), load-motion (free end, zero force command,
    imposed x_l sine of --amplitude-m, the impedance case), load-release (a load mass clamped
    while the actuator holds --amplitude-N, released at --release-s with zero force command
    after: the load-coupled loop's stability in the time domain; the summary prints the
    coupled sampled loop's spectral radius for the same load), wall-impact (a force step of
    --amplitude-N pushes a free load mass onto a wall --wall-gap-m away).

    Output (--out): columns t,F_d,F_m_cmd,F_m,F_l,F_l_meas,x_m,v_m,x_l (s, N, m, m/s), one row
    per control sample; with --log-format instead t,F_m_cmd,F_l,x_m with F_l as the sensor
    measured it and x_m as the encoder read it (the format `sea-opt fit` reads).
    """)

EPILOG = textwrap.dedent("""\
    example:
      sea-opt simulate --m-m-kg 128 --b-m-N-s-per-m 635 --k-s-N-per-m 315000 \\
          --F-sat-N 1350 --V-sat-m-per-s 0.25 --omega-c-hz 35 --zeta-c 0.7 \\
          --scenario step --amplitude-N 500 --duration-s 0.3 \\
          --stiction-N 30 --noise-std-N 1 --quantization-N 2.5 \\
          --out traj.csv --plot traj.png
      sea-opt simulate --design plant.toml --scenario sine --amplitude-N 300 \\
          --frequency-hz 5 --duration-s 2 --settle-s 1 --log-format --out log.csv
    """)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help=HELP, description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_argument_group("design (lumped plant, SI units)")
    g.add_argument("--design", metavar="DESIGN.toml|pareto.csv",
                   help="design file (docs/design-file.md), or a pareto.csv with --row")
    g.add_argument("--row", type=positive_int,
                   help="with a CSV --design: the data row (1 = first design)")
    g.add_argument("--m-m-kg", type=positive_float, help="dynamic mass m_m [kg]")
    g.add_argument("--b-m-N-s-per-m", type=non_negative_float, help="viscous friction b_m [N s/m]")
    g.add_argument("--k-s-N-per-m", type=positive_float, help="spring stiffness k_s [N/m]")
    g.add_argument("--F-sat-N", type=positive_float, help="motor force limit F_sat [N]")
    g.add_argument("--V-sat-m-per-s", type=positive_float, help="no-load speed V_sat [m/s]")
    g.add_argument("--K-p", type=finite_float, help="proportional gain K_p [-] (> -1)")
    g.add_argument("--K-d-s", type=finite_float, help="derivative gain K_d [s]")
    g.add_argument("--omega-c-hz", type=positive_float,
                   help="closed-loop natural frequency ω_c [Hz], with --zeta-c (eqs 19-20)")
    g.add_argument("--zeta-c", type=positive_float, help="closed-loop damping ratio ζ_c [-]")
    g.add_argument("--coulomb-N", type=non_negative_float, help="Coulomb friction F_c [N]")
    g.add_argument("--stiction-N", type=non_negative_float,
                   help="stiction (breakaway) F_s [N], >= F_c (default F_c)")

    g = p.add_argument_group("controller and sensor")
    g.add_argument("--sample-rate-hz", type=positive_float, default=None,
                   help="control rate f_s [Hz] (default: the design's, else 1000)")
    g.add_argument("--substeps", type=positive_int, default=10,
                   help="plant sub-steps per control period (default 10)")
    g.add_argument("--derivative-cutoff-hz", type=positive_float, default=None,
                   help="first-order derivative filter cutoff [Hz] (default: the design's, "
                        "else no filter)")
    g.add_argument("--delay-samples", type=non_negative_int, default=None,
                   help="transport delay [control samples] (default: the design's, else 0)")
    g.add_argument("--noise-std-N", type=non_negative_float, default=0.0,
                   help="force sensor noise standard deviation [N] (default 0)")
    g.add_argument("--quantization-N", type=non_negative_float, default=0.0,
                   help="force sensor quantization step [N] (default 0)")
    g.add_argument("--encoder-resolution-m", type=non_negative_float, default=0.0,
                   help="x_m encoder step [m] for the log (default 0: exact)")
    g.add_argument("--no-saturation", action="store_true", help="turn the eq 12 limit off")
    g.add_argument("--spring-travel-m", type=positive_float, default=math.inf,
                   help="spring deflection at the hard stop [m] (default: none)")

    g = p.add_argument_group("drive train (backlash, nonlinear spring)")
    g.add_argument("--backlash-mm", type=non_negative_float,
                   help="total backlash at the spring (linear design) [mm] (default 0)")
    g.add_argument("--backlash-arcmin", type=non_negative_float,
                   help="total backlash at the gearbox output [arcmin]: rotary designs, or "
                        "a linear one with --lead-mm (default 0)")
    g.add_argument("--lead-mm", type=positive_float,
                   help="ballscrew lead [mm/rev] behind the gearbox of --backlash-arcmin")
    g.add_argument("--spring-table", metavar="SPRING.csv",
                   help="nonlinear spring: columns deflection_m,force_N (rotary: "
                        "deflection_rad,torque_N_m), monotone, interpolated; replaces k_s "
                        "in the dynamics (k_s stays the linear checks' stiffness)")

    g = p.add_argument_group("load (load-release, wall-impact)")
    g.add_argument("--load-mass-kg", type=positive_float,
                   help="load mass on the spring's output m_l [kg]")
    g.add_argument("--environment-stiffness-N-per-m", type=non_negative_float,
                   help="environment (or wall) stiffness k_e [N/m] (default 0: free mass)")
    g.add_argument("--environment-damping-N-s-per-m", type=non_negative_float,
                   help="environment (or wall) damping b_e [N s/m] (default 0)")
    g.add_argument("--release-s", type=positive_float,
                   help="load-release: when the clamp lets go [s] (default: a quarter of "
                        "the horizon)")
    g.add_argument("--wall-gap-m", type=non_negative_float,
                   help="wall-impact: distance from the load to the wall [m] (default 0)")

    g = p.add_argument_group("scenario")
    g.add_argument("--scenario", choices=SCENARIO_KINDS, default="step",
                   help="load case (default step)")
    g.add_argument("--amplitude-N", type=finite_float,
                   help="force amplitude [N] (step, sine, chirp; load-release: the held "
                        "force; wall-impact: the push)")
    g.add_argument("--frequency-hz", type=positive_float, help="frequency [Hz] (sine, load-motion)")
    g.add_argument("--f0-hz", type=non_negative_float, help="chirp start frequency [Hz]")
    g.add_argument("--f1-hz", type=positive_float, help="chirp end frequency [Hz]")
    g.add_argument("--ramp-rate-N-per-s", type=finite_float, help="ramp rate [N/s] (ramp)")
    g.add_argument("--amplitude-m", type=positive_float,
                   help="imposed load motion amplitude [m] (load-motion)")
    g.add_argument("--step-time-s", type=non_negative_float, default=0.0,
                   help="time of the step [s] (default 0)")
    g.add_argument("--trajectory", metavar="COMMAND.csv",
                   help="recorded command, columns t [s] and F_d [N] (recorded)")
    g.add_argument("--duration-s", type=positive_float,
                   help="horizon [s] (default 1; recorded: the file's last time)")
    g.add_argument("--settle-s", type=non_negative_float, default=0.0,
                   help="start of the steady-state window for the window metrics [s]")

    g = p.add_argument_group("output")
    g.add_argument("--out", required=True, metavar="TRAJ.csv", help="trajectory CSV (atomic)")
    g.add_argument("--log-format", action="store_true",
                   help="write the identification log columns t,F_m_cmd,F_l,x_m instead")
    g.add_argument("--plot", metavar="TRAJ.png", help="also draw the trajectory (atomic)")
    g.add_argument("--seed", type=non_negative_int, default=0, help="sensor noise seed")
    g.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def read_design(path: str | Path, row: int | None = None) -> tuple[dict, dict[str, str], object]:
    """Values (by internal name), where each came from, and the sea_opt.design.Design of a
    design file (TOML, docs/design-file.md) or of row `row` of a pareto.csv-like CSV."""
    from ..design import design_from_csv_row, parse_design
    from .simulate_drivetrain import EXTRA_TABLES, extra_tables

    p = Path(path)
    if p.suffix.lower() == ".csv":
        if row is None:
            raise UserError(f"--design {p}: a CSV design needs --row N (1 = first data row)")
        d = design_from_csv_row(p, row)
        where = {k: f"{p}: row {row}" for k in ("m_m", "b_m", "k_s", "F_sat", "V_sat", "K_p",
                                                 "K_d")}
    else:
        if row is not None:
            raise UserError(f"--row {row}: only with a CSV --design (pareto.csv)")
        data = _read_toml(p)
        extra = {t: data.pop(t) for t in EXTRA_TABLES if t in data}
        d, where = parse_design(data, p)
        extra_values, extra_where = extra_tables(extra, p, d.rotary)
        where.update(extra_where)
    values = {k: getattr(d, k) for k in ("m_m", "b_m", "k_s", "F_sat", "V_sat", "K_p", "K_d",
                                         "coulomb", "stiction") if getattr(d, k) is not None}
    if "coulomb" not in where:
        values.pop("coulomb", None)
    if p.suffix.lower() != ".csv":
        values.update(extra_values)
    return values, where, d


_FLAG = {"m_m": "--m-m-kg", "b_m": "--b-m-N-s-per-m", "k_s": "--k-s-N-per-m",
         "F_sat": "--F-sat-N", "V_sat": "--V-sat-m-per-s", "K_p": "--K-p", "K_d": "--K-d-s",
         "coulomb": "--coulomb-N", "stiction": "--stiction-N"}
_KEY = {v: f"{t}.{k}" for t, keys in DESIGN_KEYS.items() for k, v in keys.items()}


def _design(args: argparse.Namespace) -> dict:
    values, where, design = read_design(args.design, args.row) if args.design \
        else ({}, {}, None)
    rotary = design is not None and design.rotary
    for name, attr in (("m_m", "m_m_kg"), ("b_m", "b_m_N_s_per_m"), ("k_s", "k_s_N_per_m"),
                       ("F_sat", "F_sat_N"), ("V_sat", "V_sat_m_per_s"), ("K_p", "K_p"),
                       ("K_d", "K_d_s"), ("coulomb", "coulomb_N"), ("stiction", "stiction_N")):
        v = getattr(args, attr)
        if v is not None:
            if rotary:
                raise UserError(f"{_FLAG[name]} is in linear units and --design {args.design} "
                                f"is a rotary design: change the design file instead")
            values[name] = v
            where[name] = _FLAG[name]
    for name, attr, flag, linear_only in (
            ("m_l", "load_mass_kg", "--load-mass-kg", True),
            ("k_e", "environment_stiffness_N_per_m", "--environment-stiffness-N-per-m", True),
            ("b_e", "environment_damping_N_s_per_m", "--environment-damping-N-s-per-m", True),
            ("backlash_mm", "backlash_mm", "--backlash-mm", True),
            ("backlash_arcmin", "backlash_arcmin", "--backlash-arcmin", False),
            ("lead_mm", "lead_mm", "--lead-mm", True),
            ("spring_table", "spring_table", "--spring-table", False)):
        v = getattr(args, attr)
        if v is not None:
            if rotary and linear_only:
                raise UserError(f"{flag} is in linear units and --design {args.design} "
                                f"is a rotary design: change the design file instead")
            values[name], where[name] = v, flag
    missing = [n for n in ("m_m", "b_m", "k_s", "F_sat", "V_sat") if n not in values]
    if missing:
        known = design.bounds if design is not None else {}
        raise UserError("missing plant value(s): " + ", ".join(
            f"{_FLAG[n]} (or {_KEY[n]} in --design)"
            + (f" [the data bound it: {_bound_text(known[n])}]" if n in known else "")
            for n in missing))
    for n in ("m_m", "k_s", "F_sat", "V_sat"):
        if not values[n] > 0:
            raise UserError(f"{where[n]} must be positive, got {values[n]!r}")
    for n in ("b_m", "coulomb", "stiction"):
        if n in values and values[n] < 0:
            raise UserError(f"{where[n]} must be non-negative, got {values[n]!r}")
    has_gains = "K_p" in values or "K_d" in values
    has_targets = args.omega_c_hz is not None or args.zeta_c is not None
    if has_targets:
        if args.omega_c_hz is None or args.zeta_c is None:
            raise UserError("--omega-c-hz and --zeta-c go together")
        if "K_p" in where and where["K_p"].startswith("--") or \
                "K_d" in where and where["K_d"].startswith("--"):
            raise UserError("give either --K-p/--K-d-s or --omega-c-hz/--zeta-c, not both")
        omega_n_sq = values["k_s"] / values["m_m"]
        omega_c = 2.0 * math.pi * args.omega_c_hz
        values["K_p"] = omega_c**2 / omega_n_sq - 1.0
        values["K_d"] = ((2.0 * args.zeta_c * omega_c * values["m_m"] - values["b_m"])
                         / values["k_s"])
        where["K_p"] = where["K_d"] = "--omega-c-hz/--zeta-c"
    elif not has_gains or "K_p" not in values or "K_d" not in values:
        raise UserError("missing gains: give --K-p and --K-d-s (or [gains] K_p, K_d_s in "
                        "--design), or --omega-c-hz with --zeta-c")
    if not values["K_p"] > -1.0:
        raise UserError(f"{where['K_p']}: K_p must be > -1 (so Ω = √(K_p+1) is real), "
                        f"got {values['K_p']!r}")
    coulomb = values.get("coulomb", 0.0)
    stiction = values.get("stiction", coulomb)
    if stiction < coulomb:
        raise UserError(f"{where.get('stiction', '--stiction-N')} ({stiction}) must be >= "
                        f"{where.get('coulomb', '--coulomb-N')} ({coulomb}): breakaway is at "
                        f"least the kinetic friction")
    values["coulomb"], values["stiction"] = coulomb, stiction
    values["rotary"] = rotary
    values["design"] = design
    values["where"] = where
    return values


def _bound_text(bound: tuple) -> str:
    lo, hi = bound
    return " and ".join(x for x in (f">= {lo!r}" if lo is not None else "",
                                    f"<= {hi!r}" if hi is not None else "") if x)


def _controller_settings(args: argparse.Namespace, design) -> tuple[dict, list[str]]:
    """Sample rate, delay and derivative cutoff: the flag, else the design file's
    [controller] (a fitted delay_s rounds to whole control periods), else the default;
    and notes on what the rollout does not model."""
    out = {"sample_rate_hz": 1000.0, "delay_samples": 0, "derivative_cutoff_hz": math.inf}
    notes = []
    for key in out:
        if design is not None and getattr(design, key) is not None:
            out[key] = getattr(design, key)
        if getattr(args, key) is not None:
            out[key] = getattr(args, key)
    if design is not None and design.delay_s is not None and args.delay_samples is None \
            and design.delay_samples is None:
        periods = design.delay_s * out["sample_rate_hz"]
        out["delay_samples"] = int(round(periods))
        if abs(periods - round(periods)) > 1e-9:
            notes.append(f"fitted delay {design.delay_s!r} s = {periods:.3g} control periods, "
                         f"rounded to {out['delay_samples']}")
    if design is not None and design.command_gain is not None and design.command_gain != 1.0:
        notes.append(f"command_gain {design.command_gain!r} of the design is not modelled by "
                     "the rollout (the motor delivers the command)")
    return out, notes


def _scenario(args: argparse.Namespace):
    from ..scenarios import (
        Chirp,
        LoadMotion,
        LoadRelease,
        Ramp,
        Sine,
        Step,
        WallImpact,
        read_trajectory_csv,
    )

    def need(attr: str, flag: str):
        v = getattr(args, attr)
        if v is None:
            raise UserError(f"--scenario {args.scenario} needs {flag}")
        return v

    kind = args.scenario
    if kind == "recorded":
        rec = read_trajectory_csv(need("trajectory", "--trajectory COMMAND.csv"),
                                  settle_s=args.settle_s)
        if args.duration_s is not None:
            from dataclasses import replace
            rec = replace(rec, horizon_s=args.duration_s)
        return rec
    horizon = args.duration_s if args.duration_s is not None else 1.0
    try:
        if kind == "step":
            return Step(amplitude_N=need("amplitude_N", "--amplitude-N"), horizon_s=horizon,
                        start_s=args.step_time_s, settle_s=args.settle_s)
        if kind == "ramp":
            return Ramp(rate_N_per_s=need("ramp_rate_N_per_s", "--ramp-rate-N-per-s"),
                        horizon_s=horizon, settle_s=args.settle_s)
        if kind == "sine":
            return Sine(amplitude_N=need("amplitude_N", "--amplitude-N"),
                        frequency_hz=need("frequency_hz", "--frequency-hz"),
                        horizon_s=horizon, settle_s=args.settle_s)
        if kind == "chirp":
            return Chirp(amplitude_N=need("amplitude_N", "--amplitude-N"),
                         f0_hz=need("f0_hz", "--f0-hz"), f1_hz=need("f1_hz", "--f1-hz"),
                         horizon_s=horizon, settle_s=args.settle_s)
        if kind == "load-release":
            release = args.release_s if args.release_s is not None else 0.25 * horizon
            return LoadRelease(hold_N=need("amplitude_N", "--amplitude-N"), release_s=release,
                               horizon_s=horizon, settle_s=args.settle_s)
        if kind == "wall-impact":
            return WallImpact(amplitude_N=need("amplitude_N", "--amplitude-N"),
                              gap_m=args.wall_gap_m or 0.0, horizon_s=horizon,
                              settle_s=args.settle_s)
        return LoadMotion(amplitude_m=need("amplitude_m", "--amplitude-m"),
                          frequency_hz=need("frequency_hz", "--frequency-hz"),
                          horizon_s=horizon, settle_s=args.settle_s)
    except ValueError as exc:
        if isinstance(exc, UserError):
            raise
        raise UserError(f"--scenario {kind}: {_flagify(str(exc))}") from None


def _flagify(message: str) -> str:
    """Name the flags behind a scenario record's field names in a validation message."""
    for field, flag in (("amplitude_N", "--amplitude-N"), ("frequency_hz", "--frequency-hz"),
                        ("horizon_s", "--duration-s"), ("settle_s", "--settle-s"),
                        ("start_s", "--step-time-s"), ("rate_N_per_s", "--ramp-rate-N-per-s"),
                        ("amplitude_m", "--amplitude-m"), ("f0_hz", "--f0-hz"),
                        ("f1_hz", "--f1-hz"), ("hold_N", "--amplitude-N"),
                        ("release_s", "--release-s"), ("gap_m", "--wall-gap-m")):
        message = message.replace(f".{field}", f" {flag}")
    return message


def _read_toml(p: Path) -> dict:
    """A design file's tables; unreadable files, invalid TOML and numbers no float64 holds
    are errors naming the file."""
    from ..study import reject_unrepresentable_numbers

    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{p}: no such design file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read design file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    reject_unrepresentable_numbers(data, p)
    return data


def _check_job(args: argparse.Namespace, ctrl: dict) -> None:
    """Refuse, before anything is compiled, a command frequency the controller's sampling
    cannot represent and sizes that cannot fit (sea_opt.jobsize)."""
    from .. import jobsize

    nyquist = ctrl["sample_rate_hz"] / 2.0
    frequencies = {"sine": [("--frequency-hz", args.frequency_hz)],
                   "load-motion": [("--frequency-hz", args.frequency_hz)],
                   "chirp": [("--f0-hz", args.f0_hz), ("--f1-hz", args.f1_hz)]}
    for flag, f in frequencies.get(args.scenario, []):
        if f is not None and f >= nyquist:
            raise UserError(f"{flag} {f:g}: at or above the Nyquist frequency {nyquist:g} Hz of "
                            f"--sample-rate-hz {ctrl['sample_rate_hz']:g}; the sampled controller "
                            "would see an alias, not this signal; use a frequency below "
                            f"{nyquist:g} Hz or raise --sample-rate-hz")
    jobsize.check_substeps("--substeps", args.substeps)
    jobsize.check_delay("--delay-samples", ctrl["delay_samples"], 1)
    jobsize.note_if_long("--delay-samples", jobsize.eigen_seconds(ctrl["delay_samples"], 1),
                         args.quiet)


def run(args: argparse.Namespace) -> int:
    from ..output_paths import check_outputs

    check_outputs([("--out", args.out), ("--plot", args.plot)],
                  [(flag, path) for flag, path in (("--design", args.design),
                                                   ("--trajectory", args.trajectory),
                                                   ("--spring-table", args.spring_table))
                   if path is not None])
    enable_x64()
    import numpy as np

    from .. import rollout as ro
    from ..hardware import Plant
    from ..io import atomic_file, format_float, write_csv
    from ..model import Gains

    values = _design(args)
    scenario = _scenario(args)
    ctrl, notes = _controller_settings(args, values["design"])
    _check_job(args, ctrl)
    try:
        controller = ro.Controller(substeps=args.substeps, **ctrl)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    steps = controller.steps(scenario.horizon_s)
    if steps > 5_000_000:
        raise UserError(f"--duration-s × --sample-rate-hz gives {steps} samples; at most "
                        f"5000000 are written to one trajectory")
    f64 = np.float64
    one = lambda v: np.asarray([v], f64)  # noqa: E731
    plant = Plant(m_m=one(values["m_m"]), b_m=one(values["b_m"]), k_s=one(values["k_s"]),
                  F_sat=one(values["F_sat"]), V_sat=one(values["V_sat"]))
    gains = Gains(K_p=one(values["K_p"]), K_d=one(values["K_d"]))
    friction = ro.Friction(coulomb_N=values["coulomb"], stiction_N=values["stiction"])
    sensor = ro.Sensor(noise_std_N=args.noise_std_N, quantization_N=args.quantization_N,
                       encoder_resolution_m=args.encoder_resolution_m)
    limits = ro.Limits(saturation=not args.no_saturation, spring_travel_m=args.spring_travel_m)
    from ..progress import Progress
    from .simulate_drivetrain import coupled_report, drivetrain_and_load, passivity_report

    drivetrain, load = drivetrain_and_load(args, values, scenario)

    with Progress(f"simulate: {steps} control steps (compiling, then running)",
                  quiet=args.quiet):
        metrics, traj = ro.rollout(plant, gains, scenario, controller, friction, sensor,
                                   limits, seed=args.seed, keep_trajectory=True,
                                   drivetrain=drivetrain, load=load)
    cols = {name: np.asarray(getattr(traj, name))[0] for name in
            ("t", "F_d", "F_m_cmd", "F_m", "F_l", "F_l_meas", "x_m", "x_m_meas", "v_m", "x_l")}
    if args.log_format:
        header = LOG_COLUMNS
        data = [cols["t"], cols["F_m_cmd"], cols["F_l_meas"], cols["x_m_meas"]]
    else:
        header = TRAJECTORY_COLUMNS
        data = [cols[c] for c in TRAJECTORY_COLUMNS]
    text_cols = [[format_float(float(x)) for x in col] for col in data]
    status = int(np.asarray(metrics.status)[0])

    if args.plot:
        from ..plots.rollout import plot_trajectory

        mass, stiff = ("kg·m²", "N·m/rad") if values["rotary"] else ("kg", "N/m")
        title = (f"{args.scenario}: m_m={values['m_m']:g} {mass}, k_s={values['k_s']:g} {stiff}, "
                 f"K_p={values['K_p']:.3g}, K_d={values['K_d']:.3g} s, "
                 f"f_s={controller.sample_rate_hz:g} Hz, status {ro.describe_status(status)}")
        with atomic_file(args.plot, "--plot") as tmp_png:
            plot_trajectory(cols, tmp_png, title=title, rotary=values["rotary"])
            write_csv(args.out, header, text_cols)
    else:
        write_csv(args.out, header, text_cols)

    if not args.quiet:
        m = {f: float(np.asarray(getattr(metrics, f))[0]) for f in
             ("rise_time_s", "overshoot", "settling_time_s", "rms_error_N", "max_error_N",
              "amplitude_N", "phase_rad", "peak_motor_force_N", "peak_motor_speed_m_per_s",
              "time_saturated_s", "final_force_N")}
        if values["rotary"]:  # rotary units throughout: torques [N m], angles [rad]
            m = {k.replace("_N", "_N_m").replace("_m_per_s", "_rad_per_s"): v
                 for k, v in m.items()}
        shown = ", ".join(f"{k}={v:.6g}" for k, v in m.items() if not math.isnan(v))
        hit = bool(np.asarray(metrics.spring_limit_hit)[0])
        if load is not None:
            shown += f", {coupled_report(values, load, controller)}"
        if scenario.moves_load or load is not None:
            shown += f", {passivity_report(values, controller)}"
        print(f"simulated {steps} samples; status {ro.describe_status(status)}; {shown}; "
              f"spring_limit_hit={hit}; wrote {args.out}" + (f" and {args.plot}" if args.plot
                                                            else ""), file=sys.stdout)
    return 0
