"""``hst report``: the HTML (and Markdown) accuracy report of trained models.

Scores every model of MODELDIR (written by ``hst train`` or ``hst run``) on the held-out
designs of its split, runs the full model at K new designs inside the space and absent
from the data set (the spot check) and at the paper's test points, and writes
``OUT/report.html``, ``OUT/report.md``, ``OUT/report.json`` and ``OUT/plots/``. With
tracking on, the report is attached to every model's MLflow run (``MODELDIR/tracking.json``)
and to a run of its own.
"""
from __future__ import annotations

import math
import os
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("report", help="HTML + Markdown accuracy report of trained models",
                       description=__doc__.split("\n\n")[1])
    from .cmd_evaluate import add_scoring_options
    add_scoring_options(p)
    p.add_argument("--out", default="report", metavar="DIR",
                   help="report directory (default: report)")
    p.add_argument("--spot-check", type=int, default=4, metavar="K",
                   help="new designs the full model runs at (default 4; 0: none)")
    p.add_argument("--spot-seed", type=int, default=None, help="seed of the spot-check designs")
    p.add_argument("--workers", type=int, default=2, help="local Dask workers (default 2)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask cluster")
    from .tracking import add_cli_options
    add_cli_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from surrogate.registry import MODEL_NAMES, load_model

    from . import model_registry, stages, tracking
    from .evaluation import Trained, evaluate_models, load_data
    from .job import JobConfig
    from .model_dir import read_tracking_file
    from .cmd_evaluate import held_out

    if args.spot_check < 0 or args.spot_check > 1000:
        raise ValueError(f"--spot-check = {args.spot_check} is out of range: [0, 1000]")
    held_out(args.dataset, args.models)   # checks the split belongs to this data set
    import json
    split = json.loads(Path(args.models, "split.json").read_text())
    data = load_data(args.dataset, split["test_fraction"], split["split_seed"],
                     split.get("require_settled", False))
    runs = read_tracking_file(args.models)
    tracker = None if args.no_tracking else tracking.setup(args.tracking_uri)
    trained = {}
    for name in MODEL_NAMES:
        d = os.path.join(args.models, name)
        if not os.path.isfile(os.path.join(d, "model.json")):
            continue
        r = runs.get(name, {})
        fit_s = math.nan
        if tracker is not None and r.get("run_id"):
            try:
                fit_s = tracker.client.get_run(r["run_id"]).data.metrics.get("fit_s", math.nan)
            except Exception:  # noqa: BLE001 - a run of another store
                r = {}
        trained[name] = Trained(name, load_model(d), fit_s, d,
                                r.get("run_id") if tracker else None, r.get("model_uri"))
    if not trained:
        raise ValueError(f"no trained model in {args.models!r}: run `hst train` first")
    ev = evaluate_models(trained, data)
    if args.repeat:
        from .cmd_evaluate import ceilings
        ev.metrics["r2_ceiling"] = ev.metrics["ctq"].map(ceilings(args.repeat, ev.heldout))
    if tracker is not None:
        for name, t in trained.items():
            if t.run_id:
                try:
                    mv = tracker.client.get_run(t.run_id).data.tags.get("hst.registered_version")
                except Exception:  # noqa: BLE001
                    mv = None
                champ = model_registry.champion_version(tracker)
                ev.models[name].update(version=mv, champion=bool(
                    mv and champ is not None and str(champ.version) == mv))
    cfg = JobConfig(dataset_dir=Path(args.dataset), models_dir=Path(args.models),
                    report_dir=Path(args.out), spot_check=args.spot_check,
                    spot_seed=args.spot_seed, workers=args.workers, scheduler=args.scheduler)
    paths = stages.report_stage(cfg, ev, trained, tracker)
    print(f"report: {paths['html']}")
    print(f"        {paths['md']}")
    if tracker is not None:
        print(f"MLflow: {tracking.ui_command(tracker.uri)}")
    return 0
