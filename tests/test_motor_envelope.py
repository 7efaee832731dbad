"""The motor's four-quadrant envelope in the rollouts (sea_opt.rollout.Limits.motor_envelope)
against a hand-derived braking case, and the paper's symmetric eq 12 kept as an option."""

import numpy as np
import pytest
import scipy.linalg

from sea_opt import rollout as R
from sea_opt import scenarios as S
from sea_opt.hardware import Plant
from sea_opt.model import Gains

M, K, F_SAT, V_SAT, T = 1.0, 1.0, 100.0, 1.0, 1e-3


def _run(envelope):
    """Open loop (K_p = K_d = 0: the motor is commanded F_d): +100 N for 50 ms drives the
    1 kg mass to nearly V_sat, then −100 N asks the motor to brake."""
    p = Plant(m_m=np.array([M]), b_m=np.array([0.0]), k_s=np.array([K]),
              F_sat=np.array([F_SAT]), V_sat=np.array([V_SAT]))
    g = Gains(K_p=np.zeros(1), K_d=np.zeros(1))
    scen = S.Recorded(t_s=np.array([0.0, 0.0495, 0.0505, 0.08]),
                      F_d_N=np.array([F_SAT, F_SAT, -F_SAT, -F_SAT]), horizon_s=0.08)
    _, tr = R.rollout(p, g, scen, R.Controller(1.0 / T, 4),
                      limits=R.Limits(True, motor_envelope=envelope), keep_trajectory=True)
    return {k: np.asarray(getattr(tr, k))[0] for k in ("t", "F_d", "F_m", "v_m", "x_m")}


def test_braking_gets_the_current_limit_at_any_speed():
    four, sym = _run("four_quadrant"), _run("symmetric")
    k = int(np.flatnonzero(four["F_d"] < 0)[0])  # first braking sample
    v = four["v_m"][k]
    # Driving is the same in both (eq 12's line), so the state at the switch is the same,
    # close to V_sat: v = V_sat (1 − e^(−F_sat t/(m V_sat))) up to the spring's 1 N/m.
    np.testing.assert_array_equal(four["v_m"][:k + 1], sym["v_m"][:k + 1])
    assert v == pytest.approx(1 - np.exp(-F_SAT * four["t"][k] / (M * V_SAT)), rel=0.01)
    # Hand: four quadrants give the full −100 N (current limit), eq 12 as the paper applies
    # it only F_sat (1 − v/V_sat), under 1 N here.
    assert four["F_m"][k] == -F_SAT
    assert sym["F_m"][k] == pytest.approx(-F_SAT * (1 - v / V_SAT), rel=1e-6)
    assert abs(sym["F_m"][k]) < 1.0
    # While still moving forward the braking force is constant, so the plant is linear and
    # the next sample is the exact ZOH map (scipy's expm, an independent computation).
    A = np.array([[0, 1, 0], [-K / M, 0, 1 / M], [0, 0, 0]]) * T
    E = scipy.linalg.expm(A)
    x1, v1 = E[:2, :2] @ [four["x_m"][k], v] + E[:2, 2] * (-F_SAT)
    assert four["v_m"][k + 1] == pytest.approx(v1, rel=1e-9, abs=1e-12)
    assert four["x_m"][k + 1] == pytest.approx(x1, rel=1e-9)
    # The mass stops in about v/(F_sat/m) = 10 ms with the current limit; with the symmetric
    # clip it coasts on (b_m = 0): still above 0.9 V_sat 20 ms later.
    stop = four["t"][k] + v * M / F_SAT
    after = four["t"] > stop + 2 * T
    assert np.all(four["v_m"][after] < 0)
    assert np.all(sym["v_m"][k:k + 20] > 0.9 * V_SAT)


def test_unknown_envelope_is_refused():
    with pytest.raises(ValueError, match="motor_envelope"):
        R.Limits(True, motor_envelope="two_quadrant")
