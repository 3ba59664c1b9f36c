"""report.py: verdicts follow the numbers (nothing hard-coded), figures and report.md from TimeSeries."""
import copy
import math

import numpy as np
import pytest

from quadfo_mav.metrics import compute_metrics
from quadfo_mav.report import evaluate_claims, load_run, metrics_document, dump_metrics, summary_table, write_report
from test_metrics import synthetic

CONFIG = {"controllers": {
    "ptfsmc": {"preset": "paper", "position": {"Tc": 2.0, "Td": 1.0}, "attitude": {"Tc": 0.8851, "Td": 0.5715}},
    "pttsmm": {"position": {"Tc": 2.0, "Td": 1.0}, "attitude": {"Tc": 0.8851, "Td": 0.5715}},
}}


def doc_with(better: str):
    """Two controllers with the same synthetic flight; ``better`` gets half the errors and σ and a
    quarter of the torque chattering."""
    base = synthetic(10.0)
    good = copy.deepcopy(base)
    good.pos_nwu_m = good.ref_pos_nwu_m + 0.5 * (base.pos_nwu_m - base.ref_pos_nwu_m)
    good.euler_rad = good.euler_sp_rad + 0.5 * (base.euler_rad - base.euler_sp_rad)
    good.sigma = 0.5 * base.sigma
    good.torque_flu_nm = 0.25 * base.torque_flu_nm
    return metrics_document({"scenario": "synthetic"}, {"ptfsmc": compute_metrics(good if better == "ptfsmc" else base),
                                                        "pttsmm": compute_metrics(good if better == "pttsmm" else base)})


def verdicts(doc):
    return {c.claim: c.verdict for c in evaluate_claims(doc, CONFIG)}


def test_verdicts_follow_the_numbers():
    a, b = verdicts(doc_with("ptfsmc")), verdicts(doc_with("pttsmm"))
    accuracy = "PTFSMC tracks the positions more accurately than PTTSMM (Figures 3 and 6)"
    path = "PTFSMC follows the 3-D path better than PTTSMM (Figures 10 and 11)"
    smooth = "PTFSMC's torques are smoother (less chattering) than PTTSMM's (Figure 9)"
    # z is exactly on its reference in both and τθ, τψ are zero in both: ties are not counted.
    assert a[accuracy] == "held" and b[accuracy] == "did not hold"
    assert a[path] == "held" and b[path] == "did not hold"
    assert a[smooth] == "held" and b[smooth] == "did not hold"
    assert a["The pitch error of PTFSMC returns to zero faster than that of PTTSMM (Figure 5)"] == "not tested"


def test_predefined_time_claims_use_the_gains():
    doc = doc_with("ptfsmc")
    claims = {c.claim: c for c in evaluate_claims(doc, CONFIG)}
    sig = claims["PTFSMC (proposed): σ reaches the sliding manifold within the predefined time Td after every step"]
    # σ_x = 0.5 e^{-4t}: below 2 % of its peak after ln(50)/4 = 0.98 s <= Td = 1 s after x's step at t = 0
    # (x does not step at 5 s, and σ of the other channels is identically 0: neither is counted).
    assert sig.verdict == "held" and "in 1 of 1 steps" in sig.evidence and "still up to" not in sig.evidence
    e = claims["PTFSMC (proposed): the tracking error settles within Td + Tc after every step (predefined time)"]
    assert "second-order" in e.evidence
    cfg = copy.deepcopy(CONFIG)
    cfg["controllers"]["ptfsmc"]["position"]["Td"] = 0.5  # now σ_x settles after Td
    sig2 = {c.claim: c for c in evaluate_claims(doc, cfg)}[sig.claim]
    assert sig2.verdict == "did not hold" and "0.98 s > Td = 0.5 s" in sig2.evidence
    assert not any("Td" in c.claim for c in evaluate_claims(doc, None))  # no gains, no such claim


def test_residual_sigma_is_stated():
    s = synthetic(10.0)
    s.sigma[:, 0] = np.exp(-s.t_s / 0.25) + 0.1  # σ_x levels off at 10 % of its peak
    doc = metrics_document({}, {"ptfsmc": compute_metrics(s)})
    sig = [c for c in evaluate_claims(doc, CONFIG) if c.claim.startswith("PTFSMC (proposed): σ reaches")][0]
    assert sig.verdict == "did not hold" and "still up to 9.1 % of its peak" in sig.evidence


def test_divergence_is_reported():
    doc = doc_with("ptfsmc")
    doc["controllers"]["pttsmm"]["diverged_at_s"] = 4.5
    text = " ".join(f"{c.verdict} {c.claim} {c.evidence}" for c in evaluate_claims(doc, CONFIG))
    assert "PTTSMM diverged at t = 4.500 s" in text
    assert "DIVERGED at 4.50 s" in summary_table(doc)


def test_write_and_load_a_run(tmp_path):
    s = synthetic(4.0)
    s.meta["controller"] = "ptfsmc"
    doc = metrics_document({"scenario": "synthetic"}, {"ptfsmc": compute_metrics(s)})
    (tmp_path / "metrics.json").write_text(dump_metrics(doc))
    s.save_npz(tmp_path / "timeseries-ptfsmc.npz")
    path = write_report(tmp_path, {"ptfsmc": s}, doc, CONFIG)
    text = path.read_text()
    assert "fig11_path_2d.png" in text and "| x (m) | PTFSMC (proposed) |" in text
    for f in ("fig03_positions.png", "fig07_sigma_angles.png", "fig10_path_3d.png"):
        assert (tmp_path / f).stat().st_size > 10_000
    series, metrics, config = load_run(tmp_path)
    assert metrics == doc and config is None and np.array_equal(series["ptfsmc"].t_s, s.t_s)
    with pytest.raises(FileNotFoundError):
        load_run(tmp_path / "nothing")
    with pytest.raises(ValueError):
        dump_metrics({"bad": math.nan})
