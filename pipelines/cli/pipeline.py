"""``hst pipeline run PIPELINE.toml``: the scheduled job (cron, systemd timer, CI)."""
from __future__ import annotations

from pipelines.cli.options import add_command_group

import sys

from pipelines.cli.dataset import LOCKED_EXIT


def add_pipeline_commands(sub) -> None:
    ps = add_command_group(sub, "pipeline", help="scheduled jobs: grow a data set (then train, "
                           "evaluate, report)",
                           description="Scheduled jobs described by a pipeline TOML file "
                           "(see pipelines/example_pipeline.toml).")
    r = ps.add_parser("run", help="do the next step(s) of a pipeline; idempotent, locked",
                      description="Take the data set's lock, finish a batch a killed run "
                      "left, label the next batch(es) towards the target, and log what "
                      "was done. A second overlapping run exits with code "
                      f"{LOCKED_EXIT} and a message naming the run that holds the lock.")
    r.add_argument("pipeline", metavar="PIPELINE.toml", help="pipeline file")
    r.add_argument("--dry-run", action="store_true",
                   help="log what the run would do, change nothing")
    r.add_argument("--progress", action="store_true",
                   help="show the progress bar (off by default: scheduled runs log)")
    r.add_argument("-q", "--quiet", action="store_true",
                   help="log to the pipeline's log file only, not to stderr")
    r.set_defaults(func=cmd_run)


def cmd_run(args) -> int:
    from dataset.generate import GenerationError
    from dataset.store import LockedError

    from pipelines.jobs.pipeline import load_pipeline, run_pipeline

    pipeline = load_pipeline(args.pipeline)
    try:
        did = run_pipeline(pipeline, dry_run=args.dry_run, progress=args.progress,
                           stderr_log=not args.quiet)
    except LockedError as exc:
        print(f"hst: error: {exc}", file=sys.stderr)
        return LOCKED_EXIT
    except GenerationError as exc:  # logged with its traceback in the pipeline's log
        print(f"hst: error: {exc}", file=sys.stderr)
        return 1
    after = did.get("after") or did.get("before") or {}
    print(f"pipeline {pipeline.name}: data set {did['dir']} has {after.get('n', 0)} designs "
          f"({after.get('ok', 0)} ok, {after.get('failed', 0)} failed); this run evaluated "
          f"{did['evaluated']} ({did['failed']} failed)"
          + (" [dry run]" if did["dry_run"] else ""))
    return 0
