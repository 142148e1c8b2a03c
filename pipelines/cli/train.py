"""``hst train``: fit CTQ models on a data set's training designs and save them.

The held-out 20% (``surrogate.data.split_mask``: a keyed hash of the sample ids) is
never seen by any model; the split is written to ``MODELDIR/split.json`` so that
``hst evaluate`` scores every model on exactly those designs.
"""
from __future__ import annotations

import os
import sys


def register(subparsers) -> None:
    from surrogate.registry import MODEL_NAMES
    p = subparsers.add_parser("train", help="fit surrogate / reduced models on a data set",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", required=True, metavar="DIR",
                   help="data-set directory (_manifest.json + batch-*.parquet)")
    p.add_argument("--model", default="all", choices=[*MODEL_NAMES, "all"],
                   help="which model to fit (default: all)")
    p.add_argument("--out", default="models", metavar="MODELDIR",
                   help="directory the models and the split are written to (default: models)")
    p.add_argument("--test-fraction", type=float, default=0.2,
                   help="held-out share of the designs (default 0.2)")
    p.add_argument("--split-seed", type=int, default=0, help="key of the split hash")
    p.add_argument("--seed", type=int, default=0, help="random_state of every model")
    p.add_argument("--require-settled", action="store_true",
                   help="drop rows whose <ctq>_settled column is False")
    from pipelines.tracking.store import add_cli_options
    add_cli_options(p)            # --tracking-uri / --no-tracking
    p.set_defaults(func=run)


def model_names(choice: str) -> list[str]:
    from surrogate.registry import MODEL_NAMES
    return list(MODEL_NAMES) if choice == "all" else [choice]


def run(args) -> int:
    from dataset import store

    from pipelines.jobs.evaluation import load_data

    try:
        data = load_data(args.dataset, args.test_fraction, args.split_seed,
                         args.require_settled)
    except ValueError as exc:
        if "too few for a held-out" in str(exc):
            raise ValueError(f"--dataset {args.dataset}: {exc} (--test-fraction)") from None
        raise
    try:
        # one writer per model directory: a second `hst train` into it refuses at once
        with store.lock(args.out, what=f"hst train into {args.out}", kind="model directory"):
            return _train(args, data)
    except store.LockedError as exc:
        print(f"hst: error: {exc}", file=sys.stderr)
        return 75


def _train(args, data) -> int:
    from tqdm import tqdm

    from pipelines.jobs.training import finish_training, fit_model, write_split

    ds, test = data.ds, data.test_mask
    train = data.train
    split = write_split(args.dataset, ds, test, args.out, args.test_fraction, args.split_seed,
                        args.require_settled, data)
    d = data.describe()
    print(f"data set {args.dataset}: {ds.n_rows} rows, {len(ds.X)} usable, "
          f"{split['n_train']} train / {split['n_test']} held out "
          f"({d['n_calibration']} of them calibrate the intervals); boundary test set "
          f"{d['n_boundary']} designs; {len(ds.space.names)} design parameters")
    names = model_names(args.model)
    report = {}
    bar = tqdm(names, desc="train", unit="model")
    for name in bar:
        bar.set_postfix_str(name)
        model, fit_s = fit_model(name, {}, args.seed, train.X, train.Y, ds.space)
        model.save(os.path.join(args.out, name))
        report[name] = (fit_s, model)
    bar.close()
    champ, table = finish_training({n: m for n, (_, m) in report.items()}, data, args.out)
    report["champion"] = (sum(f for f, _ in report.values()), champ)
    not_logged = None
    if not args.no_tracking:   # one MLflow run per model (pipelines.tracking.log)
        from pipelines.tracking.log import NotLogged, track_training
        try:
            track_training(args, data, report)
        except NotLogged as exc:
            not_logged = exc
    for name, (fit_s, model) in report.items():
        print(f"{name:<7} fitted in {fit_s:7.1f} s -> {os.path.join(args.out, name)}")
        rom = model if name == "rom" else getattr(model, "rom_", None)
        if rom is not None:
            for group, rep in rom.fit_report_.items():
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
    print_choice(table)
    if not_logged is not None:
        print(f"hst: error: the models are saved in {args.out}, but {', '.join(not_logged.names)} "
              f"{'was' if len(not_logged.names) == 1 else 'were'} not logged to MLflow: "
              f"{not_logged.why}. Once the store answers, `hst evaluate --dataset "
              f"{args.dataset} --models {args.out}` logs and registers them.", file=sys.stderr)
        return 1
    return 0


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
