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
tolerance of FIELD that keeps the share at or below P. See ``pipelines/design/tolerance/``.

The study is ``pipelines.design.tolerance.study.tolerance_study``; this module parses its
options (``ToleranceOptions``) and prints its answer.
"""
from __future__ import annotations

import json
import os
import sys

from pipelines.cli.options import call_library

DEFAULT_OUT = os.path.join("data_store", "tolerance")
FLAGS = {"ctqs": "--ctq"}
"""The options of ``ToleranceOptions`` whose flag is not ``--`` and their name."""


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


def options_of(args):
    """``hst tolerance``'s flags as the study's ``ToleranceOptions``."""
    from pipelines.cli.options import design_params, parse_assignments
    from pipelines.design.tolerance.study import ToleranceOptions
    return ToleranceOptions(
        args.tolerances, args.model, args.tracking_uri,
        design=design_params(args) if args.design else None,
        values=parse_assignments(args.set), n=args.n, seed=args.seed,
        sobol_n=args.sobol_n, verify=args.verify, infill=args.infill,
        local_correction=args.local_correction, ranking_check=not args.no_ranking_check,
        allocate=args.allocate, target=args.target, ctqs=args.ctq,
        samples_out=args.samples_out, out=args.out, workers=args.workers,
        scheduler=args.scheduler, progress=args.progress, tracking=not args.no_tracking)


def run_tolerance(args) -> int:
    from pipelines.design.tolerance.study import tolerance_study
    from surrogate.jsonable import to_jsonable

    from pipelines.reports import tolerance as tolerance_report
    study = call_library(tolerance_study, FLAGS, options_of(args),
                         say=lambda line: print(line, file=sys.stderr))
    if args.json:
        print(json.dumps(study.to_dict(), indent=1, default=to_jsonable))
        return 0
    a = study.analysis
    for line in (a.headline() + tolerance_report._allocation_lines(a) + verify_lines(a, args)
                 + near_limit_lines(a)):
        print(line)
    if a.n_extrapolated:
        print(f"{a.n_extrapolated} of {len(a.X)} units lie outside the trained space "
              "(extrapolated)")
    paths = study.paths
    print(f"report: {paths['html']} (and {paths['md'].name}, {paths['json'].name})"
          + (f"; MLflow run {study.run_id}" if study.run_id else ""))
    return 0


def verify_lines(a, args) -> list[str]:
    """The full model's check of the units, as printed."""
    from pipelines.reports.tolerance import full_share
    if not a.verify:
        return []
    out = []
    for c, r in a.verify["ctqs"].items():
        fs = "" if "full_share" not in r else (
            f"; full model outside spec on {full_share(r).text} units")
        out.append(f"full model, {a.verify['n_ok']} units: {c} KS {r['ks']:.3f}, RMSE "
                   f"{r['rmse']:.3g}{fs}")
    if a.verify["off"]:
        out.append("the full model contradicts the surrogate here: "
                   + "; ".join(a.verify["off"]))
        if a.verify.get("infill_batch") is not None:
            out.append(f"infill batch {a.verify['infill_batch']:05d}: the verified units "
                       "joined the model's data set; retrain (`hst train`) and verify on new "
                       "units (--seed)")
        elif not args.infill:
            out.append("add --infill to give the verified units to the model's data set")
    return out


def near_limit_lines(a) -> list[str]:
    """The full model at the most probable failure points, as printed."""
    return [f"full model at the most probable failure point of {c} and {r['n'] - 1} "
            f"neighbours: {r['n_outside_interval']} of {r['n_ok']} outside the surrogate's "
            f"95 % interval, {r['full_outside_spec']} outside spec"
            + (f"; infill batch {r['infill_batch']:05d} added to the model's data set "
               "(retrain with `hst train`)" if r.get("infill_batch") is not None else "")
            for c, r in (a.near_limit or {}).items()]
