"""``hst evaluate``: the comparison table of every trained model on the held-out designs.

Model x CTQ with R^2, RMSE, max |error| (CTQ units) and prediction time per design, on
the designs ``hst train`` held out (``MODELDIR/split.json``). With ``--repeat PAIRS``
(the CSV of ``hst dataset repeat --out``) a last column gives each CTQ's R^2 ceiling on
these held-out designs: 1 - label noise^2 / their variance, the R^2 no model can beat.
"""
from __future__ import annotations

import sys


def add_evaluate_commands(subparsers) -> None:
    from surrogate.registry import SAVED_NAMES
    p = subparsers.add_parser("evaluate", help="score trained models on the held-out designs",
                              description=__doc__.split("\n\n")[0])
    add_scoring_options(p)
    p.add_argument("--model", default="all", choices=[*SAVED_NAMES, "all"],
                   help="which model to score (default: every one in MODELDIR)")
    p.add_argument("--csv", metavar="FILE", help="also write the table as CSV")
    from pipelines.cli.options import add_tracking_options
    add_tracking_options(p)            # --tracking-uri / --no-tracking
    p.set_defaults(func=run_evaluate)


def add_scoring_options(p) -> None:
    """--dataset, --models and --repeat of the commands that score trained models."""
    p.add_argument("--dataset", required=True, metavar="DIR", help="the data-set directory")
    p.add_argument("--models", default="models", metavar="MODELDIR",
                   help="directory written by `hst train` (default: models)")
    p.add_argument("--repeat", metavar="PAIRS",
                   help="CSV written by `hst dataset repeat --out`: add each CTQ's R^2 "
                   "ceiling from its label noise")


def run_evaluate(args) -> int:
    from surrogate.metrics import format_table

    from pipelines.jobs.scoring import ScoreOptions, score_directory

    res = score_directory(ScoreOptions(
        args.dataset, args.models, None if args.model == "all" else [args.model],
        repeat=args.repeat, tracking_uri=args.tracking_uri, tracking=not args.no_tracking))
    if res.evaluation is None:
        return _store_failed(*res.store_failed)
    data, tables = res.data, res.tables()
    print(f"interior test designs (held out{', not the calibration half' if data.calib_mask is not None else ''}): {len(data.test.X)}")
    print(format_table(tables["interior"]))
    if "boundary" in tables:
        print(f"\nboundary test designs (faces and corners, never trained on"
              f"{', not the calibration half' if data.boundary_calib_mask is not None else ''}"
              f"): {len(data.boundary_test.X)}")
        print(format_table(tables["boundary"]))
    else:
        print("\nthis data set has no boundary test set (`hst dataset generate "
              "--boundary-test F` adds one)")
    if args.csv:
        _write_csv(tables, args.csv)
    if res.store_failed is not None:
        return _store_failed(*res.store_failed)
    for name, info in res.logged.items():
        print(f"MLflow: {name}: run {info['run_id']}; {info.get('decision', '')}")
    return 0


def _write_csv(tables: dict, path: str) -> None:
    """The score tables as one CSV (a ``set`` column when there are two test sets)."""
    import pandas as pd
    t = (tables["interior"] if len(tables) == 1 else
         pd.concat([t.assign(set=k) for k, t in tables.items()], ignore_index=True))
    t.to_csv(path, index=False)


def _store_failed(exc, done: str) -> int:
    first = str(exc).splitlines()[0][:200] if str(exc) else ""
    print(f"hst: error: {done}, but logging to MLflow failed ({type(exc).__name__}: "
          f"{first}); each version registered so far is complete and the champion moved only "
          "on whole scores; run `hst evaluate` again once the store answers", file=sys.stderr)
    return 1
