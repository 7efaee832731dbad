"""report.html: the page around the data of sea_opt.report.data, with the plotting library
(plotly.js from the `plotly` Python package) gzip-compressed and inlined, so the file opens
from disk with no network."""

from __future__ import annotations

import base64
import functools
import gzip
import html
import json
import os
import threading
from importlib import resources
from pathlib import Path

from ..errors import UserError
from ..output_paths import record_in_results_folder
from . import data

REPORT_FILE = "report.html"
_SIGNATURE = '<title>sea-opt report: '
"""Near the top of every page written here: an existing file without it is not replaced."""


def pack(raw: bytes) -> str:
    """gzip (mtime 0: the same bytes every time) then base64: how the page carries its data
    and plotly.js (a third to a quarter of the size; the browser unpacks it)."""
    return base64.b64encode(gzip.compress(raw, compresslevel=6, mtime=0)).decode()


def unpack(text: str) -> bytes:
    """The inverse of `pack`."""
    return gzip.decompress(base64.b64decode(text))


@functools.cache
def _plotly_packed() -> str:
    """plotly.min.js, gzip (mtime 0: same bytes every time) then base64."""
    try:
        import plotly
    except ImportError:
        raise UserError("the study report needs the 'plotly' package (pip install plotly)") \
            from None
    js = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    return pack(js.read_bytes())


_packing: list[threading.Thread] = []


def prepare() -> None:
    """Start packing plotly.js in a background thread (zlib works outside the GIL, so it
    overlaps the figures drawn meanwhile); `render` waits for it. Returns at once."""
    if _packing or _plotly_packed.cache_info().currsize:
        return
    th = threading.Thread(target=_quiet_pack, name="sea-opt-plotly-pack", daemon=True)
    th.start()
    _packing.append(th)


def _quiet_pack() -> None:
    try:
        _plotly_packed()
    except UserError:  # plotly missing: `render` raises it where it is needed
        pass


def _asset(name: str) -> str:
    return resources.files(__package__).joinpath(name).read_text(encoding="utf-8")


def render(d: dict) -> str:
    """The whole page as text."""
    payload = pack(json.dumps(d, separators=(",", ":"), allow_nan=False).encode())
    title = html.escape(f"sea-opt report: {d['study']}")
    while _packing:
        _packing.pop().join()
    td = ("<div id='verdict'></div><div id='rollouts' class='grid4'>"
          + "".join(f"<div id='roll-{n}' class='curve'></div>"
                    for n in ("step", "sine", "impedance", "stiction")) + "</div>")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>{_asset("report.css")}</style></head>
<body>
<header><h1>{title}</h1><p class="desc">{html.escape(d['description'])}</p>
<p id="headline">{html.escape(d['headline'])}</p></header>
<div class="layout">
<aside><h2>Filters</h2><p class="hint">Drag to narrow every view. Objectives: a range.
Constraint margins g (g ≤ 0 meets the requirement): an upper limit, so moving it left asks
for headroom. A point with no value for an active filter (a rollout objective or margin
off the front, the infeasible sample under a margin filter) is hidden.</p>
<button id="reset">reset filters</button><div id="filters"></div></aside>
<main>
<p id="count">loading…</p>
<section><h2>Objectives, pairwise</h2><p class="hint">Large circles (dark outline): the
Pareto front of pareto.csv, coloured by (motor, transmission), hover for parts, gains and
metrics, click for details. Small coloured dots: feasible designs (same colours; the feasible
set when the sweep kept it, else those of the plot sample); grey: infeasible designs of the
plot sample, faded behind (the axes span the front and the feasible designs). ★ selected,
◇ pinned; red dashed: the requirement on that objective.</p>
<div id="pairs" class="grid3"></div></section>
<section><h2>Design details</h2>
<div class="buttons"><button id="pin" disabled>pin selected for comparison</button>
<button id="unpin">unpin</button>
<button id="export" disabled>download design file (sea-opt simulate --design)</button></div>
<div class="side"><div><h3>selected</h3><div id="detail-selected"></div></div>
<div><h3>pinned</h3><div id="detail-pinned"></div></div>
<div><h3>design file of the selected design</h3><pre id="design-toml"></pre></div></div>
<div class="grid4"><div id="bode-mag" class="curve"></div><div id="bode-phase" class="curve"></div>
<div id="impedance" class="curve"></div><div id="lfb" class="curve"></div></div>
{td}</section>
<section><h2>k_s intervals</h2><div id="intervals"></div></section>
</main></div>
<script type="application/octet-stream" id="report-data">{payload}</script>
<script type="application/octet-stream" id="plotly-gz">{_plotly_packed()}</script>
<script>{_asset("report.js")}</script>
</body></html>
"""


def build(folder: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """Write `out` (default <folder>/report.html) from a design-sweep results folder;
    written to a temporary name and renamed, so a failed build leaves no partial file."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder}: no such results folder")
    target = Path(out) if out is not None else folder / REPORT_FILE
    if target.is_dir() or (target.exists() and not target.is_file()):
        raise UserError(f"{target}: exists and is not a regular file; choose another --out")
    if target.exists():
        with target.open("rb") as fh:
            head = fh.read(len(_SIGNATURE) + 64)
        if _SIGNATURE.encode() not in head:
            raise UserError(f"{target}: exists and was not written by sea-opt report; remove "
                            "it or choose another --out")
    text = render(data.load(folder))
    tmp = target.with_name(f".{target.name}.tmp{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    if target.parent.resolve() == folder.resolve():  # listed in the folder's marker, so a
        record_in_results_folder(folder, target.name)  # later run may replace the folder
    return target
