"""Task evaluation throughput: vmapped JAX (float32) against NumPy on the same formulas, and
the per-pair energy-optimal compliance solve (closed form with limits, JAX) against cvxpy
solving the same problems one by one.

    flock /tmp/sea-opt-bench.lock python benchmarks/bench_task.py [--candidates 100000]

Work: N candidates (random ratio, k_s, motor and thermal figures) × one 1,000-sample profile
(the comfortable overground ankle cycle of studies/data/gait, 75 kg, 1.1 s), every figure of
sea_opt.task.evaluate: motion, torque with efficiency by quadrant and Coulomb friction,
current, voltage, power, energy with and without regeneration, the thermal node's periodic
steady state (FFT), peaks and RMS, the four margins. NumPy: the same formulas on (chunk × n)
arrays in float32, timed on a slice of the candidates. Rates in candidate-samples per second of
wall time, and per CPU-second used by the process (on a shared machine the wall rate
understates what the cores deliver; on an idle 2-core machine wall ≈ 2 CPU-seconds per
second when XLA keeps both busy).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from sea_opt import compliance, task
from sea_opt.task_profile import ProfileSpec, load_profile

ROOT = Path(__file__).resolve().parents[1]
F32 = np.float32


def profile(samples: int):
    spec = ProfileSpec("gait_cycle_percent", "ankle_angle_deg", "ankle_moment_N_m_per_kg",
                       torque_sign=-1.0, samples=samples)
    return load_profile(ROOT / "studies/data/gait/fukuchi2018_overground_comfortable.csv",
                        spec, 1.1, 75.0)


def drives(n: int, seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    rng = np.random.default_rng(seed)
    d = {"ratio": rng.uniform(30, 150, n), "efficiency_forward": rng.uniform(0.6, 0.95, n),
         "efficiency_backward": rng.uniform(0.5, 0.9, n), "inertia": rng.uniform(5e-5, 5e-4, n),
         "viscous": rng.uniform(0, 1e-4, n), "coulomb": rng.uniform(0, 0.02, n),
         "torque_constant": rng.uniform(0.05, 0.25, n), "resistance": rng.uniform(0.1, 1.0, n),
         "bus_voltage": np.full(n, 48.0), "current_limit": np.full(n, 30.0),
         "peak_torque": rng.uniform(2, 8, n), "thermal_resistance": rng.uniform(1, 5, n),
         "winding_time_constant": rng.uniform(10, 80, n), "ambient_C": np.full(n, 25.0),
         "winding_max_C": np.full(n, 125.0), "max_deflection": np.full(n, 0.5)}
    return {k: v.astype(F32) for k, v in d.items()}, rng.uniform(100, 2000, n).astype(F32)


def numpy_task(d: dict[str, np.ndarray], k: np.ndarray, p) -> dict[str, np.ndarray]:
    """The formulas of sea_opt.task on (candidates × samples) arrays, NumPy float32."""
    c = (1 / k)[:, None]
    col = {n: v[:, None] for n, v in d.items()}
    ang, vel, acc, tq, tr, ta = (getattr(p, f).astype(F32)[None, :] for f in
                                 ("angle", "velocity", "acceleration", "torque", "torque_rate",
                                  "torque_accel"))
    nr = col["ratio"]
    defl = c * tq
    w = nr * (vel + c * tr)
    a = nr * (acc + c * ta)
    back = tq * w < 0
    load = tq / nr * np.where(back, col["efficiency_backward"], 1 / col["efficiency_forward"])
    tau = col["inertia"] * a + col["viscous"] * w + col["coulomb"] * np.sign(w) + load
    i = tau / col["torque_constant"]
    cu = col["resistance"] * i * i
    v = col["resistance"] * i + col["torque_constant"] * w
    pel = v * i
    n = tq.shape[1]
    freq = (2 * np.pi / p.period_s) * np.arange(n // 2 + 1, dtype=F32)
    h = 1 / (1 + 1j * freq[None, :] * col["winding_time_constant"])
    rise = col["thermal_resistance"] * np.fft.irfft(np.fft.rfft(cu, axis=1) * h, n=n, axis=1)
    out = {"peak_torque": np.abs(tau).max(1), "peak_voltage": np.abs(v).max(1),
           "peak_temperature": d["ambient_C"] + rise.max(1),
           "peak_deflection": np.abs(defl).max(1),
           "energy_regen": p.period_s * pel.mean(1),
           "energy_no_regen": p.period_s * np.maximum(pel, 0).mean(1),
           "peak_electrical_power": pel.max(1), "peak_mechanical_power": np.abs(tau * w).max(1),
           "rms_current": np.sqrt((i * i).mean(1))}
    lim = np.minimum(d["peak_torque"], d["torque_constant"] * d["current_limit"])
    out["margins"] = np.stack([out["peak_torque"] / lim - 1, out["peak_voltage"] / d[
        "bus_voltage"] - 1, (out["peak_temperature"] - d["ambient_C"]) / (
        d["winding_max_C"] - d["ambient_C"]) - 1, out["peak_deflection"] / d[
        "max_deflection"] - 1], axis=1)
    return out


def time_jax(d, k, prof, chunk: int, repeats: int) -> tuple[float, dict]:
    n = k.size
    parts = [(task.Drive(**{f: jnp.asarray(v[i:i + chunk]) for f, v in d.items()}),
              jnp.asarray(k[i:i + chunk])) for i in range(0, n, chunk)]
    jax.block_until_ready(task.evaluate(*parts[0], prof))  # compile
    if n % chunk:
        jax.block_until_ready(task.evaluate(*parts[-1], prof))
    best = cpu = math.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        outs = [task.evaluate(dd, kk, prof) for dd, kk in parts]
        jax.block_until_ready(outs)
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu = wall, time.process_time() - c0
    return best, cpu, outs[0]


def bench_eval(n: int, samples: int, chunk: int, numpy_n: int) -> None:
    p = profile(samples)
    prof = task.stack_profiles([p], dtype=jnp.float32)
    d, k = drives(n)
    t_jax, cpu_jax, first = time_jax(d, k, prof, chunk, 3)
    m = min(numpy_n, n)
    sub = {f: v[:m] for f, v in d.items()}
    t0, c0 = time.perf_counter(), time.process_time()
    ref = numpy_task(sub, k[:m], p)
    t_np = (time.perf_counter() - t0) * n / m
    cpu_np = (time.process_time() - c0) * n / m
    rate_jax, rate_np = n * samples / t_jax, n * samples / t_np
    m2 = min(m, first[0].shape[0])
    e_jax = np.asarray(first[2]["energy_regen"])[:m2, 0]
    rel = np.max(np.abs(e_jax - ref["energy_regen"][:m2]) / np.abs(ref["energy_regen"][:m2]))
    agree = np.mean((np.asarray(first[0])[:m2] <= 0) == (ref["margins"][:m2] <= 0))
    print(f"task evaluation, {n} candidates x {samples} samples, float32, "
          f"{jax.device_count()} device(s) ({jax.devices()[0].platform}):")
    print(f"  JAX   {t_jax:8.3f} s  {rate_jax:.3g} candidate-samples/s (chunk {chunk}); "
          f"{n * samples / cpu_jax:.3g} per CPU-second")
    print(f"  NumPy {t_np:8.3f} s  {rate_np:.3g} candidate-samples/s (timed on {m}); "
          f"{n * samples / cpu_np:.3g} per CPU-second")
    print(f"  ratio {rate_jax / rate_np:.1f}x; energy max rel. difference {rel:.2g}; "
          f"margin verdicts agree on {100 * agree:.3f} % of {m2}")


def bench_compliance(pairs: int, samples: int, cvxpy_n: int) -> None:
    jax.config.update("jax_enable_x64", True)
    p = profile(samples)
    prof = task.stack_profiles([p])
    d, _ = drives(pairs, seed=1)
    dj = task.Drive(**{f: jnp.asarray(v, dtype=jnp.float64) for f, v in d.items()})
    opt = compliance.optimal(dj, prof, 50.0, 5e4)
    jax.block_until_ready(opt.c_opt)
    t0 = time.perf_counter()
    opt = compliance.optimal(dj, prof, 50.0, 5e4)
    jax.block_until_ready(opt.c_opt)
    t_jax = time.perf_counter() - t0
    t0 = time.perf_counter()
    worst = 0.0
    for i in range(cvxpy_n):
        problem, x, k_ref = compliance.cvxpy_problem(dj.take(i), prof, 50.0, 5e4)
        problem.solve(solver="CLARABEL")
        if problem.status == "optimal" and bool(opt.feasible[i]):
            worst = max(worst, abs(float(x.value) / k_ref / float(opt.c_opt[i]) - 1))
    t_cvx = (time.perf_counter() - t0) / cvxpy_n
    print(f"energy-optimal k_s, {samples}-sample profile, float64:")
    print(f"  JAX   {pairs} pairs in {t_jax * 1e3:.1f} ms ({t_jax / pairs * 1e6:.1f} us/pair)")
    print(f"  cvxpy {t_cvx * 1e3:.1f} ms/pair (mean of {cvxpy_n}), ratio "
          f"{t_cvx / (t_jax / pairs):.3g}x; largest relative k_s difference {worst:.2g}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=100_000)
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--chunk", type=int, default=4096)
    ap.add_argument("--numpy-candidates", type=int, default=10_000)
    ap.add_argument("--pairs", type=int, default=1000)
    ap.add_argument("--cvxpy-pairs", type=int, default=20)
    a = ap.parse_args()
    bench_eval(a.candidates, a.samples, a.chunk, a.numpy_candidates)
    bench_compliance(a.pairs, 200, a.cvxpy_pairs)


if __name__ == "__main__":
    main()
