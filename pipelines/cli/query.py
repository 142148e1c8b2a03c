"""``hst query`` / ``hst optimize`` / ``hst sensitivity``: the design space through a surrogate.

    hst query --set pump_speed_rpm=1500 --set load_pressure_psi=1200 [--model champion] [--json]
    hst query --grid designs.csv --out results.parquet
    hst optimize --minimize torque_ripple_pct --constraint "starting_torque_nm>=150" \\
        --fix pump_speed_rpm=1525
    hst sensitivity --n 512 --plot sobol.png --out sobol.csv

``--model`` is ``champion`` (default), ``@ALIAS``, a registry version, ``models:/...`` or a
directory written by ``hst train``. Bad input (an unknown parameter, a value outside
the trained range) is reported with the parameter, its value and the allowed range,
exit code 2. The work is ``pipelines.design.query_study`` (``query``, ``optimum``,
``sensitivity_study``); this module parses its options and prints.
"""
from __future__ import annotations

import json
import os

from pipelines.cli.options import call_library

FLAGS = {"values": "--set"}
"""The options whose flag is not ``--`` and their name."""


def _common(p) -> None:
    p.add_argument("--model", default="champion", metavar="REF",
                   help="champion (default), @ALIAS, VERSION, models:/..., or a saved model "
                   "directory")
    from pipelines.cli.options import add_tracking_options
    add_tracking_options(p, no_tracking=False)
    p.add_argument("--json", action="store_true", help="print JSON")


def add_query_commands(sub) -> None:
    """``hst query``, ``hst optimize`` and ``hst sensitivity``."""
    _add_query(sub)
    _add_optimize(sub)
    _add_sensitivity(sub)


def _add_query(sub) -> None:
    q = sub.add_parser("query", help="CTQs of designs from a surrogate (point or grid)",
                       description="Predict the four CTQs of one design (--set, with "
                       "uncertainty where the model gives it) or of a grid of designs "
                       "(--grid CSV/Parquet --out FILE). Parameters left out take the "
                       "space's nominal value.")
    q.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a design parameter's value (repeat)")
    q.add_argument("--design", metavar="FILE.toml", help="a design file (its design "
                   "parameters are predicted; every other field must be the model's base "
                   "design); --set changes apply on top")
    q.add_argument("--grid", metavar="FILE", help="designs, one per row (.csv or .parquet)")
    q.add_argument("--out", metavar="FILE", help="with --grid: results (.parquet or .csv)")
    q.add_argument("--extrapolate", action="store_true",
                   help="predict outside the trained space too (rows flagged)")
    _common(q)
    q.set_defaults(func=run_query)


def _add_optimize(sub) -> None:
    o = sub.add_parser("optimize", help="optimise a CTQ on the surrogate, check it with the "
                       "full model",
                       description="Minimise or maximise one CTQ over the design space on "
                       "the surrogate, subject to constraints on CTQs, then run the full "
                       "model at the optimum and report both.")
    g = o.add_mutually_exclusive_group(required=True)
    g.add_argument("--minimize", metavar="CTQ")
    g.add_argument("--maximize", metavar="CTQ")
    o.add_argument("--constraint", action="append", default=[], metavar="CTQ<=VALUE",
                   help="a constraint on a CTQ, e.g. 'starting_torque_nm>=150' (repeat)")
    o.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a design parameter (repeat)")
    o.add_argument("--no-verify", action="store_true",
                   help="skip the full-model check of the optimum")
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--maxiter", type=int, default=150, help="differential-evolution generations")
    o.add_argument("--rounds", type=int, default=None, metavar="R",
                   help="with --model DIR (a models directory of `hst train`): optimise, "
                   "check on the full model, and where it disagrees beyond the interval "
                   "(or 0.5 psi on a neutral pressure) or a constraint fails there, label "
                   "the optimum and 3 designs around it into the data set, refit and "
                   "optimise again, up to R rounds (default 4; 1: check only)")
    _common(o)
    o.set_defaults(func=run_optimize)


def _add_sensitivity(sub) -> None:
    s = sub.add_parser("sensitivity", help="Sobol indices of the design parameters "
                       "(SALib, on the surrogate)",
                       description="First-order and total Sobol indices of every design "
                       "parameter for each CTQ, from n*(d+2) surrogate evaluations over "
                       "the trained space, with a bar chart.")
    s.add_argument("--n", type=int, default=512, help="base sample size (power of two)")
    s.add_argument("--ctq", action="append", default=None, help="only these CTQs (repeat)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--plot", default="sobol.png", metavar="PNG", help="bar chart (default "
                   "sobol.png; '' for none)")
    s.add_argument("--out", metavar="FILE", help="the indices as CSV")
    _common(s)
    s.set_defaults(func=run_sensitivity)


def run_query(args) -> int:
    from pipelines.cli.options import design_params, parse_assignments
    from pipelines.design.query_study import QueryOptions, query
    if args.out and not args.grid:
        raise ValueError("--out needs --grid FILE")
    opts = QueryOptions(args.model, args.tracking_uri, values=parse_assignments(args.set),
                        design=design_params(args) if args.design else None,
                        grid=args.grid, extrapolate=args.extrapolate)
    answer = call_library(query, FLAGS, opts)
    if answer.table is not None:
        return _write_grid(args, answer)
    res = answer.point
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    from highfid.ctq import CTQ_UNITS
    print(f"model: {res['model']}")
    print("design:" + ("" if res["set"] else " (nominal)"))
    for k, v in res["design"].items():
        print(f"  {k:<24} {v:12.6g}{'' if k in res['set'] else '   (nominal)'}")
    print("CTQs:")
    for c, v in res["ctqs"].items():
        unc = f" +- {v['std']:.3g}" if v["std"] is not None else ""
        print(f"  {c:<26} {v['value']:10.4g}{unc} {CTQ_UNITS.get(c, '')}")
    return 0


def _write_grid(args, answer) -> int:
    """A grid's predictions into ``--out`` (default beside the grid), and what was done."""
    res = answer.table
    out = args.out or os.path.splitext(args.grid)[0] + "_results.parquet"
    if out.endswith(".csv"):
        res.to_csv(out, index=False)
    else:
        res.to_parquet(out, index=False)
    if args.json:
        print(json.dumps({"model": answer.model, "rows": len(res), "out": out}))
    else:
        print(f"{len(res)} designs predicted by {answer.model} -> {out}")
    return 0


def run_optimize(args) -> int:
    from pipelines.cli.options import parse_assignments
    from pipelines.design.query_study import OptimumOptions, optimum
    objective = args.minimize or args.maximize
    opts = OptimumOptions(objective, maximize=bool(args.maximize),
                          constraints=list(args.constraint),
                          fixed=parse_assignments(args.fix, "--fix"), model=args.model,
                          tracking_uri=args.tracking_uri, verify=not args.no_verify,
                          seed=args.seed, maxiter=args.maxiter, rounds=args.rounds)
    quiet = args.json
    answer = call_library(optimum, FLAGS, opts,
                          on_round=None if quiet else (lambda rnd: _print_round(args, rnd)),
                          say=None if quiet else (lambda line: print(line, flush=True)))
    if not answer.rounds:
        return _print_optimum(args, answer.result, objective)
    if args.json:
        print(json.dumps({"rounds": [{"round": r.number, "confirmed": r.confirmed,
                                      "reasons": r.reasons, "infill_batch": r.infill_batch,
                                      **r.result} for r in answer.rounds]},
                         indent=1, default=str))
    else:
        print(f"{'confirmed' if answer.confirmed else 'NOT confirmed'} after "
              f"{len(answer.rounds)} round(s); the design above is the full model's answer")
    return 0 if answer.confirmed else 1


def _print_round(args, rnd) -> None:
    """One round of ``hst optimize --model DIR``, as it ends."""
    print(f"== round {rnd.number}")
    _print_optimum(args, rnd.result, args.minimize or args.maximize)
    if rnd.confirmed:
        print(f"round {rnd.number}: CONFIRMED: the full model's CTQs lie inside the "
              "surrogate's intervals (neutral pressures within 0.5 psi) and meet every "
              "constraint")
    else:
        print(f"round {rnd.number}: not confirmed: " + "; ".join(rnd.reasons))
        if rnd.infill_batch is not None:
            print(f"round {rnd.number}: infill batch {rnd.infill_batch:05d} labelled into "
                  "the data set; refitting every model of the directory")


def _print_optimum(args, res, objective) -> int:
    if args.json:
        print(json.dumps(res, indent=1, default=str))
        return 0
    from highfid.ctq import CTQ_UNITS
    print(f"{res['sense']}imise {objective} on {res['model']} ({res['evaluations']} surrogate "
          "evaluations)")
    for c in res["constraints"]:
        edge = (f" (met by the 95 % interval's edge, {c['interval_edge']:.4g})"
                if "interval_edge" in c else "")
        print(f"  subject to {c['ctq']} {c['op']} {c['value']:g}{edge}")
    print("optimum design:")
    for k, v in res["design"].items():
        print(f"  {k:<24} {v:12.6g}{'   (fixed)' if k in res['fixed'] else ''}")
    full = res.get("full_model")
    print(f"  {'CTQ':<26} {'surrogate':>12} {'full model':>12} {'difference':>11}")
    for c, v in res["surrogate"].items():
        fv = full.get(c) if full and full.get("status") == "ok" else None
        std = res["surrogate_std"][c] if res["surrogate_std"] else None
        sv = f"{v:.4g}" + (f"+-{std:.2g}" if std is not None else "")
        print(f"  {c:<26} {sv:>12} {('n/a' if fv is None else f'{fv:.4g}'):>12} "
              f"{('' if fv is None else f'{fv - v:+.3g}'):>11} {CTQ_UNITS.get(c, '')}")
    if full is None:
        print("full model: not run (--no-verify)")
    elif full.get("status") != "ok":
        print(f"full model: failed at the optimum: {full.get('error')}")
    else:
        feas = res.get("feasible_full_model")
        if res["constraints"]:
            print(f"constraints hold on the surrogate: {res['feasible_surrogate']}, on the "
                  f"full model: {feas}")
    return 0


def run_sensitivity(args) -> int:
    from pipelines.design.query_study import SensitivityOptions, sensitivity_study
    from surrogate.jsonable import frame_records as records
    label, t = call_library(sensitivity_study, FLAGS, SensitivityOptions(
        args.model, args.tracking_uri, n=args.n, seed=args.seed, ctqs=args.ctq,
        plot=args.plot or None))
    if args.out:
        t.to_csv(args.out, index=False)
    if args.json:
        print(json.dumps({"model": label, "n_designs": t.attrs.get("n_designs"),
                          "indices": records(t)}, indent=1))
        return 0
    print(f"Sobol indices on {label} ({t.attrs.get('n_designs')} surrogate evaluations)")
    for c in dict.fromkeys(t.ctq):
        print(f"{c}:")
        for r in t[t.ctq == c].head(6).itertuples():
            print(f"  {r.parameter:<24} ST {r.ST:6.3f} +- {r.ST_conf:5.3f}   "
                  f"S1 {r.S1:6.3f} +- {r.S1_conf:5.3f}")
    if args.plot:
        print(f"bar chart: {args.plot}")
    if args.out:
        print(f"indices: {args.out}")
    return 0
