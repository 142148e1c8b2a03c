"""``hst sim SCENARIO``: run one scenario of the high-fidelity model, save and plot it."""
from __future__ import annotations

import argparse
import json
import sys

from pipelines.cli.main import UsageError
from pipelines.cli.options import add_design_arguments, design_params


def add_sim_commands(sub) -> None:
    from highfid.scenarios import SCENARIOS
    p = sub.add_parser(
        "sim", help="run one scenario of the high-fidelity model",
        description="Run a scenario of the piston-resolved high-fidelity model and print a "
        "summary; optionally write its time series (Parquet) and its figure (PNG).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("scenario", choices=sorted(SCENARIOS),
                   help="scenario: validation (paper sec 3, figs 13-14), forward_to_neutral "
                   "and reverse_to_neutral (figs 18-19), start (fig 16), ripple (fig 17), "
                   "reversal (loaded reversing run)")
    add_design_arguments(p, "override a parameter of Params (SI unless the name says), "
                         "e.g. --set pump_speed_rpm=710; repeatable")
    p.add_argument("--out", metavar="FILE.parquet", help="write the signals to this file")
    p.add_argument("--plot", metavar="FILE.png", help="draw the scenario's figure here")
    p.add_argument("--per-piston", action="store_true",
                   help="also record every piston chamber pressure")
    p.add_argument("--dt", type=float, default=None,
                   help="largest integration step [s] (default: the solver's, 5e-5)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run_sim)


def run_sim(args) -> int:
    prm = design_params(args)
    if args.dt is not None and not (1e-7 <= args.dt <= 2e-4):
        raise UsageError(f"--dt = {args.dt:g} s is out of range [1e-07, 0.0002] s")
    summary = simulate_scenario(prm, args.scenario, args.dt, args.per_piston, args.out,
                                args.plot)
    print_summary(summary, args.json)
    return 0


def simulate_scenario(prm, scenario: str, dt: float | None = None, per_piston: bool = False,
                      out: str | None = None, plot: str | None = None) -> dict:
    """Run ``scenario`` (a name of ``highfid.scenarios.SCENARIOS``) on design ``prm``
    (``highfid.ctq.scenario_run``): the run's summary, with the CTQ its windows give; the
    signals saved to ``out`` (Parquet) and plotted to ``plot`` when given."""
    from highfid import ctq, plots

    run = ctq.scenario_run(prm, scenario, dt, per_piston)
    summary = dict(run.summary)
    if out:
        run.result.signals.to_parquet(out)
        summary["out"] = out
    if plot:
        plots.plot_scenario(run.result.signals, plot, run.scenario, summary)
        summary["plot"] = plot
    return summary


def print_summary(summary: dict, as_json: bool = False) -> None:
    """A run's summary as aligned lines, or as JSON."""
    if as_json:
        json.dump(summary, sys.stdout, indent=2)
        print()
    else:
        w = max(len(k) for k in summary)
        for k, v in summary.items():
            print(f"{k:<{w}}  {v:.4g}" if isinstance(v, float) else f"{k:<{w}}  {v}")
