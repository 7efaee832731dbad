"""Figures of time-domain rollouts: one trajectory, the rollout-vs-closed-form agreement, and the
sampled-loop stability map. Every function takes computed results and computes nothing new."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_trajectory(traj: Mapping[str, np.ndarray], path: str | os.PathLike, *,
                    title: str = "", fmt: str = "png", rotary: bool = False) -> None:
    """Three panels over t [s]: forces, motor command vs delivered force, motor/load motion.

    `traj` holds the trajectory CSV columns (t, F_d, F_m_cmd, F_m, F_l, F_l_meas, x_m, v_m, x_l).
    rotary: the columns are torques [N·m], angles [rad] and speeds [rad/s], labelled so.
    """
    force, unit, pos_scale, pos_unit, speed = (
        ("torque [N·m]", "N·m", 1.0, "rad", "rad/s") if rotary
        else ("force [N]", "N", 1e3, "mm", "m/s"))
    t = np.asarray(traj["t"])
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True, constrained_layout=True)
    ax = axes[0]
    ax.plot(t, traj["F_l_meas"], color="0.7", lw=0.8, label="F_l measured (sensor)")
    ax.plot(t, traj["F_d"], color="k", lw=1.2, ls="--", label="F_d desired")
    ax.plot(t, traj["F_l"], color="C0", lw=1.4, label="F_l spring force")
    ax.set_ylabel(force)
    ax.set_title(title or "rollout")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[1]
    ax.plot(t, traj["F_m_cmd"], color="C1", lw=0.9, label="F_m,cmd controller output")
    ax.plot(t, traj["F_m"], color="C3", lw=1.2, label="F_m delivered (after eq 12 limit)")
    ax.set_ylabel(f"motor {force}")
    # A derivative kick can be orders of magnitude above what the motor delivers: scale the
    # panel to the delivered force and say so when the command leaves the view.
    span = 1.25 * max(float(np.max(np.abs(traj["F_m"]))), float(np.max(np.abs(traj["F_d"]))),
                      1e-12)
    if float(np.max(np.abs(traj["F_m_cmd"]))) > span:
        ax.set_ylim(-span, span)
        ax.text(0.01, 0.03, f"command peaks at {np.max(np.abs(traj['F_m_cmd'])):.3g} {unit} "
                "(off scale)", transform=ax.transAxes, fontsize=8, color="C1")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[2]
    ax.plot(t, np.asarray(traj["x_m"]) * pos_scale, color="C2", lw=1.2, label="x_m motor")
    ax.plot(t, np.asarray(traj["x_l"]) * pos_scale, color="k", lw=1.0, ls=":", label="x_l load")
    ax.set_ylabel(f"{'angle' if rotary else 'position'} [{pos_unit}]")
    ax.set_xlabel("time t [s]")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(t, traj["v_m"], color="C4", lw=0.8, alpha=0.7, label="v_m motor speed")
    ax2.set_ylabel(f"speed v_m [{speed}]", color="C4")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="best", fontsize=8)
    fig.savefig(path, dpi=110, format=fmt)
    plt.close(fig)


def plot_agreement(results: Mapping[str, Mapping[str, Sequence[float]]],
                   path: str | os.PathLike, *, title: str = "") -> None:
    """Four panels of rollout (markers) against the closed forms (lines).

    results keys and their arrays:
      'step': t_s, rollout, analytic (normalized F_l/F_step)
      'closed_loop': frequency_hz, rollout, closed_form (|F_l/F_d|), dense_frequency_hz, dense
      'impedance': frequency_hz, rollout, closed_form (|F_l/x_l| [N/m]), dense_frequency_hz, dense
      'stiction': Omega, rollout, closed_form (static force error [N])
      'saturation': frequency_hz, rollout, closed_form (largest held F_l amplitude [N]),
                    dense_frequency_hz, dense
    """
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    ax = axes[0, 0]
    s = results["step"]
    ax.plot(s["t_s"], s["analytic"], color="k", lw=2.5, alpha=0.4,
            label="analytic 2nd-order step (eq 5)")
    ax.plot(s["t_s"], s["rollout"], color="C0", lw=1.0, label="rollout")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("F_l / F_step [-]")
    ax.set_title("step response, linear regime")
    ax.legend(fontsize=8)

    def bode(ax, key, ylabel, ttl, logy=True):
        r = results[key]
        ax.plot(r["dense_frequency_hz"], r["dense"], color="k", lw=1.5, alpha=0.5,
                label="closed form")
        ax.plot(r["frequency_hz"], r["rollout"], "o", color="C1", ms=6, mfc="none", mew=1.5,
                label="rollout")
        ax.set_xscale("log")
        if logy:
            ax.set_yscale("log")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(ylabel)
        ax.set_title(ttl)
        ax.legend(fontsize=8)

    bode(axes[0, 1], "closed_loop", "|F_l / F_d| [-]", "closed loop |G_cl(jω)| (eq 5)")
    bode(axes[0, 2], "impedance", "|F_l / x_l| [N/m]", "impedance |Z(jω)| (eq 6), free end")
    bode(axes[1, 0], "saturation", "largest held F_l amplitude [N]",
         "saturation: eq 16 (B_emf) vs rollout with eq 12")

    ax = axes[1, 1]
    st = results["stiction"]
    ax.plot(st["Omega_dense"], st["closed_form_dense"], color="k", lw=1.5, alpha=0.5,
            label="F_s/(K_p+1) = F_s/Ω² (eq 23)")
    ax.plot(st["Omega"], st["rollout"], "s", color="C2", ms=6, mfc="none", mew=1.5,
            label="rollout, largest static error")
    ax.set_xlabel("Ω = ω_c/ω_n [-]")
    ax.set_ylabel("static force error [N]")
    ax.set_title("stiction error on a slow ramp")
    ax.legend(fontsize=8)

    ax = axes[1, 2]
    for key, marker, label in (("closed_loop", "o", "|G_cl|"), ("impedance", "^", "|Z|"),
                               ("saturation", "d", "eq 16 amplitude")):
        r = results[key]
        err = (np.asarray(r["rollout"]) / np.asarray(r["closed_form"]) - 1.0) * 100
        ax.plot(r["frequency_hz"], err, marker + "-", ms=5, label=label)
    ax.axhline(1.0, color="r", lw=0.8, ls="--")
    ax.axhline(-1.0, color="r", lw=0.8, ls="--", label="±1 %")
    ax.set_xscale("log")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("rollout / closed form − 1 [%]")
    ax.set_title("relative disagreement")
    ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    for a in axes.flat:
        a.grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_sampled_stability(sample_rate_hz: np.ndarray, delay_samples: np.ndarray,
                           radius: np.ndarray, path: str | os.PathLike, *,
                           rollout_checks: Sequence[tuple[float, int, bool]] = (),
                           title: str = "") -> None:
    """Spectral radius of the sampled loop over (f_s, delay), with the |z| = 1 boundary.

    radius has shape (len(delay_samples), len(sample_rate_hz)); rollout_checks are points
    (f_s [Hz], delay, diverged) from nonlinear-free rollouts drawn on top.
    """
    fig, axes = plt.subplots(1, 2, figsize=(13, 5), constrained_layout=True)
    ax = axes[0]
    for i, d in enumerate(delay_samples):
        ax.plot(sample_rate_hz, radius[i], lw=1.5, label=f"delay {int(d)} sample(s)")
    ax.axhline(1.0, color="r", ls="--", lw=1.0, label="|z| = 1 (stability boundary)")
    ax.set_xscale("log")
    ax.set_ylim(0, max(1.6, float(np.nanmin([np.nanmax(radius), 3.0]))))
    ax.set_xlabel("control rate f_s [Hz]")
    ax.set_ylabel("largest |pole| of the sampled loop [-]")
    ax.set_title("sampled-loop spectral radius (exact ZOH discretization)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")

    ax = axes[1]
    mesh = ax.pcolormesh(sample_rate_hz, delay_samples, np.minimum(radius, 2.0), shading="nearest",
                         cmap="RdYlGn_r", vmin=0.0, vmax=2.0)
    ax.contour(sample_rate_hz, delay_samples, radius, levels=[1.0], colors="k", linewidths=1.5)
    fig.colorbar(mesh, ax=ax, label="spectral radius (clipped at 2)")
    for fs, d, diverged in rollout_checks:
        ax.plot(fs, d, "x" if diverged else "o", color="k", ms=8, mfc="none", mew=1.5)
    ax.plot([], [], "o", color="k", mfc="none", label="rollout stayed bounded")
    ax.plot([], [], "x", color="k", label="rollout diverged")
    ax.set_xscale("log")
    ax.set_xlabel("control rate f_s [Hz]")
    ax.set_ylabel("transport delay [samples]")
    ax.set_title("radius < 1: stable; black line: |z| = 1")
    ax.legend(fontsize=8, loc="upper left")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
