"""Do the intervals of `sea_opt.identify.fit` hold from one set of real logs to another?

Fits three disjoint sets of three neighbouring amplitudes of the shipped rotary SEA logs
(../shared/data/sea-step-logs; only one repeat per amplitude is shipped, so these stand in for
repeats) and says, for J, b and the delay, whether each set's 95% interval contains the other
sets' estimates, or whether that set's report flags the parameter's logs as disagreeing.

Run:  python benchmarks/fit_amplitude_sets.py [--no-deadband]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from sea_opt.identify import FitSettings, fit  # noqa: E402
from sea_opt.logs import load_logs  # noqa: E402

LOGS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sea-step-logs"
COLUMNS = {"t": "time", "F_m_cmd": "torque_in", "F_l": "torque_sea"}
SETS = {"A": ("2", "4", "6"), "B": ("2.5", "4.5", "5"), "C": ("3", "3.5", "7")}
NAMES = ("m_m", "b_m", "delay_s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--no-deadband", action="store_true", help="fit without the deadband")
    args = ap.parse_args()
    settings = FitSettings(k_s=2155.4, units="rotary", deadband=not args.no_deadband)
    out = {}
    for name, amplitudes in SETS.items():
        paths = [sorted(LOGS.glob(f"sr_sea-{a}-1-*.csv"))[0] for a in amplitudes]
        r = fit(load_logs(paths, COLUMNS, reference="torque_ati"), (), settings)
        out[name] = {n: (r.parameters[n].value, r.parameters[n].ci95,
                         r.consistency["parameters"].get(n, {}).get("agree")) for n in NAMES}
        print(name, amplitudes, {n: (v[0], v[1]) for n, v in out[name].items()},
              "ringing:", r.consistency["ringing"].get("verdict"), flush=True)
    for n in NAMES:
        for k, (_value, ci, agree) in ((k, out[k][n]) for k in out):
            others = [out[o][n][0] for o in out if o != k and out[o][n][0] is not None]
            covers = ci is not None and all(ci[0] <= x <= ci[1] for x in others)
            print(f"{n:8s} set {k}: {'covers the others' if covers else 'does not cover'}"
                  f"{'; flagged: logs disagree' if agree is False else ''}")


if __name__ == "__main__":
    main()
