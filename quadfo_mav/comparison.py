"""The paper's comparison under several sensing regimes (``quadfo-mav sim --sensors all``): one table of
tracking on the truth and on the estimate per regime and controller, and which claim held in which regime.
Every figure and verdict is computed from the regimes' metrics documents (nothing hard-coded).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import yaml

from .report import evaluate_claims, label, on_truth

_POS = ("x", "y", "z")


def _cm(v: Any) -> str:
    return "—" if v is None else f"{100 * v:.1f}"


def regime_rows(docs: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (regime, controller): RMSE on the truth and the estimate, estimation RMS and τ (m, s)."""
    rows = []
    for regime, doc in docs.items():
        for name, m in doc.get("controllers", {}).items():
            t = m.get("on_truth") or m
            est = m.get("estimation") or {}
            rows.append({
                "sensors": regime, "controller": name,
                "rmse_truth_m": [t[ch]["rmse"] for ch in _POS],
                "rmse_estimate_m": [m[ch]["rmse"] for ch in _POS],
                "estimation_rms_m": [(est.get(ch) or {}).get("rms") for ch in _POS] if est else None,
                "estimation_tau_s": [(est.get(ch) or {}).get("tau_s") for ch in _POS] if est else None,
                "diverged_at_s": m.get("diverged_at_s"), "landed_at_s": m.get("landed_at_s"),
            })
    return rows


def claim_matrix(docs: Mapping[str, Mapping[str, Any]], configs: Mapping[str, Any]) -> dict[str, dict[str, str]]:
    """claim → {regime: verdict}, the verdicts on the true state of each regime's run."""
    out: dict[str, dict[str, str]] = {}
    for regime, doc in docs.items():
        for c in evaluate_claims(on_truth(doc), configs.get(regime)):
            out.setdefault(c.claim, {})[regime] = c.verdict
    return out


def render(docs: Mapping[str, Mapping[str, Any]], configs: Mapping[str, Any]) -> str:
    regimes = list(docs)
    run = next(iter(docs.values()), {}).get("run", {})
    lines = ["# The paper's comparison per sensing regime", "",
             f"Scenario **{run.get('scenario', '?')}**, {run.get('duration_s', '?')} s, seed {run.get('seed')}; "
             f"sensing regimes {', '.join(regimes)} (config/sensors.yaml, docs/sensing.md). Each regime's run "
             "directory is beside this file. Tracking is measured on the true state (what the vehicle did) and on "
             "the estimate (what the controller saw); with perfect sensing they are the same.", "",
             "| sensors | controller | RMSE x / y / z on the truth (cm) | on the estimate (cm) | estimate − truth RMS "
             "x / y / z (cm) | τ x / y / z (s) | landed at (s) |", "|---|---|---|---|---|---|---|"]
    for r in regime_rows(docs):
        tau = r["estimation_tau_s"]
        lines.append(
            f"| {r['sensors']} | {label(r['controller'])} | {' / '.join(_cm(v) for v in r['rmse_truth_m'])} | "
            f"{' / '.join(_cm(v) for v in r['rmse_estimate_m'])} | "
            f"{' / '.join(_cm(v) for v in r['estimation_rms_m']) if r['estimation_rms_m'] else '0'} | "
            f"{' / '.join('—' if v is None else f'{v:.1f}' for v in tau) if tau else '—'} | "
            + ("diverged at {:.1f}".format(r["diverged_at_s"]) if r["diverged_at_s"] is not None else
               "—" if r["landed_at_s"] is None else f"{r['landed_at_s']:.1f}") + " |")
    matrix = claim_matrix(docs, configs)
    lines += ["", "## Which claim held in which regime (verdicts on the true state)", "",
              "| claim | " + " | ".join(regimes) + " |", "|---" * (1 + len(regimes)) + "|"]
    for claim, v in matrix.items():
        lines.append(f"| {claim} | " + " | ".join(v.get(r, "not tested") for r in regimes) + " |")
    changed = [(c, v) for c, v in matrix.items() if len(set(v.get(r, "not tested") for r in regimes)) > 1]
    lines += [""]
    if changed:
        lines.append(f"{len(changed)} of {len(matrix)} verdicts change with the sensing regime:")
        for c, v in changed:
            lines.append(f"- {c}: " + "; ".join(f"{v.get(r, 'not tested')} with {r}" for r in regimes) + ".")
    else:
        lines.append(f"None of the {len(matrix)} verdicts changes with the sensing regime.")
    lines += ["", "Each regime's report.md gives the evidence behind its verdicts."]
    return "\n".join(lines) + "\n"


def write_comparison(out: Path | str, docs: Mapping[str, Mapping[str, Any]]) -> Path:
    """``comparison.md`` and ``comparison.json`` in ``out`` from the metrics documents by regime (the regimes'
    run directories are ``out/<regime>/``, whose config.yaml gives the gains for the predefined-time claims)."""
    out = Path(out)
    configs = {}
    for regime in docs:
        p = out / regime / "config.yaml"
        configs[regime] = yaml.safe_load(p.read_text(encoding="utf-8")) if p.exists() else None
    (out / "comparison.json").write_text(json.dumps({"rows": regime_rows(docs), "claims": claim_matrix(docs, configs)},
                                                    indent=1, allow_nan=False) + "\n", encoding="utf-8")
    path = out / "comparison.md"
    path.write_text(render(docs, configs), encoding="utf-8")
    return path
