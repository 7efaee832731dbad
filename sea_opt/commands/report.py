"""`sea-opt report RESULTS_DIR`: rebuild the interactive report.html of a design-sweep
results folder from the files in it (docs/report.md)."""

from __future__ import annotations

import argparse
import textwrap

HELP = "rebuild report.html (the interactive study report) from a results folder"

EPILOG = textwrap.dedent("""\
    example:
      sea-opt report results/robinson1999/
      sea-opt report results/robinson1999/ --out /tmp/robinson1999-report.html

    The page reads summary.json, pareto.csv, ks_intervals.csv and report_points.json (the
    plot sample and the rollout trajectories `sea-opt run` writes); without
    report_points.json it draws the front alone. One self-contained file: open it from disk.
    """)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", metavar="RESULTS_DIR", help="a `sea-opt run` results folder")
    p.add_argument("--out", metavar="REPORT.html", default=None,
                   help="where to write the page (default RESULTS_DIR/report.html; atomic)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..report import build

    path = build(args.results, args.out)
    if not args.quiet:
        print(f"report written to {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0
