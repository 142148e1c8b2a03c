"""``hst train``: fit CTQ models on a data set's training designs and save them.

The held-out 20% (``surrogate.data.split_mask``: a keyed hash of the sample ids) is
never seen by any model; the split is written to ``MODELDIR/split.json`` so that
``hst evaluate`` scores every model on exactly those designs.
"""
from __future__ import annotations

import os
import sys


def add_train_commands(subparsers) -> None:
    from surrogate.registry import DEFAULT_MODELS, MODEL_NAMES
    p = subparsers.add_parser("train", help="fit surrogate / reduced models on a data set",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", required=True, metavar="DIR",
                   help="data-set directory (_manifest.json + batch-*.parquet)")
    p.add_argument("--model", default="default", choices=[*MODEL_NAMES, "all", "default"],
                   help=f"which model to fit: one of them, all ({', '.join(MODEL_NAMES)}) "
                   f"or default ({', '.join(DEFAULT_MODELS)}; the default)")
    p.add_argument("--out", default="models", metavar="MODELDIR",
                   help="directory the models and the split are written to (default: models)")
    p.add_argument("--test-fraction", type=float, default=0.2,
                   help="held-out share of the designs (default 0.2)")
    p.add_argument("--split-seed", type=int, default=0, help="key of the split hash")
    p.add_argument("--seed", type=int, default=0, help="random_state of every model")
    p.add_argument("--require-settled", action="store_true",
                   help="drop rows whose <ctq>_settled column is False")
    from pipelines.cli.options import add_tracking_options
    add_tracking_options(p)            # --tracking-uri / --no-tracking
    p.set_defaults(func=run_train)


def run_train(args) -> int:
    import pandas as pd

    from dataset import store
    from surrogate.registry import DEFAULT_MODELS, MODEL_NAMES

    from pipelines.cli.options import call_library
    from pipelines.jobs.config import SplitConfig, TrainConfig
    from pipelines.jobs.training import train_directory

    models = {"all": tuple(MODEL_NAMES), "default": DEFAULT_MODELS}.get(args.model,
                                                                       (args.model,))
    cfg = TrainConfig(args.dataset, args.out, models, model_seed=args.seed,
                      split=SplitConfig(args.test_fraction, args.split_seed,
                                        args.require_settled))
    try:
        res = call_library(train_directory, None, cfg, args.tracking_uri,
                           tracking=not args.no_tracking, progress=True,
                           on_data=lambda data: _print_data(cfg, data))
    except store.LockedError as exc:
        print(f"hst: error: {exc}", file=sys.stderr)
        return 75
    if res.tracker is not None and res.not_logged is None:
        from pipelines.tracking import store as tracking
        print(f"MLflow: {len(res.trained)} run(s) in {res.tracker.uri} "
              f"({tracking.ui_command(res.tracker.uri, res.tracker.experiment_id)})")
    for name, t in res.trained.items():
        print(f"{name:<7} fitted in {t.fit_s:7.1f} s -> {os.path.join(cfg.models_dir, name)}")
        _print_fit_report(t.model if name == "rom" else getattr(t.model, "rom_", None))
    print_choice(pd.DataFrame(res.trained["champion"].model.scores_))
    if res.not_logged is not None:
        names = res.not_logged.names
        print(f"hst: error: the models are saved in {cfg.models_dir}, but {', '.join(names)} "
              f"{'was' if len(names) == 1 else 'were'} not logged to MLflow: "
              f"{res.not_logged.why}. Once the store answers, `hst evaluate --dataset "
              f"{cfg.dataset_dir} --models {cfg.models_dir}` logs and registers them.",
              file=sys.stderr)
        return 1
    return 0


def _print_data(cfg, data) -> None:
    """The data set's rows and its split, before the fits start."""
    d = data.describe()
    print(f"data set {cfg.dataset_dir}: {data.ds.n_rows} rows, {len(data.ds.X)} usable, "
          f"{d['n_train']} train / {d['n_heldout']} held out "
          f"({d['n_calibration']} of them calibrate the intervals); boundary test set "
          f"{d['n_boundary']} designs; {len(data.ds.space.names)} design parameters")


def _print_fit_report(rom) -> None:
    """The reduced model's fitted coefficients per group, their 95 % intervals, and a
    warning for each one that ended at its bound."""
    for group, rep in ({} if rom is None else rom.fit_report_).items():
        ci = rep.get("ci95", {})
        coefs = ", ".join(
            f"{k} = {v:.4g}" + (f" [{ci[k][0]:.4g}, {ci[k][1]:.4g}]" if k in ci else "")
            for k, v in rep["coefficients"].items())
        print(f"        {group:<8} {coefs}   (rms scaled residual "
              f"{rep['rms_scaled_residual_unfitted']:.3f} -> "
              f"{rep['rms_scaled_residual_fitted']:.3f})")
        for k in rep.get("at_bound", []):
            print(f"        WARNING: {k} ended at its bound: the data want a value "
                  "outside its physical range")


def print_choice(table) -> None:
    """The champion's per-CTQ choice: each model's worse of interior and boundary NRMSE."""
    sets = [k for k in ("interior", "boundary") if f"{k}_r2" in table]
    print("champion per CTQ (the model with the lowest worse-of-" + "/".join(sets)
          + " NRMSE; R^2 " + " / ".join(sets) + "):")
    for c, g in table.groupby("ctq", sort=False):
        best = g[g["chosen"]].iloc[0]
        scores = ", ".join(f"{r.model} " + "/".join(f"{r[f'{k}_r2']:.4f}" for k in sets)
                           for _, r in g.iterrows())
        print(f"  {c:<26} {best.model:<7} ({scores})")
