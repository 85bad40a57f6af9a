"""The cold-start study's summary table: one row per (robot, model)."""

from __future__ import annotations

from collections import Counter

import numpy as np


def _counts(values) -> str:
    """"NAME n; NAME n" of the values that are not "ok" (most frequent first), or "none"."""
    counter = Counter(v for v in values if v != "ok")
    return "; ".join(f"{name} {n}" for name, n in counter.most_common()) or "none"


def _percent(flags) -> float:
    flags = np.asarray(list(flags), dtype=bool)
    return 100.0 * flags.mean() if flags.size else float("nan")


def _certificate_columns(group: list) -> dict:
    """Per side: converged-and-certified % (outcome "ok" and the certificate conclusive and
    passed), converged-inconclusive (outcome "ok", nodes too coarse for the certificate: judged by
    the det sign alone) and refuted roots (any status) as counts; the agreement % of the judged
    statuses (the certificate applied to C's CONVERGED roots) and of the verdicts."""
    columns = {}
    for side in ("python", "c"):
        ok = [r for r in group if r[f"{side}_outcome"] == "ok"]
        columns[f"{side}_certified_percent"] = _percent(
            r[f"{side}_outcome"] == "ok" and r[f"{side}_certificate"] == "certified" for r in group)
        columns[f"{side}_inconclusive"] = sum(r[f"{side}_certificate"] == "inconclusive" for r in ok)
        columns[f"{side}_uncovered"] = sum(r[f"{side}_certificate"] == "none" for r in ok)
        columns[f"{side}_refuted"] = sum(r[f"{side}_certificate"] == "refuted" for r in group)
    columns["judged_status_agreement_percent"] = _percent(
        r["python_judged_status"] == r["c_judged_status"] for r in group)
    columns["certificate_agreement_percent"] = _percent(r["python_certificate"] == r["c_certificate"] for r in group)
    return columns


def summary_rows(rows: list) -> list:
    """Per (robot, model): configurations; converged-and-stable (outcome "ok") % of the Python
    and of the generated solves; the certificate's columns (``_certificate_columns``); status
    agreement %; the largest Python-C tip distance where both
    converged; the failures of each by outcome; the fine load paths that decided nothing, and the
    ok % over the configurations whose fine path decided (no fold or failure on the load path:
    there "the" shape exists, and BRANCH_CHANGED is a failure of the solver, not a snap)."""
    groups: dict = {}
    for row in rows:
        groups.setdefault((row["robot"], row["model"]), []).append(row)
    table = []
    for (robot, model), group in groups.items():
        both = [r["tip_python_c_m"] for r in group if np.isfinite(r["tip_python_c_m"])]
        decided = [r for r in group if r["fine_path"] == "ok"]
        table.append({
            "robot": robot, "model": model, "configurations": len(group),
            "python_ok_percent": _percent(r["python_outcome"] == "ok" for r in group),
            "c_ok_percent": _percent(r["c_outcome"] == "ok" for r in group),
            "decided": len(decided),
            "python_ok_decided_percent": _percent(r["python_outcome"] == "ok" for r in decided),
            "c_ok_decided_percent": _percent(r["c_outcome"] == "ok" for r in decided),
            **_certificate_columns(group),
            "status_agreement_percent": _percent(r["python_status"] == r["c_status"] for r in group),
            "both_converged": len(both), "max_tip_python_c_m": max(both) if both else float("nan"),
            "python_failures": _counts(r["python_outcome"] for r in group),
            "c_failures": _counts(r["c_outcome"] for r in group),
            "fine_path_undecided": _counts(r["fine_path"] for r in group),
            "max_load_number": max(r["load_number"] for r in group),
            "mean_python_time_s": float(np.mean([r["python_time_s"] for r in group])),
            "mean_c_time_s": float(np.mean([r["c_time_s"] for r in group])),
        })
    return table
