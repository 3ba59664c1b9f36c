"""`quadfo-mav report RUN_DIR`: redraw the figures and report.md of a run directory.

Reads metrics.json, config.yaml and timeseries-<controller>.npz (docs/run-directory.md) and writes the PNGs
and report.md again (into RUN_DIR, or --out). With --recompute the metrics are computed afresh from the
stored time series (and metrics.json rewritten), e.g. after a change to the metric definitions; a run saved
with --save-every then gives metrics of the thinned series.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..config import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", metavar="RUN_DIR", help="a run directory written by 'quadfo-mav sim' (or fly)")
    parser.add_argument("--out", metavar="DIR", help="write the figures and report.md here instead of RUN_DIR")
    parser.add_argument("--recompute", action="store_true",
                        help="recompute metrics.json from the stored time series before drawing")
    parser.add_argument("--no-plots", action="store_true", help="write report.md only")


def run(args: argparse.Namespace) -> int:
    from ..metrics import compute_metrics_with_truth, definitions
    from ..report import dump_metrics, load_run, metrics_document, summary_table, write_report

    d = Path(args.run_dir)
    try:
        series, metrics, config = load_run(d)
    except FileNotFoundError as e:
        raise ConfigError(str(e)) from None
    except (OSError, ValueError) as e:
        raise ConfigError(f"{d}: cannot read the run directory: {e}") from None
    missing = [n for n in metrics.get("controllers", {}) if n not in series]
    out = Path(args.out) if args.out else d
    if args.recompute:
        if missing:
            raise ConfigError(f"{d}: --recompute needs the time series of {', '.join(missing)} "
                              f"(timeseries-<controller>.npz)")
        metrics = metrics_document(metrics.get("run", {}), {n: compute_metrics_with_truth(s) for n, s in series.items()},
                                   definitions())
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(dump_metrics(metrics), encoding="utf-8")
    path = write_report(out, series, metrics, config, figures=not args.no_plots)
    print(summary_table(metrics))
    if missing and not args.no_plots:
        print(f"no time series for {', '.join(missing)}: their curves are missing from the figures")
    print(f"report: {path}")
    return 0
