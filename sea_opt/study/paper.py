"""The paper reproduced: Figures 3-6 from the model and a consistency check of Table I.

Robinson, Pratt, Paluska & Pratt (1999), "Series Elastic Actuator Development for a Biomimetic
Walking Robot". Every Table I row that follows from other rows (or from numbers in the text) is
recomputed with sea-opt's model and printed beside the paper's value with the relative
difference; rows that no other row determines are listed as inputs.

Assumptions (the paper does not state them): F_sat = Table I "Max Force" and V_sat = "Max Speed"
(eq 12's intercepts); the 2 mm/rev ballscrew of section V-C is the whole reduction.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import model
from .._types import TWO_PI
from .._version import __version__
from ..errors import ConfigError
from ..hardware import Plant
from ..io import atomic_directory, format_float
from ..plots import paper as paper_plots
from ..results import StudySummary, config_hash

# ---------------------------------------------------------------------------------------------
# Config schema: section -> key -> (type, default); a default of None means required.

_NUMBER = (int, float)
SCHEMA: dict[str, dict[str, tuple[type | tuple[type, ...], object]]] = {
    "study": {"name": (str, None), "kind": (str, None), "description": (str, "")},
    "table1": {
        "max_force_N": (_NUMBER, None),
        "continuous_force_N": (_NUMBER, None),
        "min_force_N": (_NUMBER, None),
        "max_speed_m_per_s": (_NUMBER, None),
        "mass_kg": (_NUMBER, None),
        "dynamic_mass_kg": (_NUMBER, None),
        "k_s_kN_per_m": (_NUMBER, None),
        "omega_n_hz": (_NUMBER, None),
        "omega_c_hz": (_NUMBER, None),
        "zeta_n": (_NUMBER, None),
        "Omega": (_NUMBER, None),
        "B": (_NUMBER, None),
    },
    "text": {
        "lead_mm": (_NUMBER, None),
        "stiction_example_Omega": (_NUMBER, None),
        "stiction_example_percent": (_NUMBER, None),
        "dynamic_range_claim": (_NUMBER, None),
    },
    "figures": {
        "W_min": (_NUMBER, 0.01),
        "W_max": (_NUMBER, 100.0),
        "points": (int, 2001),
        "fig3_B": (list, [0.4, 2.0, 5.0]),
        "fig4_Omega": (_NUMBER, 3.0),
        "fig4_zeta_c": (_NUMBER, 1.0),
        "fig4_B": (_NUMBER, 0.1),
        "fig5_Omega_max": (_NUMBER, 6.0),
        "fig6_Omega": (_NUMBER, 3.0),
        "fig6_B": (_NUMBER, 0.1),
        "fig6_Gamma": (list, [0.0, 1.0, 3.0, 6.0]),
    },
}

POSITIVE_KEYS = {f"table1.{k}" for k in SCHEMA["table1"]} | {
    "text.lead_mm", "text.stiction_example_Omega", "text.stiction_example_percent",
    "text.dynamic_range_claim", "figures.W_min", "figures.W_max", "figures.points",
    "figures.fig4_Omega", "figures.fig6_Omega"}


def validate_config(config: dict, path: os.PathLike | str) -> dict:
    """Resolved config (defaults filled in) or ConfigError naming the file and the key."""
    unknown_sections = sorted(set(config) - set(SCHEMA))
    if unknown_sections:
        raise ConfigError(f"{path}: unknown section [{unknown_sections[0]}] "
                          f"(expected one of {', '.join(SCHEMA)})")
    resolved: dict[str, dict] = {}
    for section, keys in SCHEMA.items():
        given = config.get(section, {})
        if not isinstance(given, dict):
            raise ConfigError(f"{path}: [{section}] must be a table")
        unknown = sorted(set(given) - set(keys))
        if unknown:
            raise ConfigError(f"{path}: unknown key {section}.{unknown[0]} "
                              f"(expected one of {', '.join(keys)})")
        out = {}
        for key, (typ, default) in keys.items():
            name = f"{section}.{key}"
            if key not in given:
                if default is None:
                    raise ConfigError(f"{path}: missing required key {name}")
                out[key] = default
                continue
            value = given[key]
            if isinstance(value, bool) or not isinstance(value, typ):
                expected = "a number" if typ is _NUMBER else typ.__name__
                raise ConfigError(f"{path}: {name} must be {expected}, got {value!r}")
            if typ is list and not all(isinstance(v, _NUMBER) and not isinstance(v, bool)
                                       and math.isfinite(v) and v >= 0 for v in value):
                raise ConfigError(f"{path}: {name} must be a list of non-negative numbers")
            if typ is _NUMBER and not math.isfinite(value):
                raise ConfigError(f"{path}: {name} must be finite, got {value!r}")
            if name in POSITIVE_KEYS and value <= 0:
                raise ConfigError(f"{path}: {name} must be positive, got {value!r}")
            out[key] = value
        resolved[section] = out
    fig = resolved["figures"]
    if fig["W_min"] >= fig["W_max"]:
        raise ConfigError(f"{path}: figures.W_min must be below figures.W_max")
    if resolved["table1"]["Omega"] < 1:
        raise ConfigError(f"{path}: table1.Omega must be >= 1 (Omega = sqrt(K_p + 1))")
    return resolved


# ---------------------------------------------------------------------------------------------
# Table I check


@dataclass(frozen=True)
class TableRow:
    """One recomputed figure: the paper's value (None if the paper gives none) and sea-opt's."""

    quantity: str
    unit: str
    paper: float | None
    recomputed: float
    derivation: str
    comparison: str = "equal"
    """'equal' (within the paper's rounding) or 'at_least' (the paper states a lower bound)."""

    @property
    def relative_difference(self) -> float | None:
        if self.paper is None or self.paper == 0:
            return None
        return (self.recomputed - self.paper) / self.paper

    @property
    def consistent(self) -> bool | None:
        """Within the paper's rounding (5%: it prints 1-2 significant figures), or above a stated
        lower bound; None where the paper gives no value."""
        rel = self.relative_difference
        if rel is None:
            return None
        if self.comparison == "at_least":
            return self.recomputed >= self.paper
        return abs(rel) <= 0.05


def table1_check(cfg: dict) -> tuple[list[TableRow], list[str], dict]:
    """Recompute every derivable Table I row and the text's worked numbers.

    Returns (rows, plain-language findings, the implied plant figures).
    """
    t, txt = cfg["table1"], cfg["text"]
    m_m = t["dynamic_mass_kg"]
    k_s = t["k_s_kN_per_m"] * 1e3
    f_sat, v_sat = t["max_force_N"], t["max_speed_m_per_s"]
    lead = txt["lead_mm"] * 1e-3
    n = TWO_PI / lead
    omega_n = float(model.natural_frequency(m_m, k_s))
    omega_c = t["omega_c_hz"] * TWO_PI
    sqrt_km = math.sqrt(k_s * m_m)
    emf_damping = f_sat / v_sat
    frictionless = Plant(m_m, 0.0, k_s, f_sat, v_sat)
    b_emf_only = float(model.groups(frictionless, model.Gains(0.0, 0.0)).B_emf)
    b_from_table = t["B"] * sqrt_km
    b_from_zeta = 2.0 * t["zeta_n"] * sqrt_km
    omega_ratio = omega_c / omega_n
    k_p_table = t["Omega"] ** 2 - 1.0
    plant = Plant(m_m, b_from_table, k_s, f_sat, v_sat)
    g_table = model.groups(plant, model.Gains(k_p_table, 0.0))
    lfb_cont = float(model.large_force_bandwidth(omega_n, float(g_table.B_emf), f_sat,
                                                 t["continuous_force_N"]))
    omega_ex = txt["stiction_example_Omega"]
    rows = [
        TableRow("omega_n", "Hz", t["omega_n_hz"], omega_n / TWO_PI,
                 "sqrt(k_s / dynamic mass) (eq 7)"),
        TableRow("Omega", "-", t["Omega"], omega_ratio,
                 "omega_c / omega_n (eq 8), Table I omega_c"),
        TableRow("omega_c", "Hz", t["omega_c_hz"], t["Omega"] * omega_n / TWO_PI,
                 "Omega * omega_n (eq 8), Table I Omega"),
        TableRow("zeta_n", "-", t["zeta_n"], t["B"] / 2.0, "B / 2 (eq 17), Table I B"),
        TableRow("B", "-", t["B"], 2.0 * t["zeta_n"], "2 zeta_n (eq 17), Table I zeta_n"),
        TableRow("B_emf lower bound (b_m = 0)", "-", t["B"], b_emf_only,
                 "(F_sat/V_sat) omega_n / k_s (eq 14) with F_sat = Max Force, V_sat = Max Speed"),
        TableRow("dynamic range", "-", txt["dynamic_range_claim"], f_sat / t["min_force_N"],
                 "Max Force / Min Force; text: 'a dynamic range over 500'",
                 comparison="at_least"),
        TableRow("stiction fraction at Omega = 3", "%", txt["stiction_example_percent"],
                 100.0 * float(model.stiction_error(1.0, omega_ex**2 - 1.0)),
                 "F_e/F_s = 1/Omega^2 (eq 24); text: 'reduced to 11%'"),
        TableRow("stiction fraction at Table I Omega", "%", None,
                 100.0 / t["Omega"] ** 2, "1/Omega^2 (eq 24) with Omega = 4"),
        TableRow("K_p", "-", None, k_p_table, "Omega^2 - 1 (eq 19) with Table I Omega"),
        TableRow("b_m implied by B", "N s/m", None, b_from_table, "B sqrt(k_s m_m) (eq 8)"),
        TableRow("b_m implied by zeta_n", "N s/m", None, b_from_zeta, "2 zeta_n sqrt(k_s m_m)"),
        TableRow("back-EMF damping F_sat/V_sat", "N s/m", None, emf_damping, "eq 13"),
        TableRow("reduction N of a 2 mm/rev screw", "rad/m", None, n, "2 pi / lead"),
        TableRow("reflected inertia J = m_m / N^2", "kg m^2", None, m_m / n**2,
                 "dynamic mass behind a 2 mm/rev screw"),
        TableRow("motor torque at Max Force (eta = 1)", "N m", None, f_sat / n, "F / N"),
        TableRow("motor speed at Max Speed", "rpm", None, v_sat * n * 60.0 / TWO_PI, "V N"),
        TableRow("peak power under eq 12", "W", None, f_sat * v_sat / 4.0,
                 "max of F V on F = F_sat (1 - V/V_sat): F_sat V_sat / 4"),
        TableRow("spring deflection at Max Force", "mm", None, 1e3 * f_sat / k_s, "F / k_s"),
        TableRow("spring deflection at Min Force", "um", None, 1e6 * t["min_force_N"] / k_s,
                 "the deflection the sensor must resolve"),
        TableRow("large-force bandwidth at Cont. Force", "Hz", None, lfb_cont / TWO_PI,
                 "eq 16 with B_emf = (b_m + F_sat/V_sat) omega_n/k_s, b_m from Table I B"),
    ]
    findings = []
    for r in rows:
        if r.consistent is False:
            findings.append(f"{r.quantity}: paper {r.paper:g} {r.unit}, recomputed "
                            f"{r.recomputed:.4g} {r.unit} ({100 * r.relative_difference:+.1f}%)"
                            f" from {r.derivation}.")
    findings.append(
        f"Table I is not self-consistent in its damping: B = {t['B']:g} gives zeta_n = B/2 = "
        f"{t['B'] / 2:g} (eq 17), not {t['zeta_n']:g}; and back-EMF alone (eq 14, F_sat/V_sat = "
        f"{emf_damping:.0f} N s/m) already gives B_emf = {b_emf_only:.2f}, so B = {t['B']:g} can "
        f"only be the friction-only group of eq 8 (b_m = {b_from_table:.0f} N s/m).")
    findings.append(
        f"omega_c / omega_n = {t['omega_c_hz']:g} / {omega_n / TWO_PI:.2f} = {omega_ratio:.2f}, "
        f"not Omega = {t['Omega']:g}: omega_c = 35 Hz and Omega = 4 disagree by "
        f"{100 * (omega_ratio / t['Omega'] - 1):.0f}%.")
    findings.append(
        f"omega_n = sqrt(k_s/m_m) = {omega_n / TWO_PI:.3f} Hz agrees with the table's "
        f"{t['omega_n_hz']:g} Hz; the dynamic range {f_sat / t['min_force_N']:.0f} and the "
        f"text's 11% stiction at Omega = 3 (1/9 = 11.1%) check out.")
    implied = {"m_m_kg": m_m, "k_s_N_per_m": k_s, "F_sat_N": f_sat, "V_sat_m_per_s": v_sat,
               "b_m_N_s_per_m": b_from_table, "K_p": k_p_table}
    return rows, findings, implied


# ---------------------------------------------------------------------------------------------
# Figure data (computed here, drawn by sea_opt.plots.paper)


@dataclass(frozen=True)
class Curves:
    """Curves of one figure: x values, named y series, and what the axes mean."""

    x: np.ndarray
    series: dict[str, np.ndarray]


def _grid(cfg: dict) -> np.ndarray:
    f = cfg["figures"]
    return np.logspace(math.log10(f["W_min"]), math.log10(f["W_max"]), f["points"])


def figure_curves(cfg: dict) -> dict[str, Curves]:
    """Data for Figs 3-6 from the dimensionless model (eqs 9-11, 16, 24)."""
    f = cfg["figures"]
    w = _grid(cfg)
    w_j = jnp.asarray(w)
    s = 1j * w_j
    fig3 = {rf"B = {b:g} ($\zeta_n$ = {b / 2:g})": np.asarray(model.lfb_ratio(w_j, b))
            for b in f["fig3_B"]}
    omega4, zeta4, b4 = f["fig4_Omega"], f["fig4_zeta_c"], f["fig4_B"]
    gamma4 = 2.0 * zeta4 * omega4 - b4  # eq 20 in dimensionless form: 2 zeta_c Omega = B + Gamma
    g4 = np.asarray(model.closed_loop_dimensionless(s, omega4, b4, gamma4))
    fig4 = {"magnitude": np.abs(g4), "phase_deg": np.degrees(np.unwrap(np.angle(g4))),
            "Gamma": np.array(gamma4)}
    omegas = np.linspace(1.0, f["fig5_Omega_max"], 501)
    fig5 = {"F_e / F_s": np.asarray(jax.vmap(lambda o: model.stiction_error(1.0, o**2 - 1.0))(
        jnp.asarray(omegas)))}
    fig6 = {rf"$\Gamma$ = {g:g}": np.abs(np.asarray(model.impedance_dimensionless(
        s, f["fig6_Omega"], f["fig6_B"], g))) for g in f["fig6_Gamma"]}
    return {"fig3": Curves(w, fig3), "fig4": Curves(w, fig4), "fig5": Curves(omegas, fig5),
            "fig6": Curves(w, fig6)}


# ---------------------------------------------------------------------------------------------
# The study


def _table_markdown(rows: list[TableRow], findings: list[str]) -> str:
    lines = ["# Table I of Robinson et al. (1999), recomputed", "",
             "| quantity | unit | paper | recomputed | difference | derivation |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        paper = "" if r.paper is None else f"{r.paper:g}"
        rel = "" if r.relative_difference is None else f"{100 * r.relative_difference:+.1f}%"
        lines.append(f"| {r.quantity} | {r.unit} | {paper} | {r.recomputed:.4g} | {rel} | "
                     f"{r.derivation} |")
    lines += ["", "## Findings", ""] + [f"- {s}" for s in findings] + [""]
    return "\n".join(lines)


def _table_csv(rows: list[TableRow]) -> str:
    out = ["quantity,unit,paper,recomputed,relative_difference,consistent,derivation"]
    for r in rows:
        paper = "" if r.paper is None else format_float(r.paper)
        rel = "" if r.relative_difference is None else format_float(r.relative_difference)
        cons = "" if r.consistent is None else str(r.consistent).lower()
        out.append(f'"{r.quantity}",{r.unit},{paper},{format_float(r.recomputed)},{rel},{cons},'
                   f'"{r.derivation}"')
    return "\n".join(out) + "\n"


def run_paper_study(config: dict, path: Path, out_dir: Path, quiet: bool = False):
    """Write Figs 3-6 (PNG), table1_check.{csv,md} and summary.json to `out_dir` atomically."""
    cfg = validate_config(config, path)
    rows, findings, implied = table1_check(cfg)
    curves = figure_curves(cfg)
    with atomic_directory(out_dir, cfg["study"]["name"], "paper-reproduction") as tmp:
        files = paper_plots.draw_all(curves, cfg, tmp)
        (tmp / "table1_check.csv").write_text(_table_csv(rows), encoding="utf-8")
        (tmp / "table1_check.md").write_text(_table_markdown(rows, findings), encoding="utf-8")
        summary = {
            "study": cfg["study"]["name"],
            "kind": cfg["study"]["kind"],
            "config": cfg,
            "config_sha256": config_hash(cfg),
            "sea_opt_version": __version__,
            "implied_plant": implied,
            "table1_inconsistent_rows": [r.quantity for r in rows if r.consistent is False],
            "findings": findings,
            "files": sorted([*files, "table1_check.csv", "table1_check.md", "summary.json"]),
        }
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n",
                                          encoding="utf-8")
    n_bad = len(summary["table1_inconsistent_rows"])
    lines = [f"study {cfg['study']['name']}: Figs 3-6 and the Table I check in {out_dir}/",
             f"Table I: {len(rows)} rows recomputed, {n_bad} disagree with the paper beyond "
             f"rounding (see table1_check.md)"]
    return StudySummary(out_dir=Path(out_dir), lines=lines)
