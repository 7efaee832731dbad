"""Bulk evaluation of lumped candidates: the closed-form metrics over a batch, and the CSV job
behind `sea-opt evaluate`.

The kernel `candidate_metrics` is written for one candidate; `evaluate_arrays` vmaps it once and
runs fixed-size chunks so memory stays bounded and one compiled program serves every chunk.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import jax
import numpy as np

from . import model
from ._types import TWO_PI, Array
from .batching import chunked_map
from .design import EFFECTIVE_STIFFNESS
from .errors import UserError
from .hardware import Plant
from .io import atomic_file, csv_text, format_floats, parse_float_cells, read_csv_columns
from .progress import Progress

INPUT_COLUMNS = ("m_m", "b_m", "k_s", "K_p", "K_d", "F_sat", "V_sat")
"""CSV columns of a lumped candidate: kg, N s/m, N/m, -, s, N, m/s."""

OUTPUT_COLUMNS = ("omega_n", "omega_c", "Omega", "B", "B_emf", "Gamma", "zeta_c", "lfb_hz",
                  "cl_bandwidth_hz", "cl_peak", "impedance_max_N_per_m", "stiction_error_N")
"""Metric columns `sea-opt evaluate` appends: rad/s, rad/s, -, -, -, -, -, Hz, Hz, -, N/m, N."""

UNIT_NAMED = {
    "linear": {"m_m": "m_m_kg", "b_m": "b_m_N_s_per_m", "k_s": "k_s_N_per_m", "K_p": "K_p",
               "K_d": "K_d_s", "F_sat": "F_sat_N", "V_sat": "V_sat_m_per_s"},
    "rotary": {"m_m": "m_m_kg_m2", "b_m": "b_m_N_m_s_per_rad", "k_s": "k_s_N_m_per_rad",
               "K_p": "K_p", "K_d": "K_d_s", "F_sat": "F_sat_N_m", "V_sat": "V_sat_rad_per_s"},
}
"""The same inputs under unit-named columns (pareto.csv's, sea_opt.design's keys)."""

ROTARY_OUTPUT_NAMES = {"impedance_max_N_per_m": "impedance_max_N_m_per_rad",
                       "stiction_error_N": "stiction_error_N_m"}

DEFAULT_CHUNK = 1 << 18

PRECISIONS = {"float64": np.float64, "float32": np.float32}


def candidate_metrics(m_m: Array, b_m: Array, k_s: Array, K_p: Array, K_d: Array,
                      F_sat: Array, V_sat: Array, force_required: Array, stiction_force: Array,
                      impedance_band: Array) -> dict[str, Array]:
    """Metric columns (see OUTPUT_COLUMNS) and a status bit mask for one candidate.

    Units: SI inputs; impedance_band [rad/s]; outputs as in OUTPUT_COLUMNS.
    """
    plant = Plant(m_m=m_m, b_m=b_m, k_s=k_s, F_sat=F_sat, V_sat=V_sat)
    gains = model.Gains(K_p=K_p, K_d=K_d)
    req = model.Requirements(force_required=force_required, stiction_force=stiction_force,
                             impedance_band=impedance_band)
    m = model.metrics(plant, gains, req)
    g = m.groups
    return {
        "omega_n": g.omega_n,
        "omega_c": g.omega_c,
        "Omega": g.Omega,
        "B": g.B,
        "B_emf": g.B_emf,
        "Gamma": g.Gamma,
        "zeta_c": g.zeta_c,
        "lfb_hz": m.lfb / TWO_PI,
        "cl_bandwidth_hz": m.cl_bandwidth / TWO_PI,
        "cl_peak": m.cl_peak,
        "impedance_max_N_per_m": m.impedance_max,
        "stiction_error_N": m.stiction_error,
        "status": model.status_flags(plant, gains, m),
    }


_batched = jax.jit(jax.vmap(candidate_metrics, in_axes=(0,) * 7 + (None,) * 3))


@dataclass(frozen=True)
class EvaluationSettings:
    """force_required [N], stiction_force [N], impedance_band_hz [Hz], precision, chunk size."""

    force_required: float
    stiction_force: float
    impedance_band_hz: float
    precision: str = "float64"
    chunk_size: int = DEFAULT_CHUNK

    def __post_init__(self) -> None:
        checks = (("force_required", self.force_required > 0, "a positive force in N"),
                  ("stiction_force", self.stiction_force >= 0, "a non-negative force in N"),
                  ("impedance_band_hz", self.impedance_band_hz >= 0, "a non-negative frequency"))
        for name, ok, expected in checks:
            value = getattr(self, name)
            if not (np.isfinite(value) and ok):
                raise UserError(f"{name} must be {expected}, got {value!r}")
        if self.precision not in PRECISIONS:
            raise UserError(f"precision must be one of {sorted(PRECISIONS)}, "
                            f"got {self.precision!r}")
        if self.chunk_size < 1:
            raise UserError(f"chunk_size must be at least 1, got {self.chunk_size}")


def evaluate_arrays(columns: Mapping[str, np.ndarray],
                    settings: EvaluationSettings) -> dict[str, np.ndarray]:
    """Evaluate every candidate; `columns` holds the INPUT_COLUMNS as 1-d arrays of equal length.

    Returns OUTPUT_COLUMNS and 'status' (int32 bit mask, see `model.describe_status`).
    Chunks are sharded over all JAX devices (see `sea_opt.batching`).
    float64 needs `jax.config.update("jax_enable_x64", True)`; without it the arithmetic is
    float32 whatever the request, and a UserError says so.
    """
    dtype = PRECISIONS[settings.precision]
    if dtype is np.float64 and not jax.config.jax_enable_x64:
        raise UserError("precision float64 needs jax_enable_x64; "
                        "call jax.config.update('jax_enable_x64', True) first")
    with np.errstate(over="ignore", under="ignore"):  # out-of-range values: flagged per row
        inputs = [np.asarray(columns[c], dtype=dtype) for c in INPUT_COLUMNS]
    static = (dtype(settings.force_required), dtype(settings.stiction_force),
              dtype(settings.impedance_band_hz * TWO_PI))
    return chunked_map(_batched, inputs, settings.chunk_size, static=static)


def status_strings(flags: np.ndarray) -> np.ndarray:
    """Status text per row: 'ok' or the reasons (computed once per distinct bit mask)."""
    uniques, inverse = np.unique(flags, return_inverse=True)
    texts = np.array([model.describe_status(int(u)) for u in uniques], dtype=object)
    return texts[inverse]


def evaluate_csv(in_path: str | os.PathLike, out_path: str | os.PathLike,
                 settings: EvaluationSettings, quiet: bool = True) -> dict[str, int]:
    """The `sea-opt evaluate` job: read candidates, evaluate, write every input column then the
    metrics and status. Streams in chunks of `settings.chunk_size` rows, so memory is bounded
    by the input's text plus one chunk. Returns counts {'rows', 'ok', 'flagged'}. Errors are
    UserError and leave no output file. quiet=False: progress on stderr (sea_opt.progress).
    """
    table = read_csv_columns(in_path)
    header = table.header
    source, rotary = input_columns(header, in_path)
    names = [ROTARY_OUTPUT_NAMES.get(c, c) if rotary else c for c in (*OUTPUT_COLUMNS,
                                                                      "status")]
    # A pareto.csv (unit-named inputs) carries its own metric columns: the evaluated ones go
    # beside them, named evaluated_<name>, so the two can be compared.
    if source["m_m"] != "m_m":
        names = [f"evaluated_{c}" if c in header else c for c in names]
    clash = [c for c in names if c in header]
    if clash:
        raise UserError(f"{in_path}: input already has output column(s) {', '.join(clash)}")
    n_ok = 0
    with atomic_file(out_path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh, \
            Progress("evaluate", total=table.n_rows, unit="candidates", quiet=quiet) as bar:
        fh.write(csv_text([[h] for h in (*header, *names)]))  # header row
        for start in range(0, table.n_rows, settings.chunk_size):
            stop = start + settings.chunk_size
            cells = {h: table.cells(h, start, stop) for h in header}
            n_ok += _evaluate_chunk(cells, header, source, settings, fh)
            bar.update(min(stop, table.n_rows) - start)
    return {"rows": table.n_rows, "ok": n_ok, "flagged": table.n_rows - n_ok}


def input_columns(header: list[str], path) -> tuple[dict[str, str], bool]:
    """Which column holds each input (INPUT_COLUMNS, or their unit-named forms, linear or
    rotary: a pareto.csv reads as is, its plant stiffness from `EFFECTIVE_STIFFNESS`) and
    whether the units are rotary."""
    for kind in ("plain", "linear", "rotary"):
        cols = dict(zip(INPUT_COLUMNS, INPUT_COLUMNS, strict=True)) if kind == "plain" \
            else UNIT_NAMED[kind]
        if all(c in header for c in cols.values()):
            if kind != "plain" and EFFECTIVE_STIFFNESS[kind] in header:
                cols = {**cols, "k_s": EFFECTIVE_STIFFNESS[kind]}
            return cols, kind == "rotary"
    missing = [c for c in INPUT_COLUMNS if c not in header]
    raise UserError(f"{path}: missing column(s) {', '.join(map(repr, missing))} "
                    f"(or the unit-named {', '.join(UNIT_NAMED['linear'].values())}, or "
                    f"rotary {', '.join(UNIT_NAMED['rotary'].values())}; columns present: "
                    f"{', '.join(header)})")


def _evaluate_chunk(cells: dict[str, list[str]], header: list[str], source: dict[str, str],
                    settings: EvaluationSettings, fh) -> int:
    """Evaluate and write one chunk of rows (input c read from column source[c]); returns
    how many are ok."""
    values, unparsable = {}, {}
    cells = {**cells, **{c: cells[source[c]] for c in INPUT_COLUMNS}}
    for c in INPUT_COLUMNS:
        values[c], unparsable[c] = parse_float_cells(cells[c])
    result = evaluate_arrays(values, settings)
    flags = result.pop("status")
    status = status_strings(flags)
    for c in INPUT_COLUMNS:
        # A cell that is not a number at all is named with its text.
        for i in np.flatnonzero(unparsable[c]):
            status[i] = f"{status[i]}; {source[c]} is not a number ({cells[c][i].strip()!r})"
    _name_range_errors(values, settings.precision, flags, status)
    ok = flags == 0
    out_columns = [cells[h] for h in header]
    for c in OUTPUT_COLUMNS:
        out_columns.append(format_floats(result[c], ok | _group_ok(c, flags)))
    out_columns.append(status.tolist())
    fh.write(csv_text(out_columns))
    return int(ok.sum())


def _name_range_errors(values: dict[str, np.ndarray], precision: str, flags: np.ndarray,
                      status: np.ndarray) -> None:
    """Rows with an input the precision cannot hold (|x| above its largest number, or a
    non-zero |x| below its smallest) say so instead of 'invalid'; flags are set for them."""
    info = np.finfo(PRECISIONS[precision])
    bad_rows: dict[int, list[str]] = {}
    for c in INPUT_COLUMNS:
        v = values[c]
        with np.errstate(invalid="ignore"):
            out = np.isfinite(v) & ((np.abs(v) > info.max)
                                    | ((v != 0) & (np.abs(v) < info.smallest_subnormal)))
        for i in np.flatnonzero(out):
            bad_rows.setdefault(int(i), []).append(f"{c} = {float(v[i]):g}")
    for i, named in bad_rows.items():
        flags[i] |= 1 << INPUT_COLUMNS.index(named[0].split(" ")[0])
        status[i] = (f"{', '.join(named)} outside the {precision} range "
                     f"(|x| <= {float(info.max):.3g}); use --precision float64")


_GROUP_COLUMNS = ("omega_n", "omega_c", "Omega", "B", "B_emf", "Gamma", "zeta_c")


def _group_ok(column: str, flags: np.ndarray) -> np.ndarray:
    """Groups stay meaningful for an unstable loop (they say why); other metrics do not."""
    if column in _GROUP_COLUMNS:
        return flags == model.STATUS_UNSTABLE
    return np.zeros(flags.shape, dtype=bool)
