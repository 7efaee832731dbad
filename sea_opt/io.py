"""File input and output: CSV reading with errors that name the place, atomic writes.

Nothing sea-opt writes is ever half-written: files and result folders are written under a
temporary name beside the target and renamed into place only when complete
(`atomic_file`, `atomic_directory`; the rules on output paths are in sea_opt.output_paths).
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import UserError
from .output_paths import atomic_directory, atomic_file  # noqa: F401  (re-exported)


def read_csv_table(path: str | os.PathLike) -> tuple[list[str], list[list[str]]]:
    """Read a CSV with a header row into (header, rows of strings). Errors name file and row."""
    p = Path(path)
    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            try:
                header = next(reader)
            except StopIteration:
                raise UserError(f"{p}: file is empty (expected a header row)") from None
            header = [h.strip() for h in header]
            rows = list(reader)
    except FileNotFoundError:
        raise UserError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{p}: is a folder, expected a CSV file") from None
    except UnicodeDecodeError as exc:
        raise UserError(f"{p}: not a UTF-8 text file ({exc.reason})") from None
    except csv.Error as exc:
        raise UserError(f"{p}: not a readable CSV file ({exc})") from None
    except PermissionError:
        raise UserError(f"{p}: permission denied") from None
    if not any(header):
        raise UserError(f"{p}: header row is empty")
    seen = set()
    for name in header:
        if name in seen:
            raise UserError(f"{p}: column {name!r} appears twice in the header")
        seen.add(name)
    rows = [r for r in rows if r]  # blank lines carry nothing
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise UserError(f"{p}: row {i + 2} has {len(r)} fields, the header has {len(header)}")
    return header, rows


def parse_float_column(path: str | os.PathLike, header: Sequence[str], rows: list[list[str]],
                       name: str, *, allow_bad: bool) -> tuple[np.ndarray, np.ndarray]:
    """Column `name` as float64 and a mask of cells that did not parse.

    With allow_bad=False an unparsable cell is a UserError naming file, row (1-based, counting
    the header as row 1) and column. With allow_bad=True it becomes NaN and is marked.
    """
    if name not in header:
        raise UserError(f"{path}: missing column {name!r} (columns present: {', '.join(header)})")
    j = list(header).index(name)
    out = np.empty(len(rows), dtype=np.float64)
    bad = np.zeros(len(rows), dtype=bool)
    for i, r in enumerate(rows):
        cell = r[j].strip()
        try:
            out[i] = float(cell)
        except ValueError:
            if not allow_bad:
                raise UserError(
                    f"{path}: row {i + 2}, column {name!r}: expected a number, got {cell!r}"
                ) from None
            out[i] = math.nan
            bad[i] = True
    return out, bad


def format_float(x: float) -> str:
    """Shortest text that reads back to the same float64; '' for a non-finite value."""
    return repr(float(x)) if math.isfinite(x) else ""


def format_floats(values: np.ndarray, keep: np.ndarray | None = None) -> list[str]:
    """Shortest round-trip text for each value in its own dtype (float32 or float64).

    '' where the value is non-finite or `keep` is False. Deterministic for the same input.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    values = np.asarray(values)
    blank = ~np.isfinite(values)
    if keep is not None:
        blank |= ~keep
    text = pc.cast(pa.array(np.where(blank, 0, values)), pa.string())
    text = pc.if_else(pa.array(blank), "", text)
    return text.to_pylist()


def _quote(cell: str) -> str:
    return '"' + cell.replace('"', '""') + '"'


_SPECIAL = re.compile(r'[,"\r\n]')


def _needs_quotes(cell: str) -> bool:
    """As the csv module's minimal quoting: a delimiter, quote or line break inside."""
    return _SPECIAL.search(cell) is not None


def csv_text(columns: Sequence[Sequence[str]]) -> str:
    """Rows of CSV text ('\\n' ends; quotes only where the csv module's minimal quoting would)."""
    quoted = []
    for col in columns:
        col = list(col)
        if _SPECIAL.search("\x00".join(col)):  # one scan per column; quote cell by cell if needed
            col = [_quote(c) if _needs_quotes(c) else c for c in col]
        quoted.append(col)
    lengths = {len(c) for c in quoted}
    if len(lengths) > 1:
        raise ValueError(f"csv_text: columns differ in length {sorted(lengths)}")
    if not quoted or not quoted[0]:
        return ""
    return "\n".join(map(",".join, zip(*quoted, strict=True))) + "\n"


def write_csv(path: str | os.PathLike, header: Sequence[str],
              columns: Sequence[Sequence[str]]) -> None:
    """Write string columns atomically as CSV."""
    with atomic_file(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        fh.write(csv_text([[h] for h in header]))  # one row: the header
        fh.write(csv_text(columns))


class TextColumns:
    """Cell texts of a CSV, by column, sliced into Python lists on demand (bounded memory)."""

    def __init__(self, header: list[str], columns: dict, n_rows: int):
        self.header = header
        self._columns = columns
        self.n_rows = n_rows

    def cells(self, name: str, start: int = 0, stop: int | None = None) -> list[str]:
        stop = self.n_rows if stop is None else min(stop, self.n_rows)
        col = self._columns[name]
        if isinstance(col, list):
            return col[start:stop]
        return col.slice(start, stop - start).to_pylist()


def read_csv_columns(path: str | os.PathLike) -> TextColumns:
    """Read a CSV with a header row, keeping every cell as its text, unchanged; fast.

    Any file the fast (Arrow) reader rejects is read again by `read_csv_table`, whose error
    names the file and row.
    """
    import pyarrow as pa
    import pyarrow.csv as pcsv

    p = Path(path)
    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:
            first = next(csv.reader(fh), None)
    except (OSError, UnicodeDecodeError, csv.Error):
        first = None
    if first is not None and any(h.strip() for h in first):
        header = [h.strip() for h in first]
        names = [f"c{i}" for i in range(len(header))]
        if len(set(header)) == len(header):
            try:
                table = pcsv.read_csv(
                    p,
                    read_options=pcsv.ReadOptions(skip_rows=1, column_names=names),
                    parse_options=pcsv.ParseOptions(newlines_in_values=True),
                    convert_options=pcsv.ConvertOptions(
                        column_types={n: pa.string() for n in names},
                        strings_can_be_null=False, quoted_strings_can_be_null=False))
                cols = {h: table.column(n) for h, n in zip(header, names, strict=True)}
                return TextColumns(header, cols, table.num_rows)
            except (pa.ArrowInvalid, pa.ArrowException):
                pass
    header, rows = read_csv_table(p)
    return TextColumns(header, {h: [r[j] for r in rows] for j, h in enumerate(header)}, len(rows))


def parse_float_cells(cells: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Cells as float64 and a mask of cells that are not numbers (those become NaN)."""
    try:
        return np.array(cells, dtype=np.float64), np.zeros(len(cells), dtype=bool)
    except ValueError:
        pass
    out = np.empty(len(cells), dtype=np.float64)
    bad = np.zeros(len(cells), dtype=bool)
    for i, cell in enumerate(cells):
        try:
            out[i] = float(cell)
        except ValueError:
            out[i], bad[i] = math.nan, True
    return out, bad
