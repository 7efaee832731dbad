"""Why a study has no feasible design: which constraints removed everything, overall and per
(motor, transmission) pair, from the counts the sweep accumulates (no re-evaluation).

A constraint "empties" a set of candidates when every valid candidate of that set violates
it: relaxing anything else cannot bring one back. When no single constraint does that, the
explanation lists the constraints by how many valid candidates each removes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _ranked(names: Sequence[str], counts: np.ndarray, n_valid: int) -> dict:
    """{'emptied_by': constraints every valid candidate violates,
    'violations': name -> count (non-zero, largest first)}."""
    order = np.argsort(-counts, kind="stable")
    return {
        "valid": int(n_valid),
        "emptied_by": [names[j] for j in order if n_valid and counts[j] == n_valid],
        "violations": {names[j]: int(counts[j]) for j in order if counts[j]},
    }


def explain(names: Sequence[str], pair_labels: Sequence[str], pair_valid: np.ndarray,
            pair_violations: np.ndarray, n_invalid: int) -> dict:
    """The `nothing_feasible` block of summary.json for a sweep with zero feasible designs.

    names: constraint names (columns of pair_violations); pair_labels: 'motor + transmission'
    per row; pair_valid: valid candidates per pair; n_invalid: candidates with a bad status.
    """
    total = pair_violations.sum(axis=0)
    n_valid = int(pair_valid.sum())
    out = {"stage": "closed-form constraints", "invalid_candidates": int(n_invalid),
           "overall": _ranked(names, total, n_valid)}
    out["per_pair"] = {label: _ranked(names, pair_violations[i], int(pair_valid[i]))
                       for i, label in enumerate(pair_labels)}
    return out


def lines(block: dict, max_pairs: int = 8) -> list[str]:
    """Console lines for a `nothing_feasible` block (at most `max_pairs` pair lines)."""
    if block["stage"] != "closed-form constraints":
        reasons = ", ".join(f"{k} {v}" for k, v in block["rejected_by_reason"].items())
        return [f"no feasible design: the time domain rejected every closed-form-feasible "
                f"design ({reasons or 'no design was rolled out'})"]
    overall = block["overall"]
    if not overall["valid"]:
        return [f"no feasible design: none of the candidates is valid "
                f"({block['invalid_candidates']} flagged; see the status column)"]
    if overall["emptied_by"]:
        head = ("no feasible design: every valid candidate violates "
                + ", ".join(overall["emptied_by"]))
    else:
        head = ("no feasible design: no single constraint removes everything; removed by "
                + ", ".join(f"{k} {v}" for k, v in overall["violations"].items()))
    out = [head]
    pairs = list(block["per_pair"].items())
    for label, p in pairs[:max_pairs]:
        if not p["valid"]:
            why = "no valid candidate"
        elif p["emptied_by"]:
            why = "emptied by " + ", ".join(p["emptied_by"])
        else:
            why = "removed by " + ", ".join(f"{k} {v}" for k, v in p["violations"].items())
        out.append(f"  {label}: {why}")
    if len(pairs) > max_pairs:
        out.append(f"  ... {len(pairs) - max_pairs} more pairs in summary.json "
                   "(nothing_feasible.per_pair)")
    return out


def time_domain(verify_summary: dict) -> dict:
    """The `nothing_feasible` block when the closed form kept designs but the time domain
    rejected all of them."""
    return {"stage": "time domain", "rejected_by_reason": verify_summary["rejected_by_reason"],
            "why": verify_summary["why"]}
