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


def test_per_log_fits_stop_within_a_small_fraction_of_a_stderr(monkeypatch):
    """The per-log fits stop a log once a step moves each of its estimates by < 1 % of its
    standard error (lm.STEP_TOLERANCE) while lowering its SSR by < 0.1 noise variance; on
    these rough real-log SSR surfaces that saves the slow crawl at the end. Against the old
    rule alone (STEP_TOLERANCE 0: stop when Δχ² < 1e-4) every per-log estimate must agree
    within 0.1 of its standard error (what is left after such a step is a few steps of the
    same size, a few hundredths of a stderr; 0.1 leaves a margin of three) with fewer
    Jacobian evaluations, and the joint fit, which the saturation tests start from, must not
    change at all (it keeps the old rule)."""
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
    assert old.diagnostics["lm_iterations"] == new.diagnostics["lm_iterations"]
    for name in ("m_m", "b_m", "F_c", "command_gain"):
        assert old.parameters[name].value == new.parameters[name].value, name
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
    """The probe's minima on these logs are many: from its start (F_sat 0.95x the largest
    command) it ends worse than no limit; from 1.1x it ends at a limit of ~6.9 N m at rest,
    falling with speed, above every command (6.5 N m after the gain), with a likelihood ratio
    of ~80 (measured). No step reaches that limit, so it is not saturation; held out, it
    predicts the 7-10 N m steps far worse (7 N m: 71 % against 89 %). Either start must give
    the same verdict and the same model: no limit, F_sat a bound."""
    from sea_opt.identify import fitting

    logs = logs_for("2", "4", "6")
    settings = FitSettings(k_s=2155.4, units="rotary", per_log_fits=False)
    results = []
    for start in ((0.95, 10.0), (1.1, 10.0)):
        monkeypatch.setattr(fitting, "PROBE_START", start)
        results.append(fit(logs, (), settings))
    near, above = results
    assert near.diagnostics["saturation_probe"].startswith("no saturation (likelihood ratio")
    probe = above.diagnostics["saturation_probe"]
    assert probe.startswith("no saturation: the probe's limit") and "not used" in probe, probe
    lr = float(probe.split("likelihood ratio ")[1].split(")")[0])
    assert lr > fitting.LR_SATURATION  # it does fit better: the rule, not the test, rejects it
    for r in results:
        assert not r.parameters["F_sat"].identifiable and not r.parameters["V_sat"].identifiable
    for name in ("m_m", "b_m", "F_c", "delay_s", "command_gain"):
        assert near.parameters[name].value == above.parameters[name].value, name
