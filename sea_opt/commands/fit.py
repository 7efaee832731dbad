"""`sea-opt fit LOG.csv... --k-s-N-per-m K`: identify the plant from logged step responses."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import textwrap
from pathlib import Path

from . import enable_x64, positive_float, positive_int

HELP = "identify m_m, b_m, F_sat, V_sat, friction, delay and gain from logged step responses"

DESCRIPTION = textwrap.dedent("""\
    Fit the paper's fixed-load plant (with Coulomb friction, a transport delay, a command
    gain, a sensor offset per log and the eq 12 motor limit) to logged step responses:
    a convex start (a non-negative Huber regression), then an output-error
    Levenberg-Marquardt fit of all logs jointly. Parameters the logs do not determine are
    reported as not identifiable, with the bound the logs give.

    Log columns (CSV with a header row), canonical names and SI units:
      t [s]  F_m_cmd [N] commanded motor force  F_l [N] measured spring force
      x_m [m] motor position (optional: fits k_s)  x_l [m] load position (optional)
    Rotary logs (--units rotary) read N as N m and m as rad. Map other names with
    --column NAME=COLUMN and scale into SI with --scale NAME=FACTOR.
    """)

EPILOG = textwrap.dedent("""\
    example:
      sea-opt fit logs/step-*.csv --k-s-N-per-m 315000 --out fit.json --plot fit.png \\
          --plant-out plant.toml --validate logs/check-*.csv
      sea-opt fit sr_sea-2-*.csv sr_sea-4-*.csv --units rotary --k-s-N-m-per-rad 2155.4 \\
          --column t=time --column F_m_cmd=torque_in --column F_l=torque_sea --out fit.json
    """)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fit", help=HELP, description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", metavar="LOG.csv", help="logs to fit (one per experiment)")
    p.add_argument("--validate", nargs="+", default=[], metavar="LOG.csv",
                   help="logs held out of the fit; their fit %% is reported")
    p.add_argument("--units", choices=("linear", "rotary"), default="linear",
                   help="linear (N, m, kg) or rotary (N m, rad, kg m^2) actuator; default linear")
    k = p.add_mutually_exclusive_group()
    k.add_argument("--k-s-N-per-m", dest="k_s_linear", type=positive_float, metavar="K_S",
                   help="calibrated spring stiffness [N/m] (linear logs)")
    k.add_argument("--k-s-N-m-per-rad", dest="k_s_rotary", type=positive_float, metavar="K_S",
                   help="calibrated spring stiffness [N m/rad] (rotary logs)")
    p.add_argument("--column", action="append", default=[], metavar="NAME=COLUMN",
                   help="read canonical NAME (t, F_m_cmd, F_l, x_m, x_l) from file COLUMN")
    p.add_argument("--scale", action="append", default=[], metavar="NAME=FACTOR",
                   help="multiply canonical NAME by FACTOR on reading (into SI)")
    p.add_argument("--delay-max-ms", type=positive_float, default=50.0, metavar="MS",
                   help="largest transport delay searched [ms] (default 50)")
    p.add_argument("--step-ms", type=positive_float, default=None, metavar="MS",
                   help="internal integration step [ms] (default half the median sample "
                        "spacing)")
    p.add_argument("--offsets", choices=("per-log", "shared", "none"), default="per-log",
                   help="sensor zero: one per log (default), one for all, or none")
    p.add_argument("--delays", choices=("per-log", "shared"), default="per-log",
                   help="transport delay: one per log (default: the logged command time is "
                        "not when the motor received it) or one for all")
    p.add_argument("--deadband", action="store_true",
                   help="also fit a command deadband (F_m = g sign(u) max(|u| - deadband, 0))")
    p.add_argument("--reference", metavar="COLUMN", default=None,
                   help="file column of an independent output measurement (a load cell, "
                        "scaled like F_l): each log's agreement with it is reported")
    p.add_argument("--exclude-inconsistent", action="store_true",
                   help="leave out of the fit the logs whose sensors disagree with "
                        "--reference or whose rest offset is large against their step")
    p.add_argument("--no-per-log-fits", dest="per_log_fits", action="store_false",
                   help="skip refitting every log alone (no between-log check)")
    p.add_argument("--max-iter", type=positive_int, default=100, metavar="N",
                   help="Levenberg-Marquardt iterations at most (default 100)")
    p.add_argument("--out", metavar="FIT.json", default=None,
                   help="write the report as JSON (atomically)")
    p.add_argument("--plot", metavar="FIT.png", default=None,
                   help="draw measured vs simulated for every log, residuals beneath")
    p.add_argument("--plant-out", metavar="PLANT.toml", default=None,
                   help="write the fitted plant ([plant], [friction]) as TOML")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def _check_outputs(args: argparse.Namespace) -> None:
    from ..errors import UserError
    from ..output_paths import check_outputs

    check_outputs([("--out", args.out), ("--plot", args.plot), ("--plant-out", args.plant_out)],
                  [*(("LOG.csv", p) for p in args.logs), *(("--validate", p)
                                                           for p in args.validate)])
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise UserError(f"--plot {args.plot}: expected a .png file name")


FIT_VALUE_MAX = 1e100
"""Largest magnitude of a log value (in SI, after --scale) the fit accepts."""


def _check_logs_fit(logs, scales: dict, args: argparse.Namespace) -> None:
    """Refuse, before the fit allocates, logs whose values overflowed on scaling and a fine
    simulation grid (log span / integration step) that cannot fit in memory."""
    import numpy as np

    from .. import jobsize
    from ..errors import UserError

    for g in logs:
        for name in ("t", "F_m_cmd", "F_l", "x_m", "x_l"):
            v = getattr(g, name, None)
            # The fit squares and sums residuals and smooths derivatives in float64: values
            # up to 1e100 keep every such sum finite; no SI log comes near it.
            if v is not None and not np.all(np.abs(v) <= FIT_VALUE_MAX):
                why = (f" after --scale {name}={scales[name]:g}" if name in scales else "")
                raise UserError(f"{g.file}: column {name} has values outside the range the "
                                f"fit handles (|x| <= {FIT_VALUE_MAX:g}){why}")
    if not logs:
        return
    dt = float(np.median(np.concatenate([np.diff(g.t) for g in logs])))
    h = args.step_ms / 1000 if args.step_ms is not None else dt / 2
    longest = max(logs, key=lambda g: float(g.t[-1] - g.t[0]))
    span = float(longest.t[-1] - longest.t[0])
    steps = span / h + 2
    where = (f"--step-ms {args.step_ms:g}" if args.step_ms is not None
             else f"{longest.file}: time column t")
    detail = (f"the longest log, {longest.file}, spans {span:.6g} s; at an integration step "
              f"of {h * 1e3:.3g} ms that is {steps:.3g} fine steps per log, for {len(logs)} "
              f"log(s)")
    if args.step_ms is None:
        gaps = np.diff(longest.t)
        detail += (f" (its largest sample gap is {float(gaps.max()):.3g} s, the median "
                   f"{dt:.3g} s: a gap in the time column?)")
    # Per fine step and log: the grid, the interpolated load motion and the simulator's
    # states and their sensitivities to the parameters (about 40 float64 values).
    advice = ("use a larger --step-ms" if args.step_ms is not None else
              "split the log at the gap, or give a larger --step-ms")
    jobsize.check_memory(where, 8.0 * 40.0 * steps * len(logs), detail, advice)
    jobsize.note_if_long(f"fit ({detail})",
                         args.max_iter * 20.0 * steps * len(logs) / 2e7, args.quiet)


def summary_lines(result) -> list[str]:
    """The printed report: one line per parameter and per log, then the residual verdicts."""
    lines = []
    agreement = result.consistency.get("parameters", {})
    for name, p in result.parameters.items():
        if p.identifiable:
            lo, hi = p.ci95
            flag = agreement.get(name, {}).get("agree")
            tail = "" if flag is None else ("; logs agree" if flag else "; LOGS DISAGREE")
            lines.append(f"  {name:16s} {p.value:.6g} {p.unit}  (95% CI [{lo:.6g}, {hi:.6g}], "
                         f"{p.basis}{tail})")
        else:
            bound = (f">= {p.lower_bound:.6g}" if p.lower_bound is not None else
                     f"<= {p.upper_bound:.6g}" if p.upper_bound is not None else "unknown")
            lines.append(f"  {name:16s} not identifiable ({bound} {p.unit})")
    from ..identify import UNITS

    fitted = "fitted" if result.k_s_fitted else "given"
    lines.append(f"  {'k_s':16s} {result.k_s:.6g} {UNITS[result.units]['k_s']} ({fitted})")
    for g in result.logs:
        delay = "" if g.delay_s is None else f"  delay {1000 * g.delay_s:6.2f} ms"
        flags = f"  [{'; '.join(g.flags)}]" if g.flags else ""
        lines.append(f"  {g.role:10s} fit {g.fit_percent:6.2f} %  {g.samples:6d} samples"
                     f"{delay}  {Path(g.file).name}{flags}")
    ring = result.consistency.get("ringing", {})
    if "data_frequency_hz" in ring:
        lines.append(f"  ringing: {ring['data_frequency_hz']:.3g} Hz in the logs, "
                     f"{ring['model_frequency_hz']:.3g} Hz from sqrt(k_s/m_m): {ring['verdict']}")
    r = result.residuals
    lines.append(f"  residuals: {r['whiteness']['verdict']}, "
                 f"{r['input_independence']['verdict']} with the command "
                 f"(rms {r['rms']:.4g} {r['unit']})")
    return lines


def _fit_with_progress(fit_logs, val_logs, settings, quiet: bool):
    """identify.fit with a progress line per stage on stderr (a stage's LM iterations
    update its line in place on a terminal, and every 10 s in a log)."""
    from ..identify import fit
    from ..progress import Progress

    bars: list[Progress] = []

    def progress(message: str) -> None:
        if " iteration " in message and bars:
            bars[-1].desc = f"fit: {message}"
            bars[-1].tick()
            return
        if bars:
            bars[-1].close()
        bars.append(Progress(f"fit: {message}", quiet=quiet, first_line_s=0.0))

    try:
        return fit(fit_logs, val_logs, settings, progress=progress)
    finally:
        if bars:
            bars[-1].close()


def run(args: argparse.Namespace) -> int:
    enable_x64()
    from ..errors import UserError
    from ..identify import FitSettings, plant_toml
    from ..io import atomic_file
    from ..logs import load_logs, parse_assignments

    columns = parse_assignments(args.column, "--column", numeric=False)
    scales = parse_assignments(args.scale, "--scale", numeric=True)
    if args.units == "linear" and args.k_s_rotary is not None:
        raise UserError("--k-s-N-m-per-rad is for rotary logs: add --units rotary, or give "
                        "--k-s-N-per-m")
    if args.units == "rotary" and args.k_s_linear is not None:
        raise UserError("--k-s-N-per-m is for linear logs: give --k-s-N-m-per-rad with "
                        "--units rotary")
    _check_outputs(args)
    overlap = set(map(str, args.logs)) & set(map(str, args.validate))
    if overlap:
        raise UserError(f"--validate {sorted(overlap)[0]}: a log cannot be both fitted and "
                        f"held out")
    fit_logs = load_logs(args.logs, columns, scales, args.reference)
    val_logs = load_logs(args.validate, columns, scales, args.reference) if args.validate else []
    if val_logs and fit_logs:
        for name in ("x_l",):
            if (fit_logs[0].x_l is None) != (val_logs[0].x_l is None):
                raise UserError(f"{val_logs[0].file}: {name} presence differs from the fit logs")
    _check_logs_fit(fit_logs + val_logs, scales, args)
    k_s = args.k_s_linear if args.k_s_linear is not None else args.k_s_rotary
    settings = FitSettings(k_s=k_s, units=args.units, delay_max_s=args.delay_max_ms / 1000,
                           step_s=None if args.step_ms is None else args.step_ms / 1000,
                           max_iter=args.max_iter, offsets=args.offsets, delays=args.delays,
                           deadband=args.deadband, per_log_fits=args.per_log_fits,
                           exclude_inconsistent=args.exclude_inconsistent)
    if args.exclude_inconsistent and args.reference is None and not args.quiet:
        print("sea-opt fit: note: --exclude-inconsistent without --reference leaves out only "
              "logs with a large rest offset", file=sys.stderr)
    result = _fit_with_progress(fit_logs, val_logs, settings, args.quiet)

    # everything is computed before anything is written; all outputs appear together or none
    report = json.dumps(result.to_dict(), indent=2, allow_nan=False) + "\n"
    toml_text = plant_toml(result, source=", ".join(Path(p).name for p in args.logs))
    with contextlib.ExitStack() as stack:
        if args.out:
            stack.enter_context(atomic_file(args.out, "--out")).write_text(report, encoding="utf-8")
        if args.plant_out:
            stack.enter_context(atomic_file(args.plant_out, "--plant-out")).write_text(toml_text,
                                                                        encoding="utf-8")
        if args.plot:
            from ..plots.fit import plot_fit

            plot_fit(result, stack.enter_context(atomic_file(args.plot, "--plot")))
    if not args.quiet:
        print(f"fitted {len(fit_logs)} log(s), validated {len(val_logs)} in "
              f"{result.elapsed_s:.1f} s:", file=sys.stdout)
        for line in summary_lines(result):
            print(line, file=sys.stdout)
    for warning in result.consistency.get("warnings", []):
        print(f"sea-opt fit: warning: {warning}", file=sys.stderr)
    for item in result.consistency.get("excluded", []):
        print(f"sea-opt fit: excluded {Path(item['file']).name}: {'; '.join(item['reasons'])}",
              file=sys.stderr)
    if not result.diagnostics["lm_converged"]:
        print(f"sea-opt fit: warning: Levenberg-Marquardt stopped at --max-iter "
              f"{args.max_iter} before converging; the estimates may improve with more",
              file=sys.stderr)
    return 0
