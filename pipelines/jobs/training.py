"""Fitting models on a data set's training designs, the one way ``hst train``, ``hst run``
and the scheduled pipeline do it (``train``): the shared held-out split written to
``MODELDIR/split.json`` (``write_split``, read back by ``hst evaluate`` and ``hst
report``), each model fitted and timed (``fit_model``), the intervals calibrated and the
per-CTQ champion composed (``finish_training``), each model's MLflow run."""
from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from surrogate.data import CTQS
from surrogate.registry import make_model

from pipelines.jobs.config import TrainConfig
from pipelines.jobs.evaluation import Data, Trained
from pipelines.jobs.model_dir import SPLIT_FILE

log = logging.getLogger("pipelines.jobs.training")


def train(cfg: TrainConfig, data: Data, tracker=None, parent_run_id: str | None = None,
          progress: bool = False) -> dict[str, Trained]:
    """Fit every model of ``cfg.models`` on ``data``'s training designs and save it into
    ``cfg.models_dir``, calibrate the intervals and compose the champion
    (``finish_training``); with a ``tracker``, one MLflow run per model and one for the
    champion (``pipelines.tracking.log.log_training``: ``NotLogged`` when the store
    fails, the models saved all the same). Returns name -> Trained, the champion last."""
    from tqdm import tqdm
    split = cfg.split
    write_split(cfg.dataset_dir, data.ds, data.test_mask, cfg.models_dir, split.test_fraction,
                split.split_seed, split.require_settled, data)
    out: dict[str, Trained] = {}
    bar = tqdm(cfg.models, desc="train", unit="model", disable=not progress)
    for name in bar:
        bar.set_postfix_str(name)
        log.info("train: %s on %d designs", name, len(data.train.X))
        model, fit_s = fit_model(name, cfg.hyper.get(name, {}), cfg.model_seed,
                                 data.train.X, data.train.Y, data.ds.space)
        mdir = os.path.join(cfg.models_dir, name)
        model.save(mdir)
        out[name] = Trained(name, model, fit_s, mdir)
        log.info("train: %s fitted in %.1f s", name, fit_s)
    bar.close()
    champ, _ = finish_training({n: t.model for n, t in out.items()}, data, cfg.models_dir)
    log.info("train: champion per CTQ: %s", ", ".join(
        f"{c} {m}" for c, m in champ.choice.items()))
    out["champion"] = Trained("champion", champ, sum(t.fit_s for t in out.values()),
                              os.path.join(cfg.models_dir, "champion"))
    if tracker is not None:
        from pipelines.tracking.log import log_training
        log_training(tracker, out, split, data, cfg.models_dir, parent_run_id)
    return out


def write_split(dataset_dir, ds, test_mask, models_dir, test_fraction: float,
                split_seed: int, require_settled: bool, data=None) -> dict:
    """``MODELDIR/split.json``: the data set, the split settings, the held-out ids (and,
    with ``data``, the calibration halves and the boundary test set)."""
    split = {"dataset": os.path.abspath(dataset_dir), "test_fraction": test_fraction,
             "split_seed": split_seed, "require_settled": require_settled,
             "n_usable": len(ds.X), "n_rows": ds.n_rows, "n_dropped": ds.n_failed,
             "n_train": int((~test_mask).sum()), "n_test": int(test_mask.sum()),
             "test_ids": sorted(ds.sample_id[test_mask].tolist())}
    if data is not None:
        split["calibration_ids"] = ([] if data.calib_mask is None else
                                    sorted(ds.sample_id[data.calib_mask].tolist()))
        split["boundary_ids"] = ([] if data.boundary is None else
                                 sorted(data.boundary.sample_id.tolist()))
    Path(models_dir).mkdir(parents=True, exist_ok=True)
    (Path(models_dir) / SPLIT_FILE).write_text(json.dumps(split, indent=1))
    return split


def fit_model(name: str, hyper: dict, seed: int, X, Y, space):
    """(fitted model, fit seconds): model ``name`` with ``hyper`` (and ``random_state =
    seed`` unless given; the reduced model has none) fitted on ``X``, ``Y``."""
    params = dict(hyper or {})
    if name != "rom":
        params.setdefault("random_state", seed)
    model = make_model(name, **params)
    t0 = time.perf_counter()
    model.fit(X, Y, space=space)
    return model, time.perf_counter() - t0


def calibrate_interval(model, data, train=None) -> dict | None:
    """Calibrate ``model``'s interval and attach it (``surrogate.conformal.fit_interval``;
    interior and boundary classes) on every design it can be scored on out of sample:
    the calibration halves of ``data``'s held-out designs, and the training designs
    (``train``; default ``data.train``) through the model's out-of-fold predictions
    (``Surrogate.out_of_fold``: cross-conformal). The training designs multiply the
    calibration set by about ten: a 95 % split-conformal interval calibrated on n scores
    holds a Beta(n + 1 - l, l) share of new designs, l = n + 1 - ceil(0.95 (n + 1))
    (Angelopoulos & Bates 2021, sec. 3.2): 0.968 +- 0.031 at the 30 interior halves of a
    400-design set, 0.950 +- 0.012 at 300. None (the model left as it is) when there are
    too few designs of either kind."""
    from surrogate.conformal import fit_interval
    train = data.train if train is None else train
    model.set_interval(None)
    frames = []          # (X, Y, P) of each source
    oof = model.out_of_fold()
    if (oof is not None and len(oof[0]) == len(train.X)
            and (oof[1] is not None or not model.supports_std)):
        P = pd.DataFrame(oof[0], columns=list(CTQS))
        for k, c in enumerate(CTQS if model.supports_std else ()):
            P[f"{c}_std"] = oof[1][:, k]
        frames.append((train.X, train.Y, P))
    n_oof = len(frames[0][0]) if frames else 0
    for d in (data.calibration, data.boundary_calibration):
        if d is not None:
            frames.append((d.X, d.Y, model.predict(d.X, return_std=model.supports_std)))
    if not frames:
        return None
    X = pd.concat([f[0] for f in frames], ignore_index=True)
    Y = pd.concat([f[1] for f in frames], ignore_index=True)
    P = pd.concat([f[2].reset_index(drop=True) for f in frames], ignore_index=True)
    iv = fit_interval(np.clip(model.space_.to_unit(X.to_numpy(float)), 0, 1), Y, P)
    if iv is not None:
        iv["n_out_of_fold"] = n_oof
    model.set_interval(iv)
    return iv


def choice_table(models: dict, data) -> pd.DataFrame:
    """Per model and CTQ the scores the champion is chosen on (``Data.calibration_sets``):
    R^2, RMSE, max error and NRMSE inside the space and on its boundary, and ``worse``,
    the larger of the two NRMSEs."""
    from surrogate.metrics import score_frame
    rows = []
    sets = data.calibration_sets()
    for name, model in models.items():
        parts = {k: score_frame(name, d.Y, model.predict(d.X)).set_index("ctq")
                 for k, d in sets.items()}
        for c in parts["interior"].index:
            row = {"model": name, "ctq": c}
            for k, t in parts.items():
                row.update({f"{k}_{m}": float(t.loc[c, m])
                            for m in ("r2", "rmse", "max_error", "nrmse")})
            row["worse"] = max(row[f"{k}_nrmse"] for k in parts)
            rows.append(row)
    return pd.DataFrame(rows)


def compose_champion(models: dict, data):
    """(champion, table): the ``surrogate.champion.PerCTQChampion`` that answers each CTQ
    with the model whose worse of interior and boundary NRMSE is lowest (``choice_table``;
    ties: the first in ``models``' order), and that table with a ``chosen`` column."""
    from surrogate.champion import PerCTQChampion
    table = choice_table(models, data)
    key = table["worse"].astype(float).fillna(np.inf)    # a constant CTQ: NaN NRMSE
    best = table.loc[key.groupby(table["ctq"], sort=False).idxmin()]
    choice = dict(zip(best["ctq"], best["model"]))
    table["chosen"] = [choice[c] == m for m, c in zip(table["model"], table["ctq"])]
    champ = PerCTQChampion.of(choice, models, scores=table.to_dict("records"))
    return champ, table


def finish_training(models: dict, data, models_dir) -> tuple:
    """What every training ends with, ``hst train`` and the train stage alike: each
    model's interval calibrated and the model saved again, then the per-CTQ champion
    composed and saved to ``MODELDIR/champion``. Returns (champion, choice table)."""
    for name, model in models.items():
        if calibrate_interval(model, data) is not None:
            model.save(os.path.join(models_dir, name))
    champ, table = compose_champion(models, data)
    champ.save(os.path.join(models_dir, "champion"))
    return champ, table
