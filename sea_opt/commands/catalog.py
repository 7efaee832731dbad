"""`sea-opt catalog`: list the shipped (or a given) motors, gearboxes and ballscrew leads."""

from __future__ import annotations

import argparse
import textwrap

HELP = ("list the component catalogs (motors, gearboxes, ballscrews, ballscrew leads) with "
        "their sources and doubtful values")

EPILOG = textwrap.dedent("""\
    example:
      sea-opt catalog
      sea-opt catalog --motors-csv studies/robinson1999-parts.csv --sources
    """)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("catalog", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--motors-csv", metavar="MOTORS.csv", default=None,
                   help="list this motor file (catalog format) instead of the shipped one")
    p.add_argument("--sources", action="store_true", help="print each row's datasheet source")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .. import catalog

    motors = catalog.load_motors(args.motors_csv)
    print(f"motors ({len(motors)}):")
    print(f"  {'name':30s} {'J [g cm2]':>10s} {'T_cont [mN m]':>14s} {'T_peak [mN m]':>14s} "
          f"{'n0 [rpm]':>9s} {'mass [g]':>9s}")
    for name, m in motors.items():
        r = m.motor
        flag = "  DOUBTFUL" if m.doubtful else ""
        print(f"  {name:30s} {r.rotor_inertia_kg_m2 / catalog.G_CM2:10.4g} "
              f"{r.continuous_torque_N_m * 1e3:14.4g} {r.peak_torque_N_m * 1e3:14.4g} "
              f"{r.no_load_speed_rad_s / catalog.RPM:9.4g} {r.mass_kg * 1e3:9.4g}{flag}")
        if m.doubtful:
            print(f"      doubtful: {m.doubtful}")
        if args.sources:
            print(f"      {m.manufacturer} {m.part_number}: {m.source} <{m.source_url}>")
    if args.motors_csv is None:
        boxes = catalog.load_gearboxes()
        print(f"gearboxes ({len(boxes)}):")
        for name, g in boxes.items():
            eff = f"{g.efficiency:g}" if g.efficiency is not None else "not published"
            rated = ", ".join(f"{k} {v:g}" for k, v in g.ratings.items() if v is not None)
            flag = "  DOUBTFUL" if g.doubtful else ""
            print(f"  {name:30s} ratio {g.ratio:g}, input inertia "
                  f"{g.input_inertia_kg_m2 / catalog.G_CM2:g} g cm2, mass {g.mass_kg * 1e3:g} g, "
                  f"efficiency {eff}{flag}")
            if rated:
                print(f"      {rated}")
            if g.doubtful:
                print(f"      doubtful: {g.doubtful}")
            if args.sources:
                print(f"      {g.source} <{g.source_url}>")
        screws = catalog.load_ballscrews()
        print(f"ballscrews ({len(screws)}):")
        for name, b in screws.items():
            flag = "  DOUBTFUL" if b.doubtful else ""
            print(f"  {name:30s} lead {b.lead_mm:g} mm, d {b.nominal_diameter_mm:g} mm, "
                  f"C_a {b.dynamic_load_rating_N:g} N, C_0a {b.static_load_rating_N:g} N{flag}")
            if b.doubtful:
                print(f"      doubtful: {b.doubtful}")
            if args.sources:
                print(f"      {b.source} <{b.source_url}>")
        leads = catalog.load_leads_mm()
        print("ballscrew leads [mm/rev]: " + ", ".join(f"{x:g}" for x in leads))
    return 0
