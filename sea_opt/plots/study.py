"""Figures of a design-sweep study. Everything drawn here was computed by sea_opt.sweep.

- pareto.png: the objectives of a deterministic sample of all candidates (infeasible faded
  grey behind, feasible light blue), the Pareto front (dark; with [refine] the merged front,
  its grid rows dark and its refined rows orange) and the chosen designs, named by motor /
  transmission / k_s; a pairwise matrix for 3-4 objectives. Axes span the feasible sample
  and the front (infeasible points beyond are cut off); each objective's requirement is a
  dashed line on every panel it appears in.
- ks_intervals.png: the paper's k_s interval per (motor, transmission) on a log axis, chosen
  designs marked, empty intervals labelled with what binds.
- bode.png: |G_cl|, its phase and |Z| of the chosen designs.
- lfb.png: the large-force capability F_l,max(f) of the chosen designs against F_req and f_o.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator  # noqa: E402

from ..objectives import OBJECTIVES  # noqa: E402
from ..report import page as report_page  # noqa: E402
from ..report.data import requirement  # noqa: E402
from . import draw_now  # noqa: E402

COLORS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def _label(name: str, rotary: bool) -> str:
    sense, unit, _ = OBJECTIVES[name]
    if rotary:
        unit = {"kg": "kg", "N/m": "N m/rad", "N": "N m"}.get(unit, unit)
    arrow = "lower is better" if sense == "min" else "higher is better"
    return f"{name.replace('_', ' ')} [{unit}]\n({arrow})"


def _natural(F: np.ndarray, names) -> np.ndarray:
    signs = np.array([1.0 if OBJECTIVES[n][0] == "min" else -1.0 for n in names])
    return F * signs


LOG_OBJECTIVES = ("impedance_max", "stiction_error", "dynamic_range")


_PLAIN = FuncFormatter(lambda v, _: f"{v:g}")
"""Tick text without mathtext (parsing $10^{n}$ for every tick is most of a log plot's cost)."""


def _log_ticks(axis) -> None:
    """Major ticks at decades (at most 6 labelled, plain text), unlabelled minor ticks at 2
    and 5: no overprint."""
    axis.set_major_locator(LogLocator(base=10, numticks=6))
    axis.set_major_formatter(_PLAIN)
    axis.set_minor_locator(LogLocator(base=10, subs=(0.2, 0.5), numticks=12))

    def minor(v, _):  # label 2 and 5 only where the axis spans less than 2 decades
        lo, hi = sorted(axis.get_view_interval())
        return f"{v:g}" if lo > 0 and hi / lo < 100 else ""

    axis.set_minor_formatter(FuncFormatter(minor))


def _limits(values: np.ndarray, log: bool) -> tuple[float, float] | None:
    """Axis limits spanning `values` with a 6 % margin (in log space on a log axis)."""
    v = values[np.isfinite(values) & ((values > 0) if log else True)]
    if v.size == 0:
        return None
    lo, hi = (np.log10(v.min()), np.log10(v.max())) if log else (v.min(), v.max())
    pad = 0.06 * (hi - lo) if hi > lo else (0.3 if log else max(abs(lo) * 0.1, 1e-12))
    lo, hi = lo - pad, hi + pad
    return (10 ** lo, 10 ** hi) if log else (lo, hi)


def pareto_figure(path: Path, names, sample_f, sample_ok, front_f, chosen, labels, rotary,
                  title: str, refined_f=None, requirements=None) -> None:
    """front_f: the front's grid designs; refined_f (with [refine]): its off-grid designs,
    drawn in another colour (both minimization form, like sample_f and chosen);
    requirements: objective name → requirement value (a dashed line), or None."""
    names = list(names)
    requirements = requirements or {}
    k = len(names)
    S, Fr, C = _natural(sample_f, names), _natural(front_f, names), _natural(chosen, names)
    R = None if refined_f is None else _natural(refined_f, names)
    pairs = [(0, 1)] if k == 2 else [(i, j) for i in range(k) for j in range(i + 1, k)]
    ncol = min(3, len(pairs))
    nrow = int(np.ceil(len(pairs) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.4 * ncol, 3.9 * nrow + 1.4), squeeze=False)
    ok = np.asarray(sample_ok, dtype=bool)
    span = np.concatenate([S[ok], Fr, C] + ([] if R is None else [R]), axis=0)
    for ax, (i, j) in zip(axes.ravel(), pairs, strict=False):
        bad = ~ok & np.all(np.isfinite(S[:, [i, j]]), axis=1)
        ax.scatter(S[bad, i], S[bad, j], s=3, c="0.82", alpha=0.35, lw=0,
                   label="infeasible (sample, faded)", rasterized=True, zorder=1)
        ax.scatter(S[ok, i], S[ok, j], s=4, c="#9ecae1", lw=0,
                   label="feasible (sample)", rasterized=True, zorder=2)
        if R is None:
            ax.scatter(Fr[:, i], Fr[:, j], s=10, c="#08306b", lw=0, label="Pareto front",
                       zorder=3)
        else:
            # Refined designs filled orange; grid designs as open navy circles over them, so
            # both stay visible where they interleave.
            ax.scatter(R[:, i], R[:, j], s=8, c="#f16913", lw=0, rasterized=True, zorder=3,
                       label=f"merged front: refined designs ({R.shape[0]})")
            ax.scatter(Fr[:, i], Fr[:, j], s=26, facecolors="none", edgecolors="#08306b",
                       lw=1.0, label=f"merged front: grid designs ({Fr.shape[0]})", zorder=3)
        for q, lab in enumerate(labels):
            ax.scatter(C[q, i], C[q, j], s=90, marker="*", c=COLORS[q % len(COLORS)],
                       edgecolors="k", lw=0.6, label=lab, zorder=5)
        for n, line in ((names[i], ax.axvline), (names[j], ax.axhline)):
            if requirements.get(n) is not None:
                line(requirements[n], color="#b2182b", ls="--", lw=1.1, zorder=4,
                     label="requirement" if (i, j) == pairs[0] else None)
        ax.set_xlabel(_label(names[i], rotary), fontsize=8)
        ax.set_ylabel(_label(names[j], rotary), fontsize=8)
        for axis, n, setlim in ((ax.xaxis, names[i], ax.set_xlim),
                                (ax.yaxis, names[j], ax.set_ylim)):
            log = n in LOG_OBJECTIVES
            if log:
                (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)("log")
                _log_ticks(axis)
            col = i if axis is ax.xaxis else j
            vals = span[:, col]
            if requirements.get(n) is not None:
                vals = np.append(vals, requirements[n])
            lim = _limits(vals, log)
            if lim is not None:
                setlim(*lim)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[len(pairs):]:
        ax.axis("off")
    handles, labs = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="lower center", ncol=min(3, len(labs)), fontsize=7,
               frameon=False)
    fig.suptitle(title, fontsize=10)
    # A fixed layout (no tight_layout pass: measuring every tick label is the slow part).
    fig.subplots_adjust(left=0.07, right=0.98, top=1 - 0.5 / fig.get_figheight(),
                        bottom=1.25 / fig.get_figheight(), wspace=0.3, hspace=0.42)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def intervals_figure(path: Path, rows: list[dict], k_grid: tuple[float, float], marks, rotary,
                     title: str, reference: float | None = None, n_empty: int = 0) -> None:
    """rows: one per bar, with label, k_min, k_max, empty, reason; marks: (bar, k, label)."""
    unit = "N m/rad" if rotary else "N/m"
    n = len(rows)
    if n == 0:
        rows = [{"label": "(none)", "empty": True, "k_min": k_grid[0], "k_max": k_grid[1],
                 "reason": f"all {n_empty} motor-transmission pairs have empty intervals"}]
        n = 1
    fig, ax = plt.subplots(figsize=(10.5, max(3.0, 0.32 * n + 2.6)))
    lo_all = [r["k_min"] for r in rows if np.isfinite(r["k_min"]) and r["k_min"] > 0]
    xmin = min([k_grid[0], *lo_all]) / 60
    xmax = max([k_grid[1], *[r["k_max"] for r in rows if np.isfinite(r["k_max"])]]) * 60
    ax.axvspan(k_grid[0], k_grid[1], color="0.93", zorder=0, label="swept k_s range")
    for y, r in enumerate(rows):
        if r["empty"]:
            ax.text(xmin * 1.1, y, "empty: " + r["reason"], va="center", fontsize=7,
                    color="#b2182b")
            continue
        lo = max(r["k_min"], xmin)
        hi = min(r["k_max"], xmax)
        ax.barh(y, hi - lo, left=lo, height=0.6, color="#4393c3", edgecolor="k", lw=0.4)
        ax.text(lo / 1.05, y, r["binding_lower"], va="center", ha="right", fontsize=6,
                color="0.3")
        ax.text(hi * 1.05, y, r["binding_upper"], va="center", ha="left", fontsize=6,
                color="0.3")
    for q, (bar, k, lab) in enumerate(marks):
        ax.scatter([k], [bar], marker="*", s=110, c=COLORS[q % len(COLORS)], edgecolors="k",
                   lw=0.6, zorder=5, label=lab)
    if reference is not None:
        ax.axvline(reference, color="k", ls="--", lw=1,
                   label=f"reference k_s = {reference:g} {unit}")
    ax.set_xscale("log")
    _log_ticks(ax.xaxis)
    ax.set_xlim(xmin, xmax)
    ax.set_yticks(range(n))
    ax.set_yticklabels([r["label"] for r in rows], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel(f"spring stiffness k_s [{unit}]  (bar: feasible interval; at each end the "
                  "requirement that binds it)" + (f"\n{n_empty} further pairs have an empty "
                                                  "interval (reasons in ks_intervals.csv)"
                                                  if n_empty else ""))
    ax.set_title(title, fontsize=10)
    fig.legend(*ax.get_legend_handles_labels(), fontsize=7, loc="lower center", ncol=2,
               frameon=False)
    ax.grid(True, axis="x", which="both", alpha=0.3)
    h = fig.get_figheight()  # fixed margins in inches: no tight_layout pass
    fig.subplots_adjust(left=0.31, right=0.98, top=1 - 0.45 / h, bottom=1.75 / h)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bode_figure(path: Path, freq_hz, gcl, z, labels, rotary, band_hz: float,
                phase_deg=None, impedance_max: float | None = None) -> None:
    """|G_cl| with the -3 dB line, its phase (when given) and |Z| with the impedance band and
    limit, one curve per chosen design (labels name it)."""
    unit = "N m/rad" if rotary else "N/m"
    n = 3 if phase_deg is not None else 2
    fig, axes = plt.subplots(1, n, figsize=(5.0 * n, 4.6))
    a1, a3 = axes[0], axes[-1]
    for q, lab in enumerate(labels):
        c = COLORS[q % len(COLORS)]
        a1.loglog(freq_hz, gcl[q], color=c, label=lab)
        if phase_deg is not None:
            axes[1].semilogx(freq_hz, phase_deg[q], color=c)
        a3.loglog(freq_hz, z[q], color=c)
    a1.axhline(1 / np.sqrt(2), color="0.5", ls=":", lw=0.8, label="-3 dB")
    a1.set(xlabel="frequency [Hz]", ylabel="|G_cl| = |F_l/F_d| [-]",
           title="closed-loop force response (eq 5)")
    if phase_deg is not None:
        axes[1].set(xlabel="frequency [Hz]", ylabel="phase of G_cl [deg]",
                    title="closed-loop phase (eq 5)")
        axes[1].set_yticks(np.arange(-180, 1, 30))
    a3.axvline(band_hz, color="0.5", ls="--", lw=0.8, label=f"impedance band {band_hz:g} Hz")
    if impedance_max is not None and np.isfinite(impedance_max):
        a3.axhline(impedance_max, color="#b2182b", ls="--", lw=1,
                   label=f"limit {impedance_max:g} {unit}")
    a3.set(xlabel="frequency [Hz]", ylabel=f"|Z| = |F_l/x_l| [{unit}]",
           title="output impedance (eq 6)")
    for a in axes:
        a.grid(True, which="both", alpha=0.3)
        a.tick_params(labelsize=7)
        _log_ticks(a.xaxis)
    for a in (a1, a3):
        _log_ticks(a.yaxis)
    h1, l1 = a1.get_legend_handles_labels()
    h3, l3 = a3.get_legend_handles_labels()
    fig.legend(h1 + h3, l1 + l3, loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.92, bottom=0.34, wspace=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def lfb_figure(path: Path, freq_hz, force, labels, f_req: float, f_o: float, rotary) -> None:
    unit = "N m" if rotary else "N"
    fig, ax = plt.subplots(figsize=(7.5, 5.4))
    for q, lab in enumerate(labels):
        ax.loglog(freq_hz, force[q], color=COLORS[q % len(COLORS)], label=lab)
    ax.axhline(f_req, color="#b2182b", ls="--", lw=1, label=f"F_req = {f_req:g} {unit}")
    if f_o > 0:
        ax.axvline(f_o, color="0.4", ls=":", lw=1, label=f"f_o = {f_o:g} Hz")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"max output force amplitude F_l,max [{unit}]")
    ax.set_title("large-force capability (eq 16 with back-EMF, eq 14)")
    ax.grid(True, which="both", alpha=0.3)
    _log_ticks(ax.xaxis)
    _log_ticks(ax.yaxis)
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7,
               frameon=False)
    fig.subplots_adjust(left=0.11, right=0.97, top=0.93, bottom=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def design_name(s, label: str, combo: int, k_s: float) -> str:
    """'knee: motor / transmission / k_s 3.16e+05 N/m': a legend entry that names the design."""
    c = s.space.combos[int(combo)]
    unit = "N m/rad" if s.rotary else "N/m"
    return f"{label}: {c.motor} / {c.transmission} / k_s {float(k_s):.3g} {unit}"


def design_names(s, chosen) -> list[str]:
    """`design_name` of each chosen design."""
    return [design_name(s, lab, chosen.combo[q], chosen.values[q, 0])
            for q, lab in enumerate(chosen.labels)]


def draw_all(out: Path, s, res, intervals, chosen, curves, front_f=None,
             refined_f=None, draw=draw_now) -> list[str]:
    """Every figure of a finished sweep into `out`; returns the file names. `chosen`: a
    sea_opt.study.chosen.ChosenDesigns; `front_f`: the front's grid designs (default: the sweep's
    front); `refined_f`: with [refine], the merged front's refined designs; `draw(figure
    function, *args)`: draws one figure (default: now; sea_opt.plots.drawing.Batch.add queues
    it for the drawing process)."""
    files = []
    report_page.prepare()  # report.html's plotly bundle packs while the figures draw
    labels = design_names(s, chosen)
    name = s.config["study"]["name"]
    verify_cfg = s.config.get("verify") if isinstance(s.config.get("verify"), dict) else None
    reqs = {n: requirement(n, s.config["requirements"], verify_cfg) for n in s.objectives}
    front_f = res.front_f if front_f is None else front_f
    if refined_f is None:
        size = f"front {res.front_index.size}"
    else:
        size = (f"merged front {front_f.shape[0] + refined_f.shape[0]} "
                f"({front_f.shape[0]} grid + {refined_f.shape[0]} refined)")
    draw(pareto_figure, out / "pareto.png", s.objectives, res.sample_f, res.sample_feasible,
         front_f, chosen.f, labels, s.rotary,
         f"{name}: {res.n} candidates, {res.n_feasible} feasible, {size}",
         refined_f=refined_f, requirements=reqs)
    files.append("pareto.png")
    if intervals is not None:
        every = _bars(intervals.rows, s)
        rows = [r for r in every if not r["empty"]]
        n_empty = len(every) - len(rows)
        ds = s.space
        marks = []
        if chosen.row.size:
            keys = [r["key"] for r in rows]
            for q, lab in enumerate(labels):
                combo = ds.combos[int(chosen.combo[q])]
                key = (combo.motor, combo.transmission)
                if key in keys:  # an off-grid (refined) k_s is marked where it is
                    marks.append((keys.index(key), float(chosen.values[q, 0]), lab))
        draw(intervals_figure, out / "ks_intervals.png", rows,
             (float(ds.k_s[0]), float(ds.k_s[-1])), marks, s.rotary,
             f"{name}: open k_s intervals per motor and transmission (widest over the gain "
             "targets)", reference=_reference(s), n_empty=n_empty)
        files.append("ks_intervals.png")
    if curves is not None:
        draw(bode_figure, out / "bode.png", curves["freq_hz"], curves["gcl"],
             curves["impedance"], labels, s.rotary, float(s.req.impedance_band) / (2 * np.pi),
             phase_deg=curves.get("gcl_phase_deg"), impedance_max=float(s.lim.impedance_max))
        draw(lfb_figure, out / "lfb.png", curves["freq_hz"], curves["lfb_force"], labels,
             float(s.req.force_required), float(s.lim.omega_o) / (2 * np.pi), s.rotary)
        files += ["bode.png", "lfb.png"]
    return files


def _bars(rows: list[dict], s) -> list[dict]:
    """One bar per (motor, transmission): the widest open interval over the gain targets."""
    best: dict = {}
    for r in rows:
        key = (r["motor"], r["transmission"])
        width = np.log(r["k_max"] / r["k_min"]) if not r["empty"] and r["k_min"] > 0 else -np.inf
        if key not in best or width > best[key][0]:
            best[key] = (width, r)
    out = []
    for key, (_, r) in best.items():
        tail = f"{r['omega_c_hz']:g} Hz, zeta {r['zeta_c']:g}"
        out.append({**r, "key": key, "label": f"{r['motor']} / {r['transmission']} ({tail})"})
    return out


def _reference(s) -> float | None:
    o = s.config["outputs"]
    return o.get("reference_k_s_N_m_per_rad") if s.rotary else o.get("reference_k_s_N_per_m")


# ---------------------------------------------------------------------------------------------
# The time-domain stage (sea_opt.verify): everything below was computed there.


def responses_figure(path: Path, traj: dict, labels, verdicts, rotary: bool, info: dict,
                     title: str) -> None:
    """Chosen designs' rollouts: step, sine at the operating frequency (with eq 12's limit as
    the saturation ratio = 1 line), the imposed-motion impedance test and the stiction ramp."""
    f = "N m" if rotary else "N"
    x = "deg" if rotary else "mm"
    x_scale = np.degrees(1.0) if rotary else 1e3
    fig, axes = plt.subplots(2, 3, figsize=(15, 9.6))
    ax = axes.ravel()
    for q, lab in enumerate(labels):
        c = COLORS[q % len(COLORS)]
        name = f"{lab} ({verdicts[q]})"
        if "step" in traj:
            t = traj["step"]
            ax[0].plot(t["t"][q] * 1e3, t["F_l"][q], color=c, lw=1.1, label=name)
        if "sine" in traj:
            t = traj["sine"]
            ax[1].plot(t["t"][q] * 1e3, t["F_l"][q], color=c, lw=1.1, label=name)
            ratio = (np.abs(t["F_m_cmd"][q]) / traj["F_sat"][q]
                     + np.abs(t["v_m"][q]) / traj["V_sat"][q])
            ax[2].plot(t["t"][q] * 1e3, ratio, color=c, lw=1.1, label=name)
        if "impedance" in traj:
            t = traj["impedance"]
            w = t["t"][q] >= info["impedance_settle_s"]  # the measured window only
            ax[3].plot(t["x_l"][q][w] * x_scale, t["F_l"][q][w], color=c, lw=1.0, label=name)
        if "stiction" in traj:
            t = traj["stiction"]
            ax[4].plot(t["t"][q] * 1e3, t["F_d"][q] - t["F_l"][q], color=c, lw=0.9, label=name)
    if "step" in traj:
        t = traj["step"]
        ax[0].plot(t["t"][0] * 1e3, t["F_d"][0], color="k", ls="--", lw=1, label="command F_d")
    if "sine" in traj:
        t = traj["sine"]
        ax[1].plot(t["t"][0] * 1e3, t["F_d"][0], color="k", ls="--", lw=1, label="command F_d")
    ax[2].axhline(1.0, color="k", ls="--", lw=1.2,
                  label="eq 12 limit: |F_m|/F_sat + |v_m|/V_sat = 1")
    lim = info.get("static_error_max", np.inf)
    if np.isfinite(lim):
        for sgn in (1, -1):
            ax[4].axhline(sgn * lim, color="k", ls="--", lw=1,
                          label="stiction-error limit" if sgn > 0 else None)
    ax[0].set(xlabel="time [ms]", ylabel=f"load force F_l [{f}]",
              title=f"force step {info['step_amplitude']:g} {f}")
    ax[1].set(xlabel="time [ms]", ylabel=f"load force F_l [{f}]",
              title=f"sine {info['sine_amplitude']:g} {f} at {info['sine_frequency_hz']:g} Hz "
                    "(saturation on)")
    ax[2].set(xlabel="time [ms]", ylabel="saturation ratio [-]",
              title="sine: saturation ratio (eq 12 binds above 1)")
    ax[3].set(xlabel=f"imposed load motion x_l [{x}]", ylabel=f"load force F_l [{f}]",
              title=f"impedance test (steady window): F_d = 0, x_l sine at "
                    f"{info['impedance_frequency_hz']:g} Hz")
    ax[4].set(xlabel="time [ms]", ylabel=f"force error F_d - F_l [{f}]",
              title=f"stiction ramp {info['ramp_rate']:g} {f}/s")
    for a in ax[:5]:
        a.grid(True, alpha=0.3)
    # One legend for the figure (designs named once), below the panels: per-panel legends
    # with full design names would cover the curves.
    seen: dict = {}
    for a in ax[:5]:
        for h, lab in zip(*a.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    fig.legend(list(seen.values()), list(seen), loc="lower center", ncol=2, fontsize=7,
               frameon=False)
    ax[5].axis("off")
    ax[5].text(0.0, 1.0, info["text"], va="top", ha="left", fontsize=7, family="monospace",
               transform=ax[5].transAxes)
    fig.suptitle(title)
    fig.subplots_adjust(left=0.05, right=0.99, top=0.93, bottom=0.2, wspace=0.26,
                        hspace=0.36)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def agreement_figure(path: Path, lfb_cf, lfb_roll, limited, err_cf, err_roll, passed,
                     f_req: float, err_max: float, rotary: bool, f_sine: float,
                     title: str) -> None:
    """Closed-form prediction vs rollout over the closed-form front: the largest sine amplitude
    held at the operating frequency (eq 16 vs rollout) and the static error (eq 23 vs ramp)."""
    f = "N m" if rotary else "N"
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5.2))
    for a, xv, yv, what in ((a1, lfb_cf, lfb_roll, "held amplitude"),
                            (a2, err_cf, err_roll, "static error")):
        ok = np.isfinite(xv) & np.isfinite(yv) & (xv > 0) & (yv > 0)
        lo = min(np.min(xv[ok]), np.min(yv[ok])) if ok.any() else 1.0
        hi = max(np.max(xv[ok]), np.max(yv[ok])) if ok.any() else 10.0
        a.plot([lo / 1.5, hi * 1.5], [lo / 1.5, hi * 1.5], color="0.4", lw=1,
               label="rollout = closed form")
        good, bad = ok & passed, ok & ~passed
        a.scatter(xv[good], yv[good], s=16, c="#2166ac", label="passes the time domain")
        a.scatter(xv[bad], yv[bad], s=22, marker="x", c="#b2182b",
                  label="rejected by the time domain")
        if a is a1 and limited is not None:
            sel = ok & limited
            a.scatter(xv[sel], yv[sel], s=60, facecolors="none", edgecolors="k", lw=0.6,
                      label="limit engaged in the rollout (estimate approximate)")
        a.set_xscale("log")
        a.set_yscale("log")
        _log_ticks(a.xaxis)
        _log_ticks(a.yaxis)
        a.grid(True, which="both", alpha=0.3)
        del what
    a1.axhline(f_req, color="k", ls="--", lw=1, label=f"commanded {f_req:g} {f}")
    a1.set(xlabel=f"closed form: F_l,max at {f_sine:g} Hz, eq 16 with B_emf [{f}]",
           ylabel=f"rollout: largest amplitude held (A / saturation ratio) [{f}]",
           title="large-force capability at the operating frequency\n(below the line: the "
                 "linear model is optimistic)")
    if np.isfinite(err_max):
        a2.axhline(err_max, color="k", ls="--", lw=1, label=f"limit {err_max:g} {f}")
        a2.axvline(err_max, color="k", ls=":", lw=1)
    a2.set(xlabel=f"closed form: F_s/(K_p+1), eq 23 [{f}]",
           ylabel=f"rollout: largest |F_d - F_l| on the stiction ramp [{f}]",
           title="static force error with stiction\n(above the line: the closed form is "
                 "optimistic)")
    for a in (a1, a2):
        a.legend(fontsize=7, loc="upper left")
    fig.suptitle(title)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.82, bottom=0.1, wspace=0.25)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def draw_verify(out: Path, s, vr, cf_front: np.ndarray, labels, chosen_index: np.ndarray,
                traj: dict, checks=None, note: str | None = None,
                draw=draw_now) -> list[str]:
    """The time-domain figures of a study (verify_responses.png, verify_vs_closed_form.png):
    `labels` and `chosen_index` name the designs whose trajectories `traj` holds. `checks`:
    per design (identification, failing rollout margins), for designs off the grid (with
    [refine]); None: the grid designs `chosen_index`, looked up in vr. `note`: a line added
    under the counts (the refined designs' rollouts). `draw`: as in `draw_all`."""
    files = []
    vs = vr.settings
    name = s.config["study"]["name"]
    ctl = vs.controller
    head = (f"{ctl.sample_rate_hz:g} Hz, delay {ctl.delay_samples}, stiction "
            f"{float(vs.friction.stiction_N):g}, quantization {vs.sensor.quantization_N:g}, "
            f"noise {vs.sensor.noise_std_N:g}")
    if getattr(vs.drivetrain, "label", ""):  # backlash, a spring table
        head += f", {vs.drivetrain.label}"
    if len(labels) and traj:
        if checks is None:
            pos = vr.lookup(chosen_index)
            verdicts = ["pass" if p >= 0 and vr.passed[p] else "fail" for p in pos]
            checks = [(f"index {int(i)}",
                       [n.removeprefix("rollout_") for n, g in
                        zip(vr.constraint_names, vr.margins[p], strict=True) if not g <= 0])
                      for p, i in zip(pos, chosen_index, strict=True)]
        else:
            verdicts = ["pass" if not failed else "fail" for _, failed in checks]
        lines = []
        for lab, (ident, failed) in zip(labels, checks, strict=True):
            lines.append(f"{lab.split(': ')[0]} ({ident}): "
                         + ("pass" if not failed else "FAIL\n    " + ", ".join(failed)))
        text = ("time-domain verdicts\n" + "\n".join(lines)
                + f"\n\nverified {vr.index.size} designs ({vr.mode}),\n"
                f"rejected {int((~vr.passed).sum())}\n" + (f"{note}\n" if note else "")
                + "\n" + head.replace(", ", "\n"))
        info = {"step_amplitude": vs.step.amplitude_N, "sine_amplitude": vs.sine.amplitude_N,
                "sine_frequency_hz": vs.sine.frequency_hz,
                "impedance_frequency_hz": vs.impedance.frequency_hz,
                "ramp_rate": vs.stiction.rate_N_per_s, "static_error_max": vs.static_error_max,
                "impedance_settle_s": vs.impedance.settle_s, "text": text}
        draw(responses_figure, out / "verify_responses.png", traj, list(labels), verdicts,
             s.rotary, info, f"{name}: chosen designs in the time domain ({head})")
        files.append("verify_responses.png")
    pos = vr.lookup(cf_front)
    pos = pos[pos >= 0]
    stable = vr.margins[pos, 0] <= 0  # rollout_sampled_stability: other metrics meaningless
    n_unstable = int((~stable).sum())
    pos = pos[stable]
    what = "closed-form front"
    if pos.size == 0:  # no stable front design: draw the stable verified designs instead
        every = np.flatnonzero(vr.margins[:, 0] <= 0)
        pos = every[::max(1, int(np.ceil(every.size / 500)))]
        what = "verified designs (no front design is stable)"
    if pos.size and "sine" in vs.scenarios and "stiction" in vs.scenarios:
        m = vr.metrics
        draw(agreement_figure, out / "verify_vs_closed_form.png",
             m["sine_lfb_closed_form"][pos], m["sine_held_amplitude"][pos],
             m["sine_saturation_ratio"][pos] > 1.0, m["static_error_closed_form"][pos],
             m["static_error"][pos], vr.passed[pos], vs.sine.amplitude_N,
             vs.static_error_max, s.rotary, vs.sine.frequency_hz,
             f"{name}: {what}, {pos.size} with a stable sampled loop"
             + (f"\n({n_unstable} unstable front designs not drawn) " if n_unstable
                else "\n") + head)
        files.append("verify_vs_closed_form.png")
    return files
