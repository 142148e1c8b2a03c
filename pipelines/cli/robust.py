"""``hst robust``: the nearest design whose built units stay inside spec, proven on the
full model.

    hst robust --tolerances pipelines/example_tolerances.toml --set pump_speed_rpm=710 \\
        --model models/ --nearest --target 0.01
    hst robust --tolerances T.toml --model models/ --minimize-share
    hst robust --tolerances T.toml --model models/ --pareto torque_ripple_pct

Searches on the per-CTQ champion over the design parameters a designer chooses (the
space's design choices; --fix holds some, --vary adds operating conditions or oil
properties) for the design nearest the start whose share of built units outside any spec
limit of the tolerance file has an upper end of at most --target (--nearest), for the
design of least share (--minimize-share) or for the front of share against a CTQ
(--pareto). The share is estimated by importance sampling at the most probable failure
points, the model's band in it. Then --verify K full-model labels (default 500, on Dask)
prove the found design's share with a stated interval: confirmed, refuted or undecided.
With --model DIR, a full model that contradicts the surrogate sends the units near the
limit into the data set, the models are refitted and the search runs again (--rounds).
See ``pipelines/design/robust.py``.

The study is ``pipelines.design.robust_study.robust_study``; this module parses its options
(``RobustOptions``) and prints its answer.
"""
from __future__ import annotations

import json
import os

from pipelines.cli.options import call_library

DEFAULT_OUT = os.path.join("data_store", "robust")


def add_robust_commands(sub) -> None:
    from pipelines.cli.options import add_labelling_options, add_tracking_options
    p = sub.add_parser("robust", help="the nearest design whose built units stay inside "
                       "spec (surrogate search, full-model proof)",
                       description=__doc__.split("\n\n")[2].replace("``", ""))
    p.add_argument("--tolerances", required=True, metavar="FILE.toml",
                   help="tolerance file with a [spec] (pipelines/example_tolerances.toml)")
    p.add_argument("--design", metavar="FILE.toml", help="the start design (a design file)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a design parameter of the start (repeat; on top of --design)")
    p.add_argument("--model", default="champion", metavar="REF|DIR",
                   help="champion (default), @ALIAS, VERSION, models:/..., or a models "
                   "directory written by `hst train` (needed for refits)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--nearest", action="store_true",
                   help="the nearest design whose share outside spec is at most --target")
    g.add_argument("--minimize-share", action="store_true",
                   help="the design with the lowest share outside spec")
    g.add_argument("--pareto", metavar="CTQ",
                   help="the front of the share against this CTQ's nominal value "
                   "(starting_torque_nm maximised, the others minimised)")
    p.add_argument("--target", type=float, metavar="P",
                   help="with --nearest: the largest share outside spec, in (0, 1), e.g. "
                   "0.01")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a design parameter at a value (repeat)")
    p.add_argument("--vary", default="", metavar="NAME,...",
                   help="also move these (operating conditions or oil properties, which "
                   "are never moved otherwise)")
    p.add_argument("--verify", type=int, default=500, metavar="K",
                   help="full-model labels of the proof (default 500; with --pareto split "
                   "over the front, at least 100 a design; 0: no proof)")
    p.add_argument("--rounds", type=int, default=3, metavar="R",
                   help="with --nearest and --model DIR: search, prove and refit up to R "
                   "rounds (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the units (default 0)")
    p.add_argument("--design-out", metavar="FILE.toml",
                   help="write the found design as a design file (hst query --design, hst "
                   "tolerance --design, hst explore --design read it)")
    p.add_argument("--force", action="store_true", help="overwrite --design-out")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"report and proof units (default {DEFAULT_OUT})")
    add_labelling_options(p, "the proof")
    add_tracking_options(p)
    p.set_defaults(func=run_robust)


def options_of(args):
    """``hst robust``'s flags as the study's ``RobustOptions``."""
    from pipelines.cli.options import design_params, parse_assignments
    from pipelines.design.robust_study import RobustOptions
    return RobustOptions(
        args.tolerances, args.model, args.tracking_uri,
        design=design_params(args) if args.design else None,
        values=parse_assignments(args.set), nearest=args.nearest,
        minimize_share=args.minimize_share, pareto=args.pareto, target=args.target,
        fixed=parse_assignments(args.fix, "--fix"),
        vary=[v.strip() for v in args.vary.split(",") if v.strip()], verify=args.verify,
        rounds=args.rounds, seed=args.seed, design_out=args.design_out, force=args.force,
        out=args.out, workers=args.workers, scheduler=args.scheduler,
        progress=args.progress, tracking=not args.no_tracking)


def run_robust(args) -> int:
    from pipelines.cli.dataset import check_scheduler
    from pipelines.design.robust_study import robust_study
    check_scheduler(args.scheduler)
    say = (lambda line: None) if args.json else (lambda line: print(line, flush=True))
    result = call_library(robust_study, None, options_of(args), say)
    if args.json:
        d = result.to_dict()
        d["report"] = {k: str(v) for k, v in result.paths.items()}
        print(json.dumps(d, indent=1, default=str))
    else:
        for line in result.lines():
            print(line)
        print(f"report: {result.paths['html']}" + (f"; design file: {args.design_out}"
                                                    if args.design_out else ""))
    return 0 if result.answered else 1
