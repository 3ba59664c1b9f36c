"""`quadfo-mav bench`: correctness of the output only (no timing is asserted: the machine is shared)."""
import json
import math

import pytest

from quadfo_mav.bench import REQUIRED_KEYS, SECTIONS, format_table
from quadfo_mav.cli import main


@pytest.fixture(scope="module")
def quick():
    """One `bench --quick --json` run shared by the tests of this module (it is the slow part)."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        code = main(["bench", "--quick", "--json"])
    assert code == 0
    return json.loads(buf.getvalue())


def _finite_positive(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def test_json_has_the_issue_keys(quick):
    for k in REQUIRED_KEYS:
        assert k in quick, k
    assert set(quick["sections"]) == set(SECTIONS)
    assert quick["mode"] == "quick"


def test_every_figure_is_measured_or_says_why(quick):
    nm = quick["not_measured"]
    for k in ("plant_step_us", "rtf_inprocess", "rtf_mavlink_lockstep", "latency_us_p50", "latency_us_p99",
              "peak_rss_mb"):
        v = quick[k]
        if v is None:
            assert nm.get(k), f"{k} is missing without a reason"
        else:
            assert _finite_positive(v), (k, v)
            assert k not in nm
    for name, v in quick["controller_step_us"].items():
        if v is None:
            assert nm.get(f"controller_step_us.{name}")
        else:
            assert _finite_positive(v)
            assert quick["details"]["controller"]["controller_step_us"][name]["samples"] > 0


def test_every_speed_figure_is_also_in_floor_steps(quick):
    fl = quick["floor"]["us_per_step_by_section"]
    assert set(fl) == set(SECTIONS) and all(_finite_positive(v) for v in fl.values())
    assert min(fl.values()) <= quick["floor_us"] <= max(fl.values())
    steps = quick["floor_steps"]
    assert steps["plant_step_us"] == pytest.approx(quick["plant_step_us"] / fl["plant"], rel=1e-3)
    for m, v in quick["fractional_us_per_sample"].items():
        assert steps[f"fractional_us_per_sample.{m}"] == pytest.approx(v / fl["fractional"], rel=1e-3)
    for c, v in quick["controller_step_us"].items():
        if v is not None:
            assert steps[f"controller_step_us.{c}"] == pytest.approx(v / fl["controller"], rel=1e-3)
    for key, sec in (("rtf_inprocess", "inprocess"), ("rtf_campaign", "campaign"), ("rtf_mavlink_lockstep", "lockstep")):
        if quick[key] is not None:  # x real time -> wall us per simulated 1 ms step, in floor steps
            assert steps[key] == pytest.approx(1000.0 / quick[key] / fl[sec], rel=1e-3)
    for key in ("latency_us_p50", "latency_us_p99"):
        if quick[key] is not None:
            assert steps[key] == pytest.approx(quick[key] / fl["latency"], rel=1e-3)
    assert "floor steps" in format_table(quick)


def test_campaign_figure(quick):
    rec = quick["details"]["campaign"]["scalar"]
    assert _finite_positive(quick["rtf_campaign"]) and quick["rtf_campaign"] == rec["rtf"]
    assert rec["flights"] >= 1 and rec["rtf"] == pytest.approx(
        rec["flights"] * rec["simulated_s_per_flight"] / rec["wall_s"], rel=1e-3)
    if quick["rtf_campaign_batched"] is None:  # the batched engine's benchmark says why it is missing
        assert quick["not_measured"]["rtf_campaign_batched"]


def test_loop_figures_are_consistent(quick):
    if quick["latency_us_p50"] is not None:
        assert quick["latency_us_p50"] <= quick["latency_us_p99"]
        assert quick["details"]["latency"]["samples"] > 0
    if quick["rtf_mavlink_lockstep"] is not None:
        rec = quick["details"]["lockstep"]
        assert rec["repeats"] >= 1 and rec["rtf"]["min"] <= quick["rtf_mavlink_lockstep"] <= rec["rtf"]["max"]
    if quick["rtf_inprocess"] is not None:
        rec = quick["details"]["inprocess"]["ptfsmc"]["rtf"]
        assert rec["min"] <= quick["rtf_inprocess"] <= rec["max"]
        lo = quick["details"]["inprocess"]["loop_overhead"]
        assert lo["steps"] > 0 and _finite_positive(lo["loop_us_per_step"]["median"])
        # the loop without a controller costs less per step than the whole PTFSMC run (CPU)
        whole_us = 1e6 / quick["details"]["inprocess"]["ptfsmc"]["rtf_cpu"]["median"] * 1e-3
        assert lo["loop_us_per_step"]["median"] + lo["plant_replay_us_per_step"]["median"] < whole_us
    rt = quick["details"].get("latency", {}).get("realtime")
    if rt is not None:
        assert "not_measured" in rt or rt["p50_us"] <= rt["p99_us"]


def test_fractional_figures_and_accuracy(quick):
    fr = quick["fractional_us_per_sample"]
    assert set(fr) == {"sumexp", "oustaloup", "gl_short", "gl_full"}
    methods = quick["details"]["fractional"]["methods"]
    for m, v in fr.items():
        assert _finite_positive(v)
        hist = methods[m]["by_history"]
        assert set(hist) == {"1s", "5s"}
        for rec in hist.values():
            assert rec["samples"] == rec["repeats"] * rec["items_per_repeat"] > 0
            w = rec["wall"]
            assert w["min"] <= w["q1"] <= w["median"] <= w["q3"] <= w["max"]
            for kind in ("D", "I"):
                err = rec["accuracy"][kind]["rel_err_at_t"]
                assert math.isfinite(err) and err >= 0
        # the headline is the longest history's median
        assert v == pytest.approx(hist["5s"]["wall"]["median"], rel=1e-3)
        assert quick["fractional_rel_err"][m] == {k: hist["5s"]["accuracy"][k]["rel_err_at_t"] for k in ("D", "I")}
    # the accurate default is accurate (a correctness property, not a timing)
    acc = methods["sumexp"]["by_history"]["5s"]["accuracy"]
    assert acc["D"]["rel_err_at_t"] < 2e-3 and acc["I"]["rel_err_at_t"] < 1e-4


def test_baseline_ratios_are_the_quotient_of_the_two_figures(quick):
    for name, b in quick["baselines"].items():
        if "not_measured" in b:
            assert b["not_measured"]
            continue
        assert _finite_positive(b["us_per_sample"]) and _finite_positive(b["ratio"])
        assert b["vs_us_per_sample"] == quick["fractional_us_per_sample"]["sumexp"]
        assert b["ratio"] == pytest.approx(b["us_per_sample"] / b["vs_us_per_sample"], rel=1e-9)
        for rec in quick["details"]["baselines"]["packages"][name]["by_history"].values():
            assert rec["ratio_vs_24ch"] == pytest.approx(rec["wall"]["median"] / rec["ours_us_per_sample_24ch"])
            assert rec["ratio_vs_1ch"] == pytest.approx(rec["wall"]["median"] / rec["ours_us_per_sample_1ch"])


def test_memory_section_is_consistent(quick):
    if quick["peak_rss_mb"] is None:
        pytest.skip(quick["not_measured"]["peak_rss_mb"])
    loop = quick["details"]["memory"]["loop"]
    assert loop["final_state_finite"]
    assert quick["peak_rss_mb"] >= max(rss for _, rss in loop["rss_samples_mb"]) - 1e-6
    assert len(loop["rss_samples_mb"]) >= 3


def test_table_prints(quick, capsys):
    text = format_table(quick)
    assert "quadfo-mav bench (quick" in text
    assert "fractional sumexp @5s history" in text
    for k, reason in quick["not_measured"].items():
        if not reason.startswith("not requested"):
            assert "not measured" in text
    assert main(["bench", "--quick", "--only", "plant", "--repeats", "2"]) == 0
    out = capsys.readouterr().out
    assert "plant step [us]" in out and "figure" in out


def test_only_marks_the_rest_not_requested(capsys):
    assert main(["bench", "--quick", "--json", "--only", "plant", "--repeats", "2"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["sections"] == ["plant"]
    assert _finite_positive(r["plant_step_us"])
    assert r["not_measured"]["rtf_inprocess"].startswith("not requested")
    assert r["details"]["plant"]["plant_step_us"]["repeats"] == 2


def test_bad_options_are_user_errors(capsys):
    with pytest.raises(SystemExit) as e:
        main(["bench", "--only", "nonsense"])
    assert e.value.code == 2
    with pytest.raises(SystemExit):
        main(["bench", "--repeats", "0"])
