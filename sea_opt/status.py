"""Per-candidate status bits and their descriptions: the one list of why a candidate is invalid.

A status is an int32 bit mask, 0 = ok, so one bad candidate never aborts a batch of 10⁶.
Bits 0-6 flag an input out of its domain (`INPUT_FIELDS`, set by sea_opt.model.input_flags);
bits 7-8 are the closed-form kernel's (sea_opt.model.status_flags); bits 9-10 the time
domain's (sea_opt.rollout, sea_opt.verify).
"""

from __future__ import annotations

INPUT_FIELDS = ("m_m", "b_m", "k_s", "K_p", "K_d", "F_sat", "V_sat")
"""Candidate inputs in the order of the status bits 0-6."""

INPUT_DOMAINS = {"m_m": "positive", "b_m": "non-negative", "k_s": "positive", "K_p": "> -1",
                 "K_d": "finite", "F_sat": "positive", "V_sat": "positive"}
"""What each input must be (besides finite)."""

STATUS_UNSTABLE = 1 << 7
"""Closed loop not asymptotically stable: Γ + B ≤ 0 (the characteristic polynomial's damping)."""

STATUS_NON_FINITE = 1 << 8
"""Inputs valid but a metric cannot be computed accurately in the arithmetic's precision: it
came out non-finite, or a squared group it is formed from (B_emf², (Γ + B)², Γ², Ω⁴) overflows,
or ω_n underflows to 0. Within those bounds the closed forms are accurate (they are scaled and
cancellation-free), so this bit is the whole of the range limit."""

STATUS_SAMPLED_UNSTABLE = 1 << 9
"""The linear sampled loop (ZOH plant, delay, filtered derivative) has a pole on or outside the
unit circle: the continuous gain rule does not hold at this sample rate."""

STATUS_DIVERGED = 1 << 10
"""The rollout produced a non-finite state or metric."""

DESCRIPTIONS = {
    STATUS_UNSTABLE: "unstable closed loop (Gamma + B <= 0)",
    STATUS_NON_FINITE: "numerically invalid (a metric or a squared group is outside the range "
                       "of the arithmetic's precision)",
    STATUS_SAMPLED_UNSTABLE: "sampled loop unstable (discrete pole |z| >= 1)",
    STATUS_DIVERGED: "rollout diverged (non-finite state)",
}
"""Text of every bit above the input bits."""


def describe_status(flags: int) -> str:
    """'ok' or the reasons for a status bit mask (any bits, closed form or time domain)."""
    if flags == 0:
        return "ok"
    reasons = [f"invalid {name} (must be finite and {INPUT_DOMAINS[name]})"
               for bit, name in enumerate(INPUT_FIELDS) if flags & (1 << bit)]
    reasons += [text for bit, text in DESCRIPTIONS.items() if flags & bit]
    return "; ".join(reasons)
