"""``hst sweep --param NAME``: the four CTQs of the full model over one parameter's range.

The work is ``pipelines.design.sweep.sweep_study``; this module parses its options and
prints."""
from __future__ import annotations

import argparse
import json
import math
import sys

from pipelines.cli.main import UsageError
from pipelines.cli.options import add_design_arguments, call_library, design_params, parse_sets


def add_sweep_commands(sub) -> None:
    p = sub.add_parser(
        "sweep", help="one-at-a-time curves of the four CTQs over a parameter's range",
        description="Run the CTQ scenarios of the full model at evenly spaced values of one "
        "Params field, every other field at the calibrated nominal (with --set changes): "
        "the designer's first look at a parameter, and the check that each CTQ is "
        "continuous in it. The range is --lo/--hi, else the design space's bounds of the "
        "parameter, else its base value +-20 %. Steps larger than three times both "
        "neighbouring steps are listed as jumps.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--param", required=True, metavar="NAME", help="the Params field to sweep")
    p.add_argument("--points", type=int, default=21, help="number of points (3-201)")
    p.add_argument("--lo", type=float, default=None, help="lower end, in the field's unit")
    p.add_argument("--hi", type=float, default=None, help="upper end, in the field's unit")
    p.add_argument("--space", metavar="FILE", default=None,
                   help="design-space TOML whose bounds and derived rules apply (default: "
                   "the shipped dataset/space.toml)")
    add_design_arguments(p, "change the base design, e.g. --set pump_speed_rpm=710; "
                         "repeatable")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: one per core)")
    p.add_argument("--plot", metavar="FILE.png", help="draw the four curves here")
    p.add_argument("--out", metavar="FILE.csv", help="write the table here")
    p.add_argument("--json", action="store_true", help="print the sweep as JSON")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_sweep)


def run_sweep(args) -> int:
    from tqdm import tqdm

    from pipelines.design.sweep import SweepOptions, plot_sweep, sweep_study
    if args.param in {k for k in parse_sets(args.set)}:
        raise UsageError(f"--set {args.param} conflicts with --param {args.param}")
    opts = SweepOptions(args.param, args.points, args.lo, args.hi, args.space,
                        design_params(args), args.workers)
    show = not args.quiet and not args.json and sys.stderr.isatty()
    with tqdm(total=args.points, desc=f"sweep {args.param}", unit="point",
              disable=not show) as bar:
        res = call_library(sweep_study, None, opts, bar.update)
    if args.out:
        res.frame.to_csv(args.out, index=False)
    if args.plot:
        plot_sweep(res.frame, args.param, res.unit, args.plot, res.jumps)
    if args.json:
        json.dump(res.to_dict(), sys.stdout, indent=2)
        print()
        return 0
    print_table(res)
    print_jumps(res.jumps)
    for what, path in (("table", args.out), ("plot", args.plot)):
        if path:
            print(f"{what} written to {path}")
    return 0


def print_table(res) -> None:
    """One line a point: the value and the four CTQs (``*``: not settled), then the
    points that failed."""
    import highfid
    name, frame = res.param, res.frame
    print(f"{name + ' [' + res.unit + ']':>28} "
          + " ".join(f"{c:>24}" for c in highfid.CTQ_NAMES))
    for _, r in frame.iterrows():
        cells = []
        for c in highfid.CTQ_NAMES:
            v = r[c]
            flag = "*" if r.get(f"{c}_settled", True) == False else ""  # noqa: E712
            cells.append(f"{v:>23.4f}{flag or ' '}" if math.isfinite(v) else f"{'failed':>24}")
        print(f"{r[name]:>28.6g} " + " ".join(cells))
    for _, r in frame[frame["error"] != ""].iterrows():
        print(f"  {name} = {r[name]:.6g}: {r['error']}")
    if (frame[[f"{c}_settled" for c in highfid.CTQ_NAMES]] == False).any().any():  # noqa: E712
        print("  * not settled (value of the longest window)")


def print_jumps(found: list) -> None:
    """The jumps of a sweep, or that there are none."""
    if not found:
        print("no jumps: every CTQ is continuous over the sweep")
        return
    print("jumps (a step over 3x both neighbouring steps):")
    for j in found:
        print(f"  {j['ctq']}: {j['step']:.4g} between {j['between'][0]:.6g} and "
              f"{j['between'][1]:.6g} (neighbouring step {j['neighbour_step']:.3g})")
