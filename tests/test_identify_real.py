"""The real rotary SEA logs (../shared/data/sea-step-logs beside the repository): fit some
amplitudes, validate on others; F_sat must come out not identifiable (no step saturates)."""

from pathlib import Path

import pytest

from sea_opt.identify import FitSettings, fit
from sea_opt.logs import load_logs

LOGS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sea-step-logs"
COLUMNS = {"t": "time", "F_m_cmd": "torque_in", "F_l": "torque_sea"}

pytestmark = pytest.mark.skipif(not LOGS.is_dir(),
                                reason=f"real step logs not found at {LOGS} (they sit beside "
                                       f"the repository in ../shared/, not in it)")


def logs_for(*amplitudes):
    paths = []
    for a in amplitudes:
        found = sorted(LOGS.glob(f"sr_sea-{a}-1-*.csv"))
        assert found, a
        paths.append(found[0])
    return load_logs(paths, COLUMNS)


def test_real_logs_fit_and_validate():
    result = fit(logs_for("2", "4", "6"), logs_for("2.5", "3", "5"),
                 FitSettings(k_s=2155.4, units="rotary"))
    p = result.parameters
    # the logs' README: a transport delay of roughly 10 ms, and a command-to-torque gain
    # somewhat above one; the fit must find them rather than absorb them into J and b
    assert 0.005 < p["delay_s"].value < 0.012
    assert 1.0 < p["command_gain"].value < 1.2
    assert p["m_m"].identifiable and p["b_m"].identifiable
    assert p["m_m"].unit == "kg m^2"
    # no step reaches the motor's peak torque (RMD X8 V2: far above 10 N m)
    assert not p["F_sat"].identifiable and p["F_sat"].lower_bound > 6.0
    assert not p["V_sat"].identifiable
    validation = [g for g in result.logs if g.role == "validation"]
    # the target on steps of 2 N m and above (these three meet it; 7-10 N m do not,
    # see results/sea-step-logs-fit/README.md for why)
    assert all(g.fit_percent >= 90.0 for g in validation), [g.fit_percent for g in validation]
    # the real residuals are not white (quantization, unmodelled stick-slip): reported so
    assert result.residuals["whiteness"]["verdict"] == "not white"


def test_fits_stop_within_a_small_fraction_of_a_stderr(monkeypatch):
    """Every LM fit (joint, per log, saturation tests) stops once a step moves each of its
    estimates by < 1 % of its standard error (lm.STEP_TOLERANCE) while lowering its SSR by
    < 0.1 noise variance; on these rough real-log SSR surfaces that saves the slow crawl at
    the end (the ten logs of benchmarks/bench_fit.py: 22 joint iterations instead of 33).
    Against the old rule alone (STEP_TOLERANCE 0: stop when Δχ² < 1e-4) every estimate, joint
    and per log, must agree within 0.1 of its own standard error (what is left after such a
    step is a few steps of the same size, a few hundredths of a stderr; 0.1 leaves a margin
    of three), with fewer Jacobian evaluations and the same saturation verdict."""
    from sea_opt.identify import lm

    logs = logs_for("3", "4", "5")
    settings = FitSettings(k_s=2155.4, units="rotary")
    calls = []
    evaluate = lm.Evaluator.normal_equations

    def counted(self, layout, q):
        calls[-1] += 1
        return evaluate(self, layout, q)

    monkeypatch.setattr(lm.Evaluator, "normal_equations", counted)
    results = []
    for tolerance in (0.0, lm.STEP_TOLERANCE):
        monkeypatch.setattr(lm, "STEP_TOLERANCE", tolerance)
        calls.append(0)
        results.append(fit(logs, (), settings))
    old, new = results
    assert calls[1] < calls[0], calls
    assert new.diagnostics["lm_iterations"] < old.diagnostics["lm_iterations"]
    for name in ("F_sat", "V_sat"):
        assert old.parameters[name].identifiable == new.parameters[name].identifiable, name
    for name in ("m_m", "b_m", "F_c", "command_gain"):
        a, b = old.consistency["parameters"][name], new.consistency["parameters"][name]
        assert abs(b["joint_value"] - a["joint_value"]) < 0.1 * a["joint_stderr"], name
    for a, b in zip(old.consistency["per_log_fits"], new.consistency["per_log_fits"],
                    strict=True):
        for name, e in a.items():
            if name != "file" and e["stderr"] > 0:
                assert abs(b[name]["value"] - e["value"]) < 0.1 * e["stderr"], (a["file"], name)
                # the stderr comes from JᵀJ at the stopping point, which on a rough surface
                # moves by tens of percent within a small fraction of a stderr (here up to
                # 33 % on these logs): held to a factor of 1.5
                assert 1 / 1.5 < b[name]["stderr"] / e["stderr"] < 1.5, (a["file"], name)


def test_a_probe_limit_above_every_command_is_not_saturation(monkeypatch):
    """The probe's minima on these logs are many, and which one it ends in turns on small
    things (its start, the last iterations of the joint fit): it ends worse than no limit, or
    at a limit of 6.6-6.9 N m at rest, falling with speed, above every command (6.5 N m after
    the gain), with a likelihood ratio of ~80 (measured). No step reaches such a limit, so it
    is not saturation; held out, it predicts the 7-10 N m steps far worse (7 N m: 71 % against
    89 %). Every start must give the same verdict and the same model: no limit, F_sat a
    bound; and the rule, not the likelihood ratio, must be what rejects the limit."""
    from sea_opt.identify import fitting

    logs = logs_for("2", "4", "6")
    settings = FitSettings(k_s=2155.4, units="rotary", per_log_fits=False)
    results = [fit(logs, (), settings)]
    monkeypatch.setattr(fitting, "PROBE_START", (1.1, 10.0))
    results.append(fit(logs, (), settings))
    probes = [r.diagnostics["saturation_probe"] for r in results]
    assert all(p.startswith("no saturation") for p in probes), probes
    above = [p for p in probes if p.startswith("no saturation: the probe's limit")]
    assert above and all("not used" in p for p in above), probes
    for p in above:  # it does fit better: the rule rejects it
        assert float(p.split("likelihood ratio ")[1].split(")")[0]) > fitting.LR_SATURATION
    for r in results:
        assert not r.parameters["F_sat"].identifiable and not r.parameters["V_sat"].identifiable
    for name in ("m_m", "b_m", "F_c", "delay_s", "command_gain"):
        assert results[0].parameters[name].value == results[1].parameters[name].value, name
