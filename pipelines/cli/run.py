"""``hst run``: the main job on embedded defaults (what ``make run`` does).

A small end-to-end pipeline: generate a data set (``runs/default/dataset``, 48 designs,
seed 0, a local Dask cluster of 2 workers), train every model, evaluate them on the
held-out designs and the paper's test data, log everything to MLflow (the embedded
SQLite store ``sqlite:///<cwd>/mlruns.db`` unless ``--tracking-uri`` or
``$MLFLOW_TRACKING_URI`` say otherwise), register the models and move the ``champion``
alias by the held-out rule, and write the accuracy report
(``runs/default/report/report.html`` and ``.md``). Idempotent: an existing complete data
set is reused, and when neither the data set nor the settings changed since the last
completed run, nothing is retrained (``--force`` does it anyway).
"""
from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from pathlib import Path


def add_run_commands(sub) -> None:
    p = sub.add_parser("run", help="the main job on embedded defaults (make run)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--root", default="runs/default", metavar="DIR",
                   help="folder of the data set, models and report (default runs/default)")
    p.add_argument("--n", type=int, default=60,
                   help="designs of the data set in all, the boundary test set's share "
                   "(dataset.generate.BOUNDARY_TEST_SHARE, 20 %%) among them (default 60)")
    p.add_argument("--seed", type=int, default=0, help="seed of a new data set (default 0)")
    p.add_argument("--workers", type=int, default=2,
                   help="local Dask workers for the full model (default 2)")
    p.add_argument("--spot-check", type=int, default=4, metavar="K",
                   help="new designs of the report's spot check (default 4)")
    from surrogate.registry import DEFAULT_MODELS
    p.add_argument("--models", default="default",
                   help=f"comma-separated models, all, or default ({','.join(DEFAULT_MODELS)}; "
                   "the default)")
    from pipelines.cli.options import add_tracking_options
    add_tracking_options(p, no_tracking=False)
    p.add_argument("--hyper", metavar="JSON", default=None,
                   help="hyper-parameters per model over the main job's, e.g. "
                   "'{\"mlp\": {\"n_members\": 2}}'")
    p.add_argument("--force", action="store_true",
                   help="retrain and report even when nothing changed")
    p.add_argument("--validation-plot", action="store_true",
                   help="also run the paper's validation scenario into ROOT/validation.png")
    p.set_defaults(func=run_run)


@contextlib.contextmanager
def _log_to_stderr():
    """Progress of the stages on stderr while the job runs."""
    h = logging.StreamHandler(sys.stderr)
    h.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s", "%H:%M:%S"))
    loggers = [logging.getLogger(n) for n in ("pipelines", "dataset")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.INFO)
        lg.addHandler(h)
    try:
        yield
    finally:
        for lg, lv in zip(loggers, levels):
            lg.removeHandler(h)
            lg.setLevel(lv)


def run_run(args) -> int:
    from pipelines.cli.options import call_library
    from pipelines.jobs import stages
    from pipelines.jobs.config import STATE_FILE, main_job_config
    from pipelines.tracking import store as tracking

    t0 = time.perf_counter()
    root = Path(args.root)
    cfg = call_library(main_job_config, {"n_designs": "--n"}, root, n_designs=args.n,
                       seed=args.seed, workers=args.workers, models=args.models,
                       hyper=args.hyper, spot_check=args.spot_check,
                       tracking_uri=args.tracking_uri)
    tracking.resolve_uri(args.tracking_uri)           # a bad URI fails before any work
    with _log_to_stderr():
        did = stages.run_job(cfg, root / STATE_FILE, force=args.force)
        if args.validation_plot:
            _validation(root)
    print()
    if did["skipped"]:
        print(f"nothing changed since the run of {did.get('finished')} (data set digest "
              f"{did['dataset_digest']}); pass --force to retrain")
    else:
        _print_accuracy(did)
    _print_where(did, root, t0)
    return 0


def _print_accuracy(did: dict) -> None:
    """The report's main table (its numbers as data: ``main_table``) and the champion."""
    from pipelines.reports.accuracy import main_table, metric_rows
    headers, rows = metric_rows(main_table(did["evaluation"]))
    print("held-out accuracy (the report's main table):")
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    for r in [headers, *rows]:
        print("  " + "  ".join(c.rjust(w) if i > 2 else c.ljust(w)
                               for i, (c, w) in enumerate(zip(r, widths))))
    champ = did.get("champion") or []
    print(f"champion: {', '.join(champ) if champ else 'unchanged (an earlier version)'}")


def _print_where(did: dict, root: Path, t0: float) -> None:
    """Where the report, the MLflow UI and the explorer are, and the job's time."""
    from pipelines.tracking import store as tracking
    tracker, md = did["tracker"], Path(did["report"]["md"])
    print(f"report:    {os.path.abspath(did['report']['html'])}")
    print(f"           {os.path.abspath(md)}")
    print(f"MLflow UI: {tracking.ui_command(tracker.uri, tracker.experiment_id)}")
    hst = sys.argv[0] if os.path.basename(sys.argv[0]) == "hst" else "hst"
    print(f"explorer:  {hst} explore --model {os.path.abspath(root / 'models' / 'champion')} "
          "(then open http://127.0.0.1:8050/)")
    print(f"done in {time.perf_counter() - t0:.0f} s")


def _validation(root: Path) -> None:
    """The paper's validation scenario on the calibrated nominal, as ``hst sim validation``."""
    import highfid
    from pipelines.cli.sim import print_summary, simulate_scenario
    print_summary(simulate_scenario(highfid.Params.nominal(), "validation",
                                    out=str(root / "validation.parquet"),
                                    plot=str(root / "validation.png")))
