"""`sea-opt evaluate CANDIDATES.csv --out METRICS.csv`: closed-form metrics, lumped candidates."""

from __future__ import annotations

import argparse
import sys
import textwrap

from . import enable_x64, non_negative_float, positive_float, positive_int

HELP = "evaluate lumped candidates from a CSV in bulk (closed-form metrics)"

DESCRIPTION = textwrap.dedent("""\
    Evaluate the paper's closed-form metrics for every row of a CSV of lumped candidates.

    Input columns (header row required; other columns are carried through unchanged):
      m_m [kg]  b_m [N s/m]  k_s [N/m]  K_p [-]  K_d [s]  F_sat [N]  V_sat [m/s]
    or their unit-named forms (a pareto.csv reads as is): m_m_kg, b_m_N_s_per_m, k_s_N_per_m,
    K_p, K_d_s, F_sat_N, V_sat_m_per_s, or rotary m_m_kg_m2, b_m_N_m_s_per_rad,
    k_s_N_m_per_rad, F_sat_N_m, V_sat_rad_per_s (force then means torque [N m]). With
    unit-named inputs, output columns the input already has (a pareto.csv's own metrics) are
    written as evaluated_<name> beside them.
or their unit-named forms (a pareto.csv reads as is): m_m_kg, b_m_N_s_per_m, k_s_N_per_m,
K_p, K_d_s, F_sat_N, V_sat_m_per_s, or rotary m_m_kg_m2, b_m_N_m_s_per_rad, k_s_N_m_per_rad,
F_sat_N_m, V_sat_rad_per_s (then force means torque [N m]). Output columns the input already
has (a pareto.csv's own metrics) are written as evaluated_<name> beside them.

    Output: every input column, then omega_n, omega_c [rad/s], Omega, B, B_emf, Gamma, zeta_c,
    lfb_hz, cl_bandwidth_hz [Hz], cl_peak [-], impedance_max_N_per_m [N/m],
    stiction_error_N [N], and status ('ok' or why the row is invalid; its metrics are blank).
    """)

EPILOG = textwrap.dedent("""\
    example:
      sea-opt evaluate candidates.csv --out metrics.csv \\
          --force-required 750 --stiction-force 50 --impedance-band-hz 5
    """)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help=HELP, description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("candidates", metavar="CANDIDATES.csv", help="input CSV of lumped candidates")
    p.add_argument("--out", required=True, metavar="METRICS.csv",
                   help="output CSV (written atomically)")
    p.add_argument("--force-required", required=True, type=positive_float, metavar="F_REQ_N",
                   help="force amplitude F_req [N] the large-force bandwidth is measured at")
    p.add_argument("--stiction-force", required=True, type=non_negative_float, metavar="F_S_N",
                   help="stiction force F_s [N] at the motor, for stiction_error_N = F_s/(K_p+1)")
    p.add_argument("--impedance-band-hz", required=True, type=non_negative_float,
                   metavar="F_BAND_HZ",
                   help="band [0, f_band] [Hz] over which impedance_max_N_per_m is taken")
    p.add_argument("--precision", choices=("float64", "float32"), default="float64",
                   help="arithmetic precision (default float64: agrees with oracles to 1e-6; "
                        "float32 is faster)")
    p.add_argument("--chunk-size", type=positive_int, default=None, metavar="N",
                   help="candidates per vectorized chunk (bounds memory; default 262144)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..output_paths import check_outputs

    check_outputs([("--out", args.out)], [("CANDIDATES.csv", args.candidates)])
    enable_x64()
    from ..evaluate import DEFAULT_CHUNK, EvaluationSettings, evaluate_csv

    settings = EvaluationSettings(
        force_required=args.force_required,
        stiction_force=args.stiction_force,
        impedance_band_hz=args.impedance_band_hz,
        precision=args.precision,
        chunk_size=args.chunk_size or DEFAULT_CHUNK,
    )
    counts = evaluate_csv(args.candidates, args.out, settings, quiet=args.quiet)
    if not args.quiet:
        print(f"evaluated {counts['rows']} candidates: {counts['ok']} ok, "
              f"{counts['flagged']} flagged (see the status column); wrote {args.out}",
              file=sys.stdout)
    return 0
