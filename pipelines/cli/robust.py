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
"""
from __future__ import annotations

import json
import os
import sys

DEFAULT_OUT = os.path.join("data_store", "robust")
MAX_VERIFY = 100_000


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


def check_args(args) -> None:
    """The options' values and combinations (exit 2 with the option named)."""
    from pipelines.cli.dataset import check_scheduler
    if args.nearest and args.target is None:
        raise ValueError("--nearest needs --target P, the largest share outside spec "
                         "(e.g. 0.01)")
    if args.target is not None and not args.nearest:
        raise ValueError("--target goes with --nearest")
    if args.target is not None and not 0.0 < args.target < 1.0:
        raise ValueError(f"--target = {args.target!r} is out of range: a share in (0, 1), "
                         "e.g. 0.01 for 1 %")
    if not 0 <= args.verify <= MAX_VERIFY:
        raise ValueError(f"--verify = {args.verify} is out of range: 0 to {MAX_VERIFY}")
    if args.pareto and 0 < args.verify < 100:
        raise ValueError(f"--verify = {args.verify} is out of range with --pareto: 0, or "
                         "at least 100 (split over the front's designs)")
    if not 1 <= args.rounds <= 10:
        raise ValueError(f"--rounds = {args.rounds} is out of range: 1 to 10")
    if args.workers is not None and not 1 <= args.workers <= 4096:
        raise ValueError(f"--workers = {args.workers} is out of range: 1 to 4096")
    check_scheduler(args.scheduler)
    if args.pareto:
        from surrogate.data import CTQS
        if args.pareto not in CTQS:
            raise ValueError(f"--pareto = {args.pareto!r} is not a CTQ; choose from "
                             f"{', '.join(CTQS)}")
    if args.design_out:
        if not args.design_out.endswith(".toml"):
            raise ValueError(f"--design-out = {args.design_out}: give a .toml file")
        if os.path.exists(args.design_out) and not args.force:
            raise ValueError(f"--design-out = {args.design_out} exists; give --force to "
                             "overwrite it")


def run_robust(args) -> int:
    from pipelines.design import robust
    from pipelines.design import tolerance_file
    from pipelines.design.queries import check_design_value, load, parse_assignments
    check_args(args)
    tf = tolerance_file.read(args.tolerances)
    if not tf.specs:
        raise ValueError(f"--tolerances = {tf.path} has no [spec]: a share outside spec "
                         "needs spec limits, e.g. [spec] neutral_pressure_fn_psi = "
                         "{ max = 30.0 }")
    lm = load(args.model, args.tracking_uri)
    space = lm.model.space_
    from pipelines.cli.tolerance import design_center
    start = design_center(lm, args)
    fixed = {}
    for k, v in parse_assignments(args.fix, "--fix").items():
        fixed[k] = check_design_value(space, k, v)
    vary = [v.strip() for v in args.vary.split(",") if v.strip()]
    try:
        names = robust.movable(lm, fixed, vary)
    except ValueError as exc:
        raise ValueError(f"--fix/--vary: {exc}") from None
    from pipelines.design.tolerance import check_against_space
    check_against_space(tf, space, {**start, **fixed})
    if args.verify:
        from pipelines.design.tolerance import check_verifiable
        check_verifiable(lm)
    from pipelines.design.infill import models_dir_of
    mdir = models_dir_of(args.model)
    os.makedirs(args.out, exist_ok=True)
    from pipelines.design.robust_study import RobustStudy
    study = RobustStudy(lm, tf, start, fixed=fixed, vary=vary, seed=args.seed,
                        models_dir=mdir, out_dir=args.out, workers=args.workers,
                        scheduler=args.scheduler, progress=args.progress,
                        reload=(lambda: load(args.model, args.tracking_uri)))
    say = (lambda line: None) if args.json else (lambda line: print(line, flush=True))
    say(f"searching on {lm.label}: moves {', '.join(names)}"
        + (f"; fixed {', '.join(fixed)}" if fixed else ""))
    if args.nearest:
        result = study.nearest(args.target, args.verify, args.rounds, say)
    elif args.minimize_share:
        result = study.minimize(args.verify, say)
    else:
        result = study.pareto(args.pareto, args.verify, say)
    if result.infeasible:
        raise ValueError(f"--target = {args.target:g}: {result.note}")
    paths = study.write_report(result)
    if args.design_out and result.design is not None:
        study.write_design(result.design, args.design_out)
    if not args.no_tracking:
        result.run_id = study.log(result, paths, args.tracking_uri)
    if args.json:
        d = result.to_dict()
        d["report"] = {k: str(v) for k, v in paths.items()}
        print(json.dumps(d, indent=1, default=str))
    else:
        for line in result.lines():
            print(line)
        print(f"report: {paths['html']}" + (f"; design file: {args.design_out}"
                                             if args.design_out else ""))
    return 0 if result.answered else 1
