"""``hst report``: the HTML (and Markdown) accuracy report of trained models.

Scores every model of MODELDIR (written by ``hst train`` or ``hst run``) on the held-out
designs of its split, runs the full model at K new designs inside the space and absent
from the data set (the spot check) and at the paper's test points, and writes
``OUT/report.html``, ``OUT/report.md``, ``OUT/report.json`` and ``OUT/plots/``. With
tracking on, the report is attached to every model's MLflow run (``MODELDIR/tracking.json``)
and to a run of its own.
"""
from __future__ import annotations


def add_report_commands(sub) -> None:
    p = sub.add_parser("report", help="HTML + Markdown accuracy report of trained models",
                       description=__doc__.split("\n\n")[1])
    from pipelines.cli.evaluate import add_scoring_options
    add_scoring_options(p)
    p.add_argument("--out", default="report", metavar="DIR",
                   help="report directory (default: report)")
    p.add_argument("--spot-check", type=int, default=4, metavar="K",
                   help="new designs the full model runs at (default 4; 0: none)")
    p.add_argument("--spot-seed", type=int, default=None, help="seed of the spot-check designs")
    p.add_argument("--workers", type=int, default=2, help="local Dask workers (default 2)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask cluster")
    from pipelines.cli.options import add_tracking_options
    add_tracking_options(p)
    p.set_defaults(func=run_report)


def run_report(args) -> int:
    from pipelines.jobs import stages
    from pipelines.tracking import store as tracking

    if args.spot_check < 0 or args.spot_check > 1000:
        raise ValueError(f"--spot-check = {args.spot_check} is out of range: [0, 1000]")
    from pipelines.jobs.config import ReportConfig
    tracker = None if args.no_tracking else tracking.setup(args.tracking_uri)
    cfg = ReportConfig(args.dataset, args.models, args.out, args.spot_check, args.spot_seed,
                       args.workers, args.scheduler, args.repeat)
    paths = stages.report_models(cfg, tracker)
    print(f"report: {paths['html']}")
    print(f"        {paths['md']}")
    if tracker is not None:
        print(f"MLflow: {tracking.ui_command(tracker.uri, tracker.experiment_id)}")
    return 0
