"""`sea-opt design export`: one design of a pareto.csv as a design file (docs/design-file.md)."""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

from ..errors import UserError
from . import positive_int

HELP = "export one design of a pareto.csv as a design file (for simulate, evaluate, studies)"

HEADER = "sea-opt design file"
"""First comment line of every design file sea-opt writes; an existing --out without it is
not replaced."""

EPILOG = textwrap.dedent("""\
    example:
      sea-opt design export results/robinson1999/pareto.csv --row 1 --out knee.toml
      sea-opt simulate --design knee.toml --scenario step --amplitude-N 500 --out step.csv
    """)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    e = actions.add_parser("export", help="write row N of a pareto.csv as DESIGN.toml",
                           description="Write the design on data row N (1 = first) of a "
                                       "pareto.csv (or any CSV with the unit-named plant "
                                       "columns and K_p, K_d_s) as one design file.",
                           epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("csv", metavar="PARETO.csv", help="results/<study>/pareto.csv")
    e.add_argument("--row", type=positive_int, required=True,
                   help="data row (1 = the first design under the header)")
    e.add_argument("--out", required=True, metavar="DESIGN.toml",
                   help="design file to write (atomic)")
    e.add_argument("--quiet", action="store_true", help="print nothing on success")
    e.set_defaults(func=run_export)


def run_export(args: argparse.Namespace) -> int:
    from ..design import design_from_csv_row, design_toml
    from ..io import atomic_file

    out = Path(args.out)
    if out.resolve() == Path(args.csv).resolve():
        raise UserError(f"--out {out}: is the input CSV; choose another file")
    if out.exists():
        if not out.is_file():
            raise UserError(f"--out {out}: exists and is not a regular file")
        first = out.read_text(encoding="utf-8", errors="replace").split("\n", 1)[0]
        if first != f"# {HEADER}":
            raise UserError(f"--out {out}: exists and was not written by sea-opt (its first "
                            f"line is not '# {HEADER}'); remove it or choose another file")
    d = design_from_csv_row(args.csv, args.row)
    text = design_toml(d, comment=f"{HEADER}\nexported from {args.csv}, row {args.row}")
    with atomic_file(out) as tmp:
        tmp.write_text(text, encoding="utf-8")
    if not args.quiet:
        print(f"wrote {out}: {d.units} design {d.motor} / {d.transmission}, "
              f"k_s = {d.k_s:g}, K_p = {d.K_p:.6g}, K_d = {d.K_d:.6g} s", file=sys.stdout)
    return 0
