"""Figures of a study's [task] (computed by sea_opt.study.task_outputs; nothing computed here).

- task_torque_speed.png: the motor torque-speed demand of the chosen designs over one cycle of
  each profile, over the motor's envelope (voltage line and torque limit, four quadrants).
- task_energy_vs_k_s.png: energy per cycle against k_s for the chosen designs' pairs, the
  compliance model and the full task model, the energy-optimal k_s marked (closed form and
  with the task limits), the k_s where every task limit holds drawn solid, and the chosen
  designs (whose k_s the paper's constraints also bound).
- task_nonlinear_spring.png: torque against deflection of the energy-minimal nonlinear spring
  and of the best linear spring of the same problem.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import draw_now  # noqa: E402

COLORS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def torque_speed_figure(path: Path, demand: list[dict]) -> None:
    n = max(1, len(demand))
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.8), squeeze=False)
    for ax, d in zip(axes[0], demand, strict=False):
        w0, ts, tl = d["no_load_speed"], d["stall_torque"], d["torque_limit"]
        w = np.linspace(-w0, w0, 200)
        line = np.clip(ts * (1 - np.abs(w) / w0), 0, tl)
        ax.fill_between(w, -np.where(w < 0, line, tl), np.where(w > 0, line, tl),
                        color="0.9", label="envelope (bus voltage, torque limit)")
        for j, (sp, tq) in enumerate(zip(d["speed"], d["torque"], strict=True)):
            ax.plot(sp, tq, color=COLORS[j % len(COLORS)], lw=1.2, label=f"profile {j + 1}")
        ax.set_title(f"{d['label']}: {d['motor']}\n{d['transmission']}, "
                     f"k_s {d['k_s']:.0f} N m/rad", fontsize=8)
        ax.set_xlabel("motor speed [rad/s]")
        ax.set_ylabel("motor torque [N m]")
        ax.axhline(0, color="0.6", lw=0.5)
        ax.axvline(0, color="0.6", lw=0.5)
        ax.legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def energy_figure(path: Path, curves: dict, rows: list[dict], names: list[str],
                  chosen: list[dict] = ()) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    k = curves["k_s"]
    for j, c in enumerate(curves["pairs"]):
        col = COLORS[j % len(COLORS)]
        r = rows[c["pair"]]
        for d in chosen:
            if (d["motor"], d["transmission"]) == (r["motor"], r["transmission"]):
                e = np.interp(np.log(d["k_s"]), np.log(k), c["full"])
                ax.plot(d["k_s"], e, "D", ms=6, mfc="none", color=col)
                ax.annotate(d["label"], (d["k_s"], e), fontsize=6, xytext=(4, 4),
                            textcoords="offset points")
        ax.plot(k, c["reduced"], color=col, lw=0.8, ls=":")
        full = np.where(c["ok"], c["full"], np.nan)
        ax.plot(k, c["full"], color=col, lw=0.6, alpha=0.4)
        ax.plot(k, full, color=col, lw=1.6, label=names[j])
        if np.isfinite(r["k_s_free_N_m_per_rad"]):
            ax.plot(r["k_s_free_N_m_per_rad"], r["energy_free_J"], "o", mfc="none", color=col)
        if r["feasible"]:
            ax.plot(r["k_s_opt_N_m_per_rad"], r["energy_opt_J"], "*", ms=11, color=col)
    ax.set_xscale("log")
    ax.set_xlabel("spring stiffness k_s [N m/rad]")
    ax.set_ylabel("energy per cycle [J] (mean over the profiles)")
    ax.set_title("dotted: compliance model; solid: full model where every task limit holds\n"
                 "o: unconstrained optimum, *: optimum under the task limits, "
                 "diamond: chosen design", fontsize=8)
    held = [c["full"][c["ok"]] for c in curves["pairs"] if c["ok"].any()]
    top = 1.6 * max(float(np.max(h)) for h in held) if held else None
    lo = min(float(np.nanmin(c["reduced"])) for c in curves["pairs"])
    ax.set_ylim(bottom=min(0.0, lo), top=top)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def spring_figure(path: Path, sp: dict) -> None:
    nl, lin = sp["nonlinear"], sp["linear"]
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    ax.plot(np.degrees(nl.deflection_knots), nl.torque_knots, "-o", ms=3, color=COLORS[0],
            label=f"nonlinear: {nl.energy_J:.2f} J per cycle")
    ax.plot(np.degrees(lin.deflection_knots), lin.torque_knots, "--", color=COLORS[1],
            label=f"best linear: {lin.energy_J:.2f} J per cycle "
                  f"(k_s {lin.tangent_stiffness[0]:.0f} N m/rad)")
    ax.set_xlabel("spring deflection [deg]")
    ax.set_ylabel("spring torque [N m]")
    ax.set_title(f"{sp['motor']}, {sp['transmission']}: saving "
                 f"{100 * sp['saving_fraction']:.1f} %", fontsize=8)
    ax.axhline(0, color="0.6", lw=0.5)
    ax.axvline(0, color="0.6", lw=0.5)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def draw_all(out: Path, r, draw=draw_now) -> list[str]:
    """Draw the task figures of sea_opt.study.task_outputs.TaskResults `r` into `out`;
    `draw(figure function, *args)` draws one (default: now; sea_opt.plots.drawing.Batch.add
    queues it for the drawing process)."""
    files = []
    if r.demand:
        draw(torque_speed_figure, out / "task_torque_speed.png", r.demand)
        files.append("task_torque_speed.png")
    if r.curves["pairs"]:
        names = [f"{r.pairs[c['pair']]['motor']}, {r.pairs[c['pair']]['transmission']}"
                 for c in r.curves["pairs"]]
        draw(energy_figure, out / "task_energy_vs_k_s.png", r.curves, r.pairs, names, r.demand)
        files.append("task_energy_vs_k_s.png")
    if r.spring is not None and r.spring["nonlinear"].status.startswith("optimal"):
        draw(spring_figure, out / "task_nonlinear_spring.png", r.spring)
        files.append("task_nonlinear_spring.png")
    return files
