"""``hst tolerance``: the share of built units outside spec, from a tolerance file.

    hst tolerance --tolerances pipelines/example_tolerances.toml --set pump_speed_rpm=710
    hst tolerance --tolerances T.toml --model models/ --verify 500 --out tol/
    hst tolerance --tolerances T.toml --model models/ --allocate servo_null_offset \\
        --target 0.01 --verify 500

Samples ``--n`` units (scrambled Sobol', default 10^5) around the design (``--design``
file, ``--set`` on top, else the model's nominal) on the per-CTQ champion with its
calibrated uncertainty; prints and reports per CTQ the share outside spec with an interval
that includes the model's error, Cpk, and the tolerance to tighten first (Sobol indices on
the tolerance distribution). ``--verify K`` labels K of the units with the full model (a
data set of their own under ``--out``, on Dask; a rerun resumes) and ranks the tolerances
on the full model one at a time. ``--allocate FIELD --target P`` finds the widest
tolerance of FIELD that keeps the share at or below P. See ``pipelines/design/tolerance.py``.
"""
from __future__ import annotations

import json
import os
import sys

DEFAULT_OUT = os.path.join("data_store", "tolerance")


def add_tolerance_commands(sub) -> None:
    p = sub.add_parser("tolerance", help="share of built units outside spec from a tolerance "
                       "file (surrogate, checked on the full model)",
                       description=__doc__.split("\n\n")[2].replace("``", ""))
    p.add_argument("--tolerances", required=True, metavar="FILE.toml",
                   help="tolerance file (pipelines/example_tolerances.toml is an example)")
    p.add_argument("--design", metavar="FILE.toml", help="design file of the unit's design "
                   "(its design parameters; every other field must be the model's base)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a design parameter's value (repeat; on top of --design)")
    p.add_argument("--model", default="champion", metavar="REF|DIR",
                   help="champion (default), @ALIAS, VERSION, models:/..., or a models "
                   "directory written by `hst train`")
    p.add_argument("--n", type=int, default=None, metavar="N",
                   help="units sampled on the surrogate (default 100000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the units (default 0)")
    p.add_argument("--sobol-n", type=int, default=None, metavar="N",
                   help="base samples of the tolerance Sobol indices (power of two, "
                   "default 2048)")
    p.add_argument("--verify", type=int, default=0, metavar="K",
                   help="label K of the units with the full model and compare (default 0)")
    p.add_argument("--infill", action="store_true",
                   help="with --verify and --model DIR: where the full model contradicts the "
                   "surrogate, add the verified units (their full-model labels) to the "
                   "model's data set as an infill batch, to retrain on")
    p.add_argument("--local-correction", metavar="DIR",
                   help="correct the model inside this tolerance cloud with a GP of its "
                   "residual on full-model units labelled there (DIR: the verify_units of "
                   "an earlier --verify with another --seed; pipelines/design/tolerance_local.py)")
    p.add_argument("--no-ranking-check", action="store_true",
                   help="with --verify: skip the full model's one-at-a-time ranking")
    p.add_argument("--allocate", metavar="FIELD",
                   help="find the widest tolerance of FIELD that meets --target")
    p.add_argument("--target", type=float, metavar="P",
                   help="with --allocate: the largest share outside spec (e.g. 0.01)")
    p.add_argument("--ctq", action="append", default=None, metavar="CTQ",
                   help="with --allocate: the CTQ(s) whose share --target limits (default: "
                   "every CTQ with a spec)")
    p.add_argument("--samples-out", metavar="FILE.parquet",
                   help="write every sampled unit: its design parameters, the CTQs and "
                   "<ctq>_std")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"report directory (default {DEFAULT_OUT})")
    from pipelines.cli.options import add_labelling_options, add_tracking_options
    add_labelling_options(p, "--verify")
    add_tracking_options(p)
    p.set_defaults(func=run_tolerance)


def _check_args(args) -> None:
    from pipelines.design.tolerance import N_DEFAULT, SOBOL_N
    args.n = N_DEFAULT if args.n is None else args.n
    args.sobol_n = SOBOL_N if args.sobol_n is None else args.sobol_n
    if not 100 <= args.n <= 10_000_000:
        raise ValueError(f"--n = {args.n} is out of range: 100 to 10000000 units")
    if args.sobol_n < 64 or args.sobol_n & (args.sobol_n - 1):
        raise ValueError(f"--sobol-n = {args.sobol_n} must be a power of two >= 64")
    if not 0 <= args.verify <= args.n:
        raise ValueError(f"--verify = {args.verify} is out of range: 0 to --n ({args.n})")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers = {args.workers} is out of range: at least 1")
    if (args.allocate is None) != (args.target is None):
        raise ValueError("--allocate FIELD and --target P go together")
    if args.target is not None and not 0.0 < args.target < 1.0:
        raise ValueError(f"--target = {args.target!r} is out of range: a share in (0, 1), "
                         "e.g. 0.01 for 1 %")
    if args.ctq and args.allocate is None:
        raise ValueError("--ctq goes with --allocate")
    if args.samples_out and not args.samples_out.endswith(".parquet"):
        raise ValueError(f"--samples-out = {args.samples_out}: give a .parquet file")


def design_center(lm, args) -> dict:
    """The design the units vary around: the model's nominal, the ``--design`` file's
    design parameters, then ``--set``."""
    from pipelines.design.queries import check_design_value, nominal_design, parse_assignments, values_of_design
    space = lm.model.space_
    center = nominal_design(space)
    if args.design:
        from pipelines.cli.options import design_params
        center.update(values_of_design(lm, design_params(args)))
    for k, v in parse_assignments(args.set).items():
        center[k] = check_design_value(space, k, v)
    return center


def run_tolerance(args) -> int:
    from pipelines.design import tolerance as T
    from pipelines.design import tolerance_file
    from pipelines.reports import tolerance as tolerance_report
    from pipelines.design.queries import load
    _check_args(args)
    tf = tolerance_file.read(args.tolerances)
    if args.ctq:
        bad = [c for c in args.ctq if c not in tf.specs]
        if bad:
            raise ValueError(f"--ctq {', '.join(bad)}: no spec in {tf.path} (its [spec] has "
                             f"{', '.join(tf.specs) or 'none'})")
    if args.allocate is not None:
        tf.tolerance(args.allocate)             # a field the file tolerances
        if not tf.specs:
            raise ValueError(f"--allocate needs spec limits: {tf.path} has no [spec]")
    lm = load(args.model, args.tracking_uri)
    center = design_center(lm, args)
    if args.verify:
        T.check_verifiable(lm)
    if args.infill:
        from pipelines.design.infill import models_dir_of
        mdir = models_dir_of(args.model)
        if not args.verify or mdir is None:
            raise ValueError("--infill needs --verify K and --model DIR, a models directory "
                             f"written by `hst train` (its data set takes the units); --model "
                             f"is {args.model!r}")
    if args.local_correction:
        from pipelines.design.queries import Loaded
        from pipelines.design.tolerance_local import LocalCorrection, load_units
        lc = LocalCorrection(lm.model, tf, center, load_units(args.local_correction),
                             seed=args.seed)
        print(lc.describe(), file=sys.stderr)
        lm = Loaded(lc, {**lm.info, "ref": f"{lm.label} + local correction"})
    a = T.analyse(lm, tf, center, n=args.n, seed=args.seed, sobol_n=args.sobol_n)
    os.makedirs(args.out, exist_ok=True)
    if args.samples_out:
        T.samples_frame(a).to_parquet(args.samples_out, index=False)
    if args.allocate is not None:
        ctqs = args.ctq or list(tf.specs)
        a.allocation = T.allocate(lm, tf, center, args.allocate, ctqs, args.target,
                                  n=args.n, seed=args.seed)
        a.allocation.update(field=args.allocate, ctqs=ctqs, target=args.target)
    if args.verify:
        k = args.verify
        F = T.full_model_units(lm, a.X.iloc[:k], os.path.join(args.out, "verify_units"),
                               workers=args.workers, scheduler=args.scheduler,
                               progress=args.progress)
        Pk, _ = T.predict(lm.model, a.X.iloc[:k])     # the model itself, not its surface
        a.verify = T.compare_full(Pk, F, tf.specs)
        a.verify["off"] = T.surrogate_is_off(a.verify)
        a.verify["frame"], a.verify["pred"] = F, Pk
        if args.infill and a.verify["off"]:
            from pipelines.design.infill import add_labelled
            split = json.loads(open(os.path.join(mdir, "split.json")).read())
            a.verify["infill_batch"] = add_labelled(
                split["dataset"], os.path.join(args.out, "verify_units"),
                {"purpose": "tolerance verify", "tolerance_file": os.path.abspath(tf.path),
                 "design": center, "seed": args.seed, "why": a.verify["off"]})
        if a.small:
            from pipelines.design.infill import models_dir_of
            a.near_limit = T.check_near_limit(
                lm, a, os.path.join(args.out, "near_limit_units"), workers=args.workers,
                scheduler=args.scheduler, progress=args.progress,
                models_dir=models_dir_of(args.model))
        if not args.no_ranking_check:
            a.oat = T.one_at_a_time(lm, tf, center, workers=args.workers,
                                    directory=os.path.join(args.out, "ranking_units"))
        if a.allocation and a.allocation.get("feasible"):
            t2 = a.allocation["tf"]
            X2 = T.units(t2, lm.model.space_, center, k, args.seed + 1)
            P2, _ = T.predict(lm.model, X2)
            F2 = T.full_model_units(lm, X2, os.path.join(args.out, "allocation_units"),
                                    workers=args.workers, scheduler=args.scheduler,
                                    progress=args.progress)
            a.allocation["check"] = T.compare_full(P2, F2, tf.specs)
    paths = tolerance_report.write(a, args.out)
    run_id = None
    if not args.no_tracking:
        run_id = T.log_to_mlflow(a, paths, args.tracking_uri)
    if args.json:
        d = tolerance_report.as_json(a)
        d["report"] = {k: str(v) for k, v in paths.items() if k != "plots"}
        d["mlflow_run_id"] = run_id
        print(json.dumps(d, indent=1, default=tolerance_report._json))
        return 0
    print("\n".join(a.headline()))
    for line in tolerance_report._allocation_lines(a):
        print(line)
    if a.verify:
        for c, r in a.verify["ctqs"].items():
            fs = "" if "full_share" not in r else (
                f"; full model outside spec on {tolerance_report.full_share(r).text} units")
            print(f"full model, {a.verify['n_ok']} units: {c} KS {r['ks']:.3f}, RMSE "
                  f"{r['rmse']:.3g}{fs}")
        if a.verify["off"]:
            print("the full model contradicts the surrogate here: " + "; ".join(a.verify["off"]))
            if a.verify.get("infill_batch") is not None:
                print(f"infill batch {a.verify['infill_batch']:05d}: the verified units joined "
                      "the model's data set; retrain (`hst train`) and verify on new units "
                      "(--seed)")
            elif not args.infill:
                print("add --infill to give the verified units to the model's data set")
    for c, r in (a.near_limit or {}).items():
        print(f"full model at the most probable failure point of {c} and {r['n'] - 1} "
              f"neighbours: {r['n_outside_interval']} of {r['n_ok']} outside the surrogate's "
              f"95 % interval, {r['full_outside_spec']} outside spec"
              + (f"; infill batch {r['infill_batch']:05d} added to the model's data set "
                 "(retrain with `hst train`)" if r.get("infill_batch") is not None else ""))
    if a.n_extrapolated:
        print(f"{a.n_extrapolated} of {len(a.X)} units lie outside the trained space "
              "(extrapolated)")
    print(f"report: {paths['html']} (and {paths['md'].name}, {paths['json'].name})"
          + (f"; MLflow run {run_id}" if run_id else ""))
    return 0
