"""``hst evaluate``: the comparison table of every trained model on the held-out designs.

Model x CTQ with R^2, RMSE, max |error| (CTQ units) and prediction time per design, on
the designs ``hst train`` held out (``MODELDIR/split.json``). With ``--repeat PAIRS``
(the CSV of ``hst dataset repeat --out``) a last column gives each CTQ's R^2 ceiling on
these held-out designs: 1 - label noise^2 / their variance, the R^2 no model can beat.
"""
from __future__ import annotations

import os
import sys


def register(subparsers) -> None:
    from surrogate.registry import SAVED_NAMES
    p = subparsers.add_parser("evaluate", help="score trained models on the held-out designs",
                              description=__doc__.split("\n\n")[0])
    add_scoring_options(p)
    p.add_argument("--model", default="all", choices=[*SAVED_NAMES, "all"],
                   help="which model to score (default: every one in MODELDIR)")
    p.add_argument("--csv", metavar="FILE", help="also write the table as CSV")
    from pipelines.tracking.store import add_cli_options
    add_cli_options(p)            # --tracking-uri / --no-tracking
    p.set_defaults(func=run)


def add_scoring_options(p) -> None:
    """--dataset, --models and --repeat of the commands that score trained models."""
    p.add_argument("--dataset", required=True, metavar="DIR", help="the data-set directory")
    p.add_argument("--models", default="models", metavar="MODELDIR",
                   help="directory written by `hst train` (default: models)")
    p.add_argument("--repeat", metavar="PAIRS",
                   help="CSV written by `hst dataset repeat --out`: add each CTQ's R^2 "
                   "ceiling from its label noise")


def run(args) -> int:
    import json

    import pandas as pd

    from surrogate.metrics import comparison_table, format_table
    from surrogate.registry import SAVED_NAMES, load_model

    from pipelines.jobs.evaluation import held_out, load_data, r2_ceilings
    from pipelines.jobs.model_dir import SPLIT_FILE

    held_out(args.dataset, args.models)       # the split belongs to this data set
    split = json.loads(open(os.path.join(args.models, SPLIT_FILE)).read())
    data = load_data(args.dataset, split["test_fraction"], split["split_seed"],
                     split.get("require_settled", False))
    test, edge = data.test, data.boundary_test
    names = list(SAVED_NAMES) if args.model == "all" else [args.model]
    present = [n for n in names if os.path.isfile(os.path.join(args.models, n, "model.json"))]
    if not present:
        raise ValueError(f"no trained model {'/'.join(names)} in {args.models!r}")
    models = [load_model(os.path.join(args.models, n)) for n in present]
    table = comparison_table(models, test.X, test.Y)
    if args.repeat:
        table["r2_ceiling"] = table["ctq"].map(r2_ceilings(args.repeat, test.Y))
    print(f"interior test designs (held out{', not the calibration half' if data.calib_mask is not None else ''}): {len(test.X)}")
    print(format_table(table))
    if edge is not None:
        btable = comparison_table(models, edge.X, edge.Y)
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
    if not args.no_tracking:   # metrics into each model's run, registry (pipelines.tracking.log)
        from pipelines.tracking.log import track_evaluation
        try:
            track_evaluation(args, present)
        except ValueError:
            raise                           # the store cannot be reached: a usage error
        except Exception as exc:  # noqa: BLE001 - the store failed on the way
            print(f"hst: error: the scores above are computed, but logging them to MLflow "
                  f"failed ({type(exc).__name__}: {str(exc).splitlines()[0][:200] if str(exc) else ''}); "
                  "each version registered so far is complete and the champion moved only "
                  "on whole scores; run `hst evaluate` again once the store answers",
                  file=sys.stderr)
            return 1
    return 0
