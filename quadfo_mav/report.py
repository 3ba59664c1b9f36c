"""Plots of the paper's figures 3–11 and ``report.md`` for a run directory.

Inputs are documented structures, not simulation internals, so any source can use this module (the
in-process simulation, the SITL, the offboard client on flight logs):

- ``series``: ``{controller name: TimeSeries}`` (:mod:`quadfo_mav.timeseries`);
- ``metrics``: the metrics.json document (``{"run": {...}, "controllers": {name: compute_metrics(...)}}``,
  see :func:`metrics_document`);
- ``config``: the resolved configuration (config.yaml: ``controllers: {name: gains}``, ``vehicle``,
  ``scenario``, ``sim``), optional: without it the predefined-time checks are skipped.

:func:`write_report` draws the PNGs and writes report.md; :func:`load_run` reads a run directory back
(``quadfo-mav report RUN_DIR``). Every verdict in the report is computed from the metrics; nothing is
hard-coded.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from .metrics import CONTROL_SIGNALS
from .timeseries import CHANNELS, TimeSeries

METRICS_SCHEMA = "quadfo-mav/metrics/1"
PROPOSED, COMPARATOR, BASELINE = "ptfsmc", "pttsmm", "pid"
_LABEL = {"ptfsmc": "PTFSMC (proposed)", "pttsmm": "PTTSMM", "pid": "cascade PID"}
_COLOR = {"ptfsmc": "tab:blue", "pttsmm": "tab:red", "pid": "tab:green"}
_SYM = {"x": "x", "y": "y", "z": "z", "phi": "φ", "theta": "θ", "psi": "ψ"}
_POS, _ANG = CHANNELS[:3], CHANNELS[3:]
_MAX_POINTS = 20000

FIGURES = (
    ("fig03_positions.png", "Figure 3: positions x, y, z"),
    ("fig04_angles.png", "Figure 4: roll, pitch and yaw angles"),
    ("fig05_angle_errors.png", "Figure 5: angle errors e_φ, e_θ, e_ψ"),
    ("fig06_position_errors.png", "Figure 6: position errors e_x, e_y, e_z"),
    ("fig07_sigma_angles.png", "Figure 7: sliding surfaces of the angles σ_φ, σ_θ, σ_ψ"),
    ("fig08_sigma_positions.png", "Figure 8: sliding surfaces of the positions σ_x, σ_y, σ_z"),
    ("fig09_torques.png", "Figure 9: torques τ_φ, τ_θ, τ_ψ (and total thrust)"),
    ("fig10_path_3d.png", "Figure 10: 3-D trajectories"),
    ("fig11_path_2d.png", "Figure 11: 2-D trajectories (x-y plane)"),
)


def label(name: str) -> str:
    return _LABEL.get(name, name)


def _color(name: str, k: int) -> str:
    return _COLOR.get(name, f"C{k + 3}")


# ------------------------------------------------------------------------------------------ figures
def _stride(n: int) -> int:
    return max(1, int(math.ceil(n / _MAX_POINTS)))


def _figure(rows: int, height: float = 2.3):
    from matplotlib.figure import Figure  # the object API: no global backend state (Agg when saving)

    fig = Figure(figsize=(9.0, 0.6 + height * rows), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _timeplot(series: Mapping[str, TimeSeries], rows: Sequence[tuple[str, Any]], path: Path,
              reference: Any = None, xlabel: str = "t (s)", truth: Any = None) -> bool:
    """One subplot per (ylabel, getter(name, series) -> 1-D array or None); ``reference(series, row)`` in black;
    ``truth(series, row)`` (1-D array or None) dotted in each controller's colour: the true state beside the estimate."""
    fig, axes = _figure(len(rows))
    drawn = False
    for r, (ylabel, get) in enumerate(rows):
        ax = axes[r]
        if reference is not None and series:
            first = next(iter(series.values()))
            k = _stride(len(first))
            ref = reference(first, r)
            if ref is not None:
                ax.plot(first.t_s[::k], ref[::k], "k--", lw=1.0, label="reference")
        for c, (name, s) in enumerate(series.items()):
            y = get(name, s)
            if y is None:
                continue
            k = _stride(len(s))
            est = " (estimate)" if truth is not None and s.has_truth else ""
            ax.plot(s.t_s[::k], y[::k], color=_color(name, c), lw=1.0, label=label(name) + est)
            drawn = True
            yt = truth(s, r) if truth is not None and s.has_truth else None
            if yt is not None:
                ax.plot(s.t_s[::k], yt[::k], color=_color(name, c), lw=1.0, ls=":", label=label(name) + " (truth)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in axes:  # the legend goes on the first subplot that has labelled curves
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize="small")
            break
    axes[-1].set_xlabel(xlabel)
    fig.savefig(path, dpi=110)
    return drawn


def _sigma(s: TimeSeries, c: int):
    if s.sigma is None or not np.any(s.sigma[:, c] != 0.0):
        return None
    return s.sigma[:, c]


def plot_figures(out_dir: Path | str, series: Mapping[str, TimeSeries]) -> list[tuple[str, str]]:
    """Draw figures 3–11 into ``out_dir``; returns (file name, caption) of those drawn."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    drawn = []
    err = {n: s.tracking_error for n, s in series.items()}

    def add(i: int, ok: bool = True):
        if ok:
            drawn.append(FIGURES[i])

    _timeplot(series, [(f"{a} (m)", (lambda n, s, j=j: s.pos_nwu_m[:, j])) for j, a in enumerate("xyz")],
              out / FIGURES[0][0], reference=lambda s, j: s.ref_pos_nwu_m[:, j],
              truth=lambda s, j: s.true_pos_nwu_m[:, j])
    add(0)
    _timeplot(series, [(f"{_SYM[a]} (rad)", (lambda n, s, j=j: s.euler_rad[:, j])) for j, a in enumerate(_ANG)],
              out / FIGURES[1][0], reference=lambda s, j: s.ref_yaw_rad if j == 2 else None,
              truth=lambda s, j: s.true_euler_rad[:, j])
    add(1)
    _timeplot(series, [(f"e_{_SYM[a]} (rad)", (lambda n, s, j=j: err[n][:, 3 + j])) for j, a in enumerate(_ANG)],
              out / FIGURES[2][0])
    add(2)
    _timeplot(series, [(f"e_{a} (m)", (lambda n, s, j=j: err[n][:, j])) for j, a in enumerate("xyz")],
              out / FIGURES[3][0], truth=lambda s, j: s.true_pos_nwu_m[:, j] - s.ref_pos_nwu_m[:, j])
    add(3)
    ok = _timeplot(series, [(f"σ_{_SYM[a]}", (lambda n, s, j=j: _sigma(s, 3 + j))) for j, a in enumerate(_ANG)],
                   out / FIGURES[4][0])
    add(4, ok)
    ok = _timeplot(series, [(f"σ_{a}", (lambda n, s, j=j: _sigma(s, j))) for j, a in enumerate("xyz")],
                   out / FIGURES[5][0])
    add(5, ok)
    _timeplot(series, [(f"τ_{_SYM[a]} (N m)", (lambda n, s, j=j: s.torque_flu_nm[:, j])) for j, a in enumerate(_ANG)]
              + [("T (N)", lambda n, s: s.thrust_n)], out / FIGURES[6][0])
    add(6)

    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 6.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    if series:
        first = next(iter(series.values()))
        k = _stride(len(first))
        ax.plot(*first.ref_pos_nwu_m[::k].T, "k--", lw=1.0, label="reference")
    for c, (name, s) in enumerate(series.items()):
        k = _stride(len(s))
        ax.plot(*s.pos_nwu_m[::k].T, color=_color(name, c), lw=1.0, label=label(name))
        if s.has_truth:
            ax.plot(*s.true_pos_nwu_m[::k].T, color=_color(name, c), lw=1.0, ls=":", label=label(name) + " (truth)")
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    ax.legend(loc="best", fontsize="small")
    fig.savefig(out / FIGURES[7][0], dpi=110)
    add(7)

    fig = Figure(figsize=(6.5, 6.0), layout="constrained")
    ax = fig.add_subplot()
    if series:
        ax.plot(first.ref_pos_nwu_m[::k, 0], first.ref_pos_nwu_m[::k, 1], "k--", lw=1.0, label="reference")
    for c, (name, s) in enumerate(series.items()):
        k = _stride(len(s))
        ax.plot(s.pos_nwu_m[::k, 0], s.pos_nwu_m[::k, 1], color=_color(name, c), lw=1.0, label=label(name))
        if s.has_truth:
            ax.plot(s.true_pos_nwu_m[::k, 0], s.true_pos_nwu_m[::k, 1], color=_color(name, c), lw=1.0, ls=":",
                    label=label(name) + " (truth)")
    ax.set_xlabel("x (m, north)"), ax.set_ylabel("y (m, west)"), ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.savefig(out / FIGURES[8][0], dpi=110)
    add(8)
    return drawn


# ------------------------------------------------------------------------------------------- claims
@dataclass
class Claim:
    claim: str
    """What the paper says (paraphrased, with where)."""
    verdict: str
    """'held', 'did not hold', 'partly held' or 'not tested'."""
    evidence: str
    """The numbers behind the verdict, in a sentence."""


def _f(x: Any, unit: str = "", nd: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and (abs(x) >= 1e4 or (x != 0 and abs(x) < 10 ** -nd)):
        return f"{x:.{nd}g}{unit}"
    return f"{x:.{nd}f}{unit}" if isinstance(x, float) else f"{x}{unit}"


def _ms(x: Any) -> str:
    """A settling time: seconds with 2 decimals, or 'not settled'."""
    return "not settled" if x is None else f"{x:.2f} s"


def _verdict(wins: int, total: int) -> str:
    if total == 0:
        return "not tested"
    if wins == total:
        return "held"
    if wins == 0:
        return "did not hold"
    if 4 * wins >= 3 * total:
        return "mostly held"
    return "partly held" if 2 * wins >= total else "mostly did not hold"


def _lower(pairs) -> tuple[int, int]:
    """(how many a < b, how many comparable) over (a, b) pairs; ties and missing values do not count."""
    wins = total = 0
    for a, b in pairs:
        if a is None or b is None or a == b:
            continue
        total += 1
        wins += a < b
    return wins, total


def _settle_cmp(a: float | None, b: float | None) -> bool | None:
    """Whether settling time a beats b (not settled is worst); None when neither settled."""
    if a is None and b is None:
        return None
    if b is None:
        return True
    if a is None:
        return False
    return a < b


def _gains(config: Mapping[str, Any] | None, name: str) -> Mapping[str, Any] | None:
    if not config:
        return None
    g = (config.get("controllers") or {}).get(name)
    return g if isinstance(g, Mapping) else None


def _loop_times(gains: Mapping[str, Any] | None, channel: str) -> tuple[float, float] | None:
    """(Tc, Td) of the loop that controls ``channel``, if the gains have them."""
    if not gains:
        return None
    loop = gains.get("position" if channel in _POS else "attitude")
    if not isinstance(loop, Mapping) or "Tc" not in loop or "Td" not in loop:
        return None
    return float(loop["Tc"]), float(loop["Td"])


def _own_steps(ctl: Mapping[str, Any], config: Mapping[str, Any] | None, name: str):
    """(m, channel, k, Tc, Td) for each step of a sliding-mode controller's channel that the channel itself made
    (other channels' steps barely move its σ), leaving out attitude steps held level by the ground at the
    window's end (not attitude tracking)."""
    m, g = ctl.get(name), _gains(config, name)
    if m is None or g is None:
        return
    landed = m.get("on_ground_at_step_end") or []
    for ch in CHANNELS:
        times = _loop_times(g, ch)
        if times is None:
            continue
        for k, amp in enumerate(m[ch].get("step_amplitude", [])):
            if amp is None or abs(amp) <= 1e-9 or (ch in _ANG and k < len(landed) and landed[k]):
                continue
            yield (m, ch, k) + times


def evaluate_claims(metrics: Mapping[str, Any], config: Mapping[str, Any] | None = None) -> list[Claim]:
    """The paper's claims (Section 5) checked against this run's metrics; see the module docstring."""
    ctl = metrics.get("controllers", {})
    out: list[Claim] = []
    p, c = ctl.get(PROPOSED), ctl.get(COMPARATOR)
    others = [(n, ctl[n]) for n in (COMPARATOR, BASELINE) if n in ctl]
    diverged = [n for n, m in ctl.items() if m.get("diverged_at_s") is not None]
    for n in diverged:
        out.append(Claim(f"{label(n)} completes the scenario", "did not hold",
                         f"{label(n)} diverged at t = {ctl[n]['diverged_at_s']:.3f} s; its metrics cover the run "
                         "up to then only."))

    if p is not None and others:
        # 1. Accuracy of position tracking (Figures 3, 6).
        for on, om in others:
            wins, total = _lower((p[ch]["iae"], om[ch]["iae"]) for ch in _POS)
            ev = "; ".join(f"{ch}: {_f(p[ch]['iae'])} vs {_f(om[ch]['iae'])} m s" for ch in _POS)
            out.append(Claim(
                f"PTFSMC tracks the positions more accurately than {label(on)} (Figures 3 and 6)",
                _verdict(wins, total), f"IAE of PTFSMC vs {label(on)}, {ev}; PTFSMC lower on {wins} of {total} "
                                       "channels that differ."))
        # 2. Settling after position steps (Figure 6: "minimum settling time").
        for on, om in others:
            wins = total = 0
            slower = []
            for ch in _POS:
                for k, amp in enumerate(p[ch].get("step_amplitude", [])):
                    if amp is None or abs(amp) <= 1e-9:
                        continue
                    r = _settle_cmp(p[ch]["settling_s"][k], om[ch]["settling_s"][k])
                    if r is None:
                        continue
                    total += 1
                    wins += bool(r)
                    if not r:
                        slower.append(f"{ch} at {metrics_step(p, k):g} s ({_ms(p[ch]['settling_s'][k])} vs "
                                      f"{_ms(om[ch]['settling_s'][k])})")
            ev = (f"PTFSMC settled (2 % band) sooner than {label(on)} on {wins} of {total} position steps"
                  + (f"; slower or unsettled: {', '.join(slower)}" if slower else "") + ".")
            out.append(Claim(f"PTFSMC has the shortest settling time after the position steps, vs {label(on)} "
                             "(Figure 6)", _verdict(wins, total), ev))
        # 3. Pitch returns to zero rapidly (Figure 5).
        for on, om in others:
            ka, ki = ("max_abs_err_airborne", "iae_airborne") if "iae_airborne" in p["theta"] else ("max_abs_err", "iae")
            a, bb = p["theta"].get(ka), om["theta"].get(ka)
            ia, ib = p["theta"].get(ki), om["theta"].get(ki)
            wins, total = _lower([(a, bb), (ia, ib)])
            where = " while airborne" if ka.endswith("airborne") else ""
            out.append(Claim(f"The pitch error of PTFSMC returns to zero faster than that of {label(on)} (Figure 5)",
                             _verdict(wins, total),
                             f"max |e_θ| after 1 s{where}: {_f(a)} vs {_f(bb)} rad; IAE of e_θ{where}: {_f(ia)} vs "
                             f"{_f(ib)} rad s."))
        # 4. Smooth torques (Figure 9).
        for on, om in others:
            sig = ("tau_phi", "tau_theta", "tau_psi")
            wins, total = _lower((p[s]["total_variation"], om[s]["total_variation"]) for s in sig)
            ev = "; ".join(f"{s}: {_f(p[s]['total_variation'])} vs {_f(om[s]['total_variation'])} N m" for s in sig)
            out.append(Claim(f"PTFSMC's torques are smoother (less chattering) than {label(on)}'s (Figure 9)",
                             _verdict(wins, total), f"Total variation, {ev}; PTFSMC lower on {wins} of {total} "
                                                    "torques that differ."))
        # 5. 3-D path (Figures 10, 11).
        for on, om in others:
            ra = math.sqrt(sum(p[ch]["rmse"] ** 2 for ch in _POS))
            rb = math.sqrt(sum(om[ch]["rmse"] ** 2 for ch in _POS))
            out.append(Claim(f"PTFSMC follows the 3-D path better than {label(on)} (Figures 10 and 11)",
                             _verdict(*_lower([(ra, rb)])),
                             f"RMS 3-D position error {_f(ra)} m vs {_f(rb)} m."))
    if p is not None and c is not None:
        # 6. Sliding surfaces: smaller peaks, fast convergence (Figures 7, 8).
        wins, total = _lower((a, bb) for ch in CHANNELS
                             for a, bb in zip(p[ch].get("sigma_peak", []), c[ch].get("sigma_peak", [])))
        out.append(Claim("PTFSMC's sliding surfaces have smaller peaks after the steps than PTTSMM's (Figures 7, 8)",
                         _verdict(wins, total),
                         f"Peak |σ| lower for PTFSMC in {wins} of {total} channel-steps (the two σ are different "
                         "functions of the error, so this compares shapes, not like quantities)."))
    # 7. Steady-state errors are "nil" (Figures 5, 6).
    for n, m in ctl.items():
        landed = m.get("on_ground_at_step_end") or []
        worst_pos = max((v for ch in _POS for v in m[ch].get("steady_abs_err", []) if v is not None), default=None)
        worst_ang = max((v for ch in _ANG for k, v in enumerate(m[ch].get("steady_abs_err", []))
                         if v is not None and not (k < len(landed) and landed[k])), default=None)
        if worst_pos is None or worst_ang is None:
            continue
        ok = int(worst_pos <= 0.01) + int(worst_ang <= 0.01)
        skipped = [metrics_step(m, k) for k, g in enumerate(landed) if g]
        note = (f" Angle errors of the step(s) at {', '.join(f'{t:g} s' for t in skipped)} are left out: the vehicle "
                "was resting on the ground (held level) at their end." if skipped else "")
        out.append(Claim(f"Tracking errors of {label(n)} are nil before each next step (Figures 5, 6; here: within "
                         "1 cm and 0.01 rad over the last second of every step)", _verdict(ok, 2),
                         f"Worst error in those last seconds: {_f(worst_pos)} m (positions), {_f(worst_ang)} rad "
                         "(angles)." + note))
    # 8. Predefined time (Theorem 1 and SPEC §5 caveat): σ by Td, e by Td + Tc.
    for n in (PROPOSED, COMPARATOR):
        s_ok = s_tot = e_ok = e_tot = l_ok = l_tot = a_ok = 0
        s_late, e_late, l_late = [], [], []
        residual = []  # sigma_steady / sigma_peak of the channel-steps counted
        for m, ch, k, tc, td in _own_steps(ctl, config, n):
            ss, peak = m[ch]["sigma_settling_s"][k], m[ch]["sigma_peak"][k]
            if peak:
                s_tot += 1
                steady = (m[ch].get("sigma_steady") or [None] * (k + 1))[k]
                if steady is not None:
                    residual.append(steady / peak)
                if ss is not None and ss <= td:
                    s_ok += 1
                else:
                    s_late.append(f"{ch}@{metrics_step(m, k):g}s: {_ms(ss)} > Td = {td:g} s")
            es = m[ch]["settling_s"][k]
            ea = m[ch]["settling_abs_s"][k]
            a_ok += ea is not None and ea <= td + tc
            e_tot += 1
            if es is not None and es <= td + tc:
                e_ok += 1
            else:
                e_late.append(f"{ch}@{metrics_step(m, k):g}s: {_ms(es)} > Td + Tc = {td + tc:g} s")
            if es is not None and ss is not None and peak:
                l_tot += 1
                if es - ss <= tc:
                    l_ok += 1
                else:
                    l_late.append(f"{ch}@{metrics_step(m, k):g}s: {es - ss:.2f} s > Tc = {tc:g} s")
        if s_tot:
            out.append(Claim(
                f"{label(n)}: σ reaches the sliding manifold within the predefined time Td after every step",
                _verdict(s_ok, s_tot),
                f"|σ| fell to 2 % of its peak (or 1e-3) within Td in {s_ok} of {s_tot} steps of the channels"
                + (f"; late: {', '.join(s_late[:6])}{' ...' if len(s_late) > 6 else ''}" if s_late else "") + "."
                + (f" Before the next step |σ| was still up to {100 * max(residual):.1f} % of its peak (median "
                   f"{100 * float(np.median(residual)):.1f} %): σ is held near, not at, 0." if residual and
                   max(residual) > 0.02 else "")))
        if e_tot:
            note = (" On σ = 0 PTFSMC's error obeys ë + γė + Φ(e) = 0 (SPEC §5): a second-order equation, "
                    "asymptotically stable but with no predefined settling time, which Theorem 1 treats as first "
                    "order; these numbers measure what that gives." if n == PROPOSED else
                    " PTTSMM's manifold ė + Φ(e) = 0 is first order, so its e should settle within Tc of reaching it.")
            out.append(Claim(
                f"{label(n)}: the tracking error settles within Td + Tc after every step (predefined time)",
                _verdict(e_ok, e_tot),
                f"e entered and stayed in the 2 % band within Td + Tc in {e_ok} of {e_tot} steps"
                + (f"; late: {', '.join(e_late[:6])}{' ...' if len(e_late) > 6 else ''}" if e_late else "")
                + f". With the absolute band (1 cm, 0.01 rad) instead: {a_ok} of {e_tot}." + note))
        if l_tot:
            out.append(Claim(
                f"{label(n)}: once σ has settled, the tracking error settles within Tc (Theorem 1's manifold time)",
                _verdict(l_ok, l_tot),
                f"time from σ settled to e settled (2 % band) was within Tc in {l_ok} of {l_tot} steps where both "
                "settled" + (f"; longer: {', '.join(l_late[:6])}{' ...' if len(l_late) > 6 else ''}" if l_late else "")
                + "."))
    return out


def caveat_table(metrics: Mapping[str, Any], config: Mapping[str, Any] | None) -> str:
    """SPEC §5 caveat, measured: per step, σ settling vs Td and e settling vs Tc for the sliding-mode
    controllers ('' when there is nothing to show)."""
    ctl = metrics.get("controllers", {})
    lines = []
    for n in (PROPOSED, COMPARATOR):
        for m, ch, k, tc, td in _own_steps(ctl, config, n):
            ss, es = m[ch]["sigma_settling_s"][k], m[ch]["settling_s"][k]
            lag = es - ss if es is not None and ss is not None else None
            lines.append(f"| {label(n)} | {_SYM[ch]} | {metrics_step(m, k):g} | {_cell(ss, 3) if ss is not None else 'ns'} "
                         f"| {td:g} | {_cell(es, 3) if es is not None else 'ns'} | "
                         f"{_cell(lag, 3) if lag is not None else '—'} | {tc:g} |")
    if not lines:
        return ""
    head = ["| controller | channel | step (s) | σ settled (s) | Td (s) | e settled, 2 % (s) | e after σ (s) | Tc (s) |",
            "|---|---|---|---|---|---|---|---|"]
    return "\n".join(head + lines)


def metrics_step(m: Mapping[str, Any], k: int) -> float:
    steps = m.get("step_times_s", [])
    return float(steps[k]) if k < len(steps) else float("nan")


# ------------------------------------------------------------------------------------------- tables
def _cell(x: Any, nd: int = 4) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


def metrics_tables(metrics: Mapping[str, Any]) -> str:
    ctl = metrics.get("controllers", {})
    names = list(ctl)
    lines = ["### Tracking (whole run; max |e| after the first second)", "",
             "| channel | controller | RMSE | IAE | ISE | ITAE | max abs err |", "|---|---|---|---|---|---|---|"]
    for ch in CHANNELS:
        unit = "m" if ch in _POS else "rad"
        for n in names:
            m = ctl[n][ch]
            lines.append(f"| {_SYM[ch]} ({unit}) | {label(n)} | {_cell(m['rmse'])} | {_cell(m['iae'])} | "
                         f"{_cell(m['ise'])} | {_cell(m['itae'])} | {_cell(m['max_abs_err'])} |")
    steps = next(iter(ctl.values()), {}).get("step_times_s", [])
    head = " | ".join(f"{t:g} s" for t in steps)
    sep = "|---" * (2 + len(steps)) + "|"
    for key, title in (("settling_s", "Settling time after each step, 2 % band (s; — no step, ns not settled)"),
                       ("settling_abs_s", "Settling time after each step, 1 cm / 0.01 rad band (s; ns not settled)"),
                       ("overshoot", "Overshoot (fraction of the step)"),
                       ("sigma_settling_s", "σ settling after each step (s; — no σ)")):
        lines += ["", f"### {title}", "", f"| channel | controller | {head} |", sep]
        for ch in CHANNELS:
            for n in names:
                m = ctl[n][ch]
                cells = []
                for k, v in enumerate(m.get(key, [])):
                    amp = (m.get("step_amplitude") or [None] * len(steps))[k]
                    no_step = amp is None or abs(amp) <= 1e-9
                    if v is None and key == "settling_s" and not no_step:
                        cells.append("ns")
                    elif v is None and key == "settling_abs_s":
                        cells.append("ns")
                    elif v is None and key == "sigma_settling_s" and m["sigma_peak"][k] is not None:
                        cells.append("ns")
                    else:
                        cells.append(_cell(v, 3))
                lines.append(f"| {_SYM[ch]} | {label(n)} | " + " | ".join(cells) + " |")
    lines += ["", "### Control signals (commanded; thrust in N, torques in N m)", "",
              "| signal | controller | effort ∫u² dt | total variation |", "|---|---|---|---|"]
    for s in CONTROL_SIGNALS:
        for n in names:
            lines.append(f"| {s} | {label(n)} | {_cell(ctl[n][s]['effort'])} | {_cell(ctl[n][s]['total_variation'])} |")
    flags = list(next(iter(ctl.values()), {}).get("saturation_s", {}))
    lines += ["", "### Time each saturation was active (s)", "",
              "| controller | " + " | ".join(flags) + " |", "|---" * (1 + len(flags)) + "|"]
    for n in names:
        sat = ctl[n]["saturation_s"]
        lines.append(f"| {label(n)} | " + " | ".join(_cell(sat[f], 3) for f in flags) + " |")
    return "\n".join(lines)


def summary_table(metrics: Mapping[str, Any], timing: Mapping[str, float] | None = None) -> str:
    """A one-screen plain-text table of the run (what `quadfo-mav sim` prints at the end)."""
    ctl = metrics.get("controllers", {})
    hdr = (f"{'controller':<12} {'RMSE x':>8} {'y':>7} {'z':>7} {'φ':>8} {'θ':>8} {'ψ':>8}  "
           f"{'max settle':>10} {'TV τ':>8} {'sat':>6}" + (f" {'RTF':>6}" if timing else ""))
    units = (f"{'':<12} {'(cm)':>8} {'(cm)':>7} {'(cm)':>7} {'(mrad)':>8} {'(mrad)':>8} {'(mrad)':>8}  "
             f"{'pos (s)':>10} {'(N m)':>8} {'(s)':>6}" + (f" {'(×)':>6}" if timing else ""))
    lines = [hdr, units, "-" * len(hdr)]
    for n, m in ctl.items():
        settles = [v for ch in _POS for v, a in zip(m[ch]["settling_s"], m[ch]["step_amplitude"])
                   if a is not None and abs(a) > 1e-9]
        worst = "ns" if any(v is None for v in settles) else (f"{max(settles):.2f}" if settles else "—")
        tv = sum(m[s]["total_variation"] or 0.0 for s in ("tau_phi", "tau_theta", "tau_psi"))
        row = (f"{n:<12} " + " ".join(f"{100 * (m[ch]['rmse'] or math.nan):>{8 if i == 0 else 7}.2f}"
                                      for i, ch in enumerate(_POS))
               + " " + " ".join(f"{1000 * (m[ch]['rmse'] or math.nan):>8.2f}" for ch in _ANG)
               + f"  {worst:>10} {tv:>8.3g} {m['saturation_s']['any'] or 0.0:>6.2f}")
        if timing:
            rtf = timing.get(n)
            row += f" {rtf:>6.1f}" if rtf else f" {'':>6}"
        if m.get("diverged_at_s") is not None:
            row += f"  DIVERGED at {m['diverged_at_s']:.2f} s"
        lines.append(row)
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------- truth
def on_truth(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics document with each controller's metrics taken on the true state where the run has it
    (``on_truth``), so that verdicts judge what the vehicle did rather than what its estimator said."""
    doc = dict(metrics)
    doc["controllers"] = {n: (m["on_truth"] if isinstance(m.get("on_truth"), Mapping) else m)
                          for n, m in metrics.get("controllers", {}).items()}
    return doc


def has_truth(metrics: Mapping[str, Any]) -> bool:
    return any(isinstance(m.get("on_truth"), Mapping) for m in metrics.get("controllers", {}).values())


def truth_tables(metrics: Mapping[str, Any]) -> str:
    """Tracking on the truth beside tracking on the estimate, and the estimation error per axis ('' without
    truth)."""
    ctl = {n: m for n, m in metrics.get("controllers", {}).items() if isinstance(m.get("on_truth"), Mapping)}
    if not ctl:
        return ""
    lines = ["| controller | RMSE x / y / z on the estimate (cm) | RMSE x / y / z on the truth (cm) | "
             "offset at start x / y / z (cm) |", "|---|---|---|---|"]
    cm = lambda v: "—" if v is None else f"{100 * v:.1f}"
    for n, m in ctl.items():
        off = m.get("offset_at_start_m") or [None] * 3
        lines.append(f"| {label(n)} | {' / '.join(cm(m[ch]['rmse']) for ch in _POS)} | "
                     f"{' / '.join(cm(m['on_truth'][ch]['rmse']) for ch in _POS)} | {' / '.join(cm(v) for v in off)} |")
    lines += ["", "Estimation error (estimate − truth) per axis: RMS, mean and dominant time constant τ (first lag "
              "where its autocorrelation falls below 1/e).", "",
              "| controller | axis | RMS | mean | max abs | τ (s) |", "|---|---|---|---|---|---|"]
    units = {"x": "m", "y": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s", "phi": "rad", "theta": "rad",
             "psi": "rad"}
    for n, m in ctl.items():
        est = m.get("estimation") or {}
        for ax, unit in units.items():
            e = est.get(ax)
            if not e:
                continue
            lines.append(f"| {label(n)} | {_SYM.get(ax, ax)} ({unit}) | {_cell(e['rms'], 3)} | {_cell(e['mean'], 3)} | "
                         f"{_cell(e['max_abs'], 3)} | {_cell(e['tau_s'], 3)} |")
    return "\n".join(lines)


def _truth_sentence(metrics: Mapping[str, Any]) -> str:
    parts = []
    for n, m in metrics.get("controllers", {}).items():
        t, e = m.get("on_truth"), m.get("estimation")
        if not isinstance(t, Mapping) or not e:
            continue
        rt = math.sqrt(sum((t[ch]["rmse"] or 0.0) ** 2 for ch in _POS))
        re_ = math.sqrt(sum((m[ch]["rmse"] or 0.0) ** 2 for ch in _POS))
        ee = math.sqrt(sum((e[ax]["rms"] or 0.0) ** 2 for ax in ("x", "y", "z") if e.get(ax)))
        parts.append(f"{label(n)}: 3-D RMS position error {100 * rt:.1f} cm on the truth, {100 * re_:.1f} cm on "
                     f"the estimate; the estimate itself was {100 * ee:.1f} cm (3-D RMS) from the truth")
    return "; ".join(parts)


# ------------------------------------------------------------------------------------------- report
def render_markdown(metrics: Mapping[str, Any], config: Mapping[str, Any] | None,
                    figures: Sequence[tuple[str, str]]) -> str:
    run = metrics.get("run", {})
    ctl = metrics.get("controllers", {})
    lines = ["# quadfo-mav run report", ""]
    facts = [f"scenario **{run.get('scenario', '?')}**", f"controllers {', '.join(label(n) for n in ctl)}"]
    for key, fmt in (("duration_s", "duration {:g} s"), ("dt_s", "plant step {:g} s"),
                     ("control_dt_s", "control period {:g} s"), ("seed", "seed {}"),
                     ("fractional_method", "fractional method {}"), ("sensors", "sensors **{}**")):
        if run.get(key) is not None:
            facts.append(fmt.format(run[key]))
    g = _gains(config, PROPOSED)
    if g and "preset" in g:
        facts.append(f"PTFSMC gain preset **{g['preset']}**")
    lines += ["Run: " + ", ".join(facts) + ".", ""]
    if run.get("source"):
        lines += [f"Data source: {run['source']}.", ""]

    grounded = [(n, m.get("ground_contact_s")) for n, m in ctl.items() if (m.get("ground_contact_s") or 0) > 1.0]
    if grounded:
        lines += ["Ground contact: " + ", ".join(f"{label(n)} rested on the ground for {g:.1f} s" for n, g in grounded)
                  + ". While on the ground the vehicle is held level, so angle errors there measure the setpoint "
                  "the controller asked for, not attitude tracking (the paper's last reference is z = 0; its "
                  "model has no ground). Angle verdicts below use airborne samples.", ""]
    landed = [(n, m.get("landed_at_s"), m.get("landed_s")) for n, m in ctl.items() if m.get("landed_at_s") is not None]
    if landed:
        lines += ["Land detector: " + ", ".join(f"{label(n)} landed at {a:.2f} s ({d:.1f} s on the ground, rotors "
                                                f"idle)" for n, a, d in landed)
                  + ". Once landed the controller is reset and no longer stepped (config/land_detector.yaml), "
                  "so nothing winds up against the ground; position errors there are where the vehicle landed.", ""]
    truth = has_truth(metrics)
    claims = evaluate_claims(on_truth(metrics) if truth else metrics, config)
    if truth:
        lines += ["Ground truth: " + _truth_sentence(metrics) + ". The verdicts below and every tracking figure in "
                  "them are on the true state (what the vehicle did); the controller flew on the estimate.", ""]
    regime = run.get("sensors")
    lines += ["## Which of the paper's claims held in this run" + (f" (sensing: {regime})" if regime else ""), ""]
    if not claims:
        lines.append("No claim could be tested (the run needs PTFSMC and a comparator).")
    counts: dict[str, int] = {}
    for cl in claims:
        counts[cl.verdict] = counts.get(cl.verdict, 0) + 1
        lines.append(f"- **{cl.verdict.capitalize()}**: {cl.claim}. {cl.evidence}")
    if claims:
        lines += ["", "In total: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + "."]
    lines += ["", "Verdicts compare the metrics below: 'held' on every comparison, 'mostly held' on at least three "
              "quarters, 'partly held' on at least half, 'mostly did not hold' on fewer, 'did not hold' on none; "
              "ties are not counted. Settling uses the 2 % band of each step unless stated; σ 'settles' when |σ| stays "
              "below 2 % of its peak after the step (or 1e-3).", ""]
    cav = caveat_table(metrics, config)
    if cav:
        lines += ["## Predefined time, measured (SPEC §5 caveat)", "",
                  "Theorem 1 promises σ = 0 within Td and then e = 0 within Tc. On σ = 0, PTFSMC's error obeys "
                  "ë + γė + Φ(e) = 0, a second-order equation with no predefined settling time; PTTSMM's manifold "
                  "ė + Φ(e) = 0 is first order. The table shows, for every step of a channel, when σ and e "
                  "actually settled ('ns': not within the step's window; angle steps that end with the vehicle on the ground "
                  "are left out).", "", cav, ""]
    tt = truth_tables(metrics)
    if tt:
        lines += ["## Ground truth and the estimate", "", tt, ""]
    lines += ["## Metrics" + (" (on the estimate, what the controller saw)" if truth else ""), "",
              metrics_tables(metrics), ""]
    if figures:
        lines += ["## Figures (the paper's figures 3–11, all controllers overlaid)", ""]
        for fname, caption in figures:
            lines += [f"### {caption}", "", f"![{caption}]({fname})", ""]
    lines += ["## Definitions", "", "See `definitions` in metrics.json and docs/run-directory.md.", ""]
    return "\n".join(lines)


def write_report(out_dir: Path | str, series: Mapping[str, TimeSeries], metrics: Mapping[str, Any],
                 config: Mapping[str, Any] | None = None, figures: bool = True) -> Path:
    """Draw the figures (unless ``figures`` is False) and write ``report.md``; returns its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    drawn = plot_figures(out, series) if figures and series else []
    path = out / "report.md"
    path.write_text(render_markdown(metrics, config, drawn), encoding="utf-8")
    return path


# ----------------------------------------------------------------------------------- run directories
def metrics_document(run: Mapping[str, Any], per_controller: Mapping[str, Mapping[str, Any]],
                     definitions: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The metrics.json structure: ``schema``, ``run`` (facts, no wall-clock times), ``definitions``,
    ``controllers`` (name → :func:`~quadfo_mav.metrics.compute_metrics` output)."""
    doc: dict[str, Any] = {"schema": METRICS_SCHEMA, "run": dict(run)}
    if definitions is not None:
        doc["definitions"] = dict(definitions)
    doc["controllers"] = {n: dict(m) for n, m in per_controller.items()}
    return doc


def dump_metrics(doc: Mapping[str, Any]) -> str:
    """metrics.json text: deterministic (insertion order, repr floats, no NaN)."""
    return json.dumps(doc, indent=1, allow_nan=False, ensure_ascii=False) + "\n"


def load_run(run_dir: Path | str) -> tuple[dict[str, TimeSeries], dict[str, Any], dict[str, Any] | None]:
    """(series by controller, metrics document, resolved config or None) of a run directory."""
    d = Path(run_dir)
    mpath = d / "metrics.json"
    if not mpath.exists():
        raise FileNotFoundError(f"{d}: not a run directory (no metrics.json)")
    metrics = json.loads(mpath.read_text(encoding="utf-8"))
    series = {}
    for n in metrics.get("controllers", {}):
        p = d / f"timeseries-{n}.npz"
        if p.exists():
            series[n] = TimeSeries.load_npz(p)
    cpath = d / "config.yaml"
    config = yaml.safe_load(cpath.read_text(encoding="utf-8")) if cpath.exists() else None
    return series, metrics, config
