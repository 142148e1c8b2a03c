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
    import pandas as pd

    from surrogate.metrics import format_table
    from surrogate.registry import SAVED_NAMES

    from pipelines.jobs.config import SplitConfig
    from pipelines.jobs.evaluation import evaluate_models, load_split_data, load_trained, \
        read_split

    data = load_split_data(args.dataset, args.models)   # the split of these models
    trained = load_trained(args.models, SAVED_NAMES if args.model == "all" else [args.model])
    tracker = None
    if not args.no_tracking:   # each model's run in this store: the one `hst train` made,
        from pipelines.tracking import store as tracking   # else a new one
        from pipelines.jobs.mlflow_log import attach_runs
        tracker = tracking.setup(args.tracking_uri)      # unreachable: a usage error
        try:
            attach_runs(tracker, trained, args.models,
                        SplitConfig.from_split_file(read_split(args.models)), data)
        except Exception as exc:  # noqa: BLE001 - the store failed on the way
            return _store_failed(exc, "nothing is scored yet")
    ev = evaluate_models(trained, data, repeat=args.repeat)
    table = _score_table(ev.metrics, ev)
    print(f"interior test designs (held out{', not the calibration half' if data.calib_mask is not None else ''}): {len(data.test.X)}")
    print(format_table(table))
    edge = data.boundary_test
    if edge is not None:
        btable = _score_table(ev.boundary_metrics, ev)
        print(f"\nboundary test designs (faces and corners, never trained on"
              f"{', not the calibration half' if data.boundary_calib_mask is not None else ''}"
              f"): {len(edge.X)}")
        print(format_table(btable))
        table = pd.concat([table.assign(set="interior"), btable.assign(set="boundary")],
                          ignore_index=True)
    else:
        print("\nthis data set has no boundary test set (`hst dataset generate "
              "--boundary-test F` adds one)")
    if args.csv:
        table.to_csv(args.csv, index=False)
    if tracker is not None:     # metrics into each model's run, registry, champion rule
        from pathlib import Path

        from pipelines.jobs.mlflow_log import log_evaluation
        try:
            log_evaluation(tracker, ev, data, register=True,
                           plots_dir=Path(args.models) / "plots")
        except Exception as exc:  # noqa: BLE001 - the store failed on the way
            return _store_failed(exc, "the scores above are computed")
        for name, info in ev.models.items():
            print(f"MLflow: {name}: run {info['run_id']}; {info.get('decision', '')}")
    return 0


def _score_table(metrics, ev):
    """The printed table of one test set: its scores and each model's prediction time."""
    us = ev.timing.set_index("model")["predict_us_per_design"]
    t = metrics.drop(columns="r2_ceiling", errors="ignore")
    t = t.assign(us_per_design=t["model"].map(us))
    return t.assign(r2_ceiling=metrics["r2_ceiling"]) if "r2_ceiling" in metrics else t


def _store_failed(exc, done: str) -> int:
    first = str(exc).splitlines()[0][:200] if str(exc) else ""
    print(f"hst: error: {done}, but logging to MLflow failed ({type(exc).__name__}: "
          f"{first}); each version registered so far is complete and the champion moved only "
          "on whole scores; run `hst evaluate` again once the store answers", file=sys.stderr)
    return 1
