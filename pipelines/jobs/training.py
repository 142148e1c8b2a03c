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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from surrogate.data import CTQS
from surrogate.registry import make_model

from pipelines.jobs.config import TrainConfig
from pipelines.jobs.evaluation import Data, Trained, worse_nrmse
from pipelines.tracking.model_dir import SPLIT_FILE

log = logging.getLogger("pipelines.jobs.training")


def train(cfg: TrainConfig, data: Data, tracker=None, parent_run_id: str | None = None,
          progress: bool = False) -> dict[str, Trained]:
    """Fit every model of ``cfg.models`` on ``data``'s training designs and save it into
    ``cfg.models_dir``, calibrate the intervals and compose the champion
    (``finish_training``); with a ``tracker``, one MLflow run per model and one for the
    champion (``pipelines.jobs.mlflow_log.log_training``: ``NotLogged`` when the store
    fails, the models saved all the same). Returns name -> Trained, the champion last."""
    from tqdm import tqdm

    from pipelines.reports import history
    from pipelines.tracking import model_dir
    split = cfg.split
    out: dict[str, Trained] = {}
    final = os.path.abspath(cfg.models_dir)
    with model_dir.staging(final) as tmp:          # whole or not at all
        new_split = write_split(cfg.dataset_dir, data.ds, data.test_mask, tmp,
                                split.test_fraction, split.split_seed, split.require_settled,
                                data)
        kept = model_dir.carry_over(final, tmp, new_split, data.digest,
                                    skip=[*cfg.models, "champion"])
        model_dir.carry_records(final, tmp, [history.HISTORY_FILE])
        bar = tqdm(cfg.models, desc="train", unit="model", disable=not progress)
        for name in bar:
            bar.set_postfix_str(name)
            log.info("train: %s on %d designs", name, len(data.train.X))
            model, fit_s = fit_model(name, cfg.hyper.get(name, {}), cfg.model_seed,
                                     data.train.X, data.train.Y, data.ds.space)
            model.save(os.path.join(tmp, name))
            out[name] = Trained(name, model, fit_s, os.path.join(final, name))
            log.info("train: %s fitted in %.1f s", name, fit_s)
        bar.close()
        champ, _ = finish_training({n: t.model for n, t in out.items()}, data, tmp)
        log.info("train: champion per CTQ: %s", ", ".join(
            f"{c} {m}" for c, m in champ.choice.items()))
        out["champion"] = Trained("champion", champ, sum(t.fit_s for t in out.values()),
                                  os.path.join(final, "champion"))
        model_dir.write_manifest(tmp, os.path.abspath(cfg.dataset_dir), data.digest,
                                 [*out, *kept])
    if tracker is not None:
        from pipelines.jobs.mlflow_log import log_training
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


TOLD_APART = 0.05
"""Two models are told apart on a CTQ when the worse one is not worse in fewer than this
share of the bootstrap resamples (``not_worse_share``)."""
PREFERENCE = ("rom", "hybrid", "gp", "mlp_physics", "mlp")
"""Which model answers a CTQ when the designs cannot tell it from the lowest score
(``preferred``): the reduced model's physics first (it extrapolates by its equations),
then the physics with a kernel correction, the kernel alone, the physics with a network
correction, the network alone (the roughest between designs on a small set)."""
BOOTSTRAP = 2000
"""Paired bootstrap resamples of the designs that tell the champion's choice from its
runner-up (``runner_up``)."""


def judged_designs(models: dict, data) -> dict:
    """Class of design -> (Y, {model: predictions}) of every design the champion can be
    chosen on: the training designs out of fold (each model's ``out_of_fold``: designs it
    did not see) and the calibration halves of the held-out and boundary test designs, by
    class of design (``surrogate.conformal.boundary_class``). Where a model keeps no
    out-of-fold predictions of the training designs, every model is judged on the
    calibration halves alone (the same designs for all)."""
    from surrogate.conformal import CLASSES, boundary_class
    train = data.train
    oof = {n: m.out_of_fold() for n, m in models.items()}
    use_oof = all(o is not None and len(o[0]) == len(train.X) for o in oof.values())
    parts = []
    if use_oof:
        parts.append((train.X, train.Y, {n: pd.DataFrame(o[0], columns=list(CTQS))
                                         for n, o in oof.items()}))
    halves = [d for d in (data.calibration, data.boundary_calibration) if d is not None]
    if not halves and not use_oof:      # too few designs for halves: the test designs
        halves = [d for d in (data.test, data.boundary_test) if d is not None]
    for d in halves:
        parts.append((d.X, d.Y, {n: m.predict(d.X) for n, m in models.items()}))
    X = pd.concat([p[0] for p in parts], ignore_index=True)
    Y = pd.concat([p[1] for p in parts], ignore_index=True)
    P = {n: pd.concat([p[2][n].reset_index(drop=True) for p in parts], ignore_index=True)
         for n in models}
    space = next(iter(models.values())).space_
    cls = boundary_class(np.clip(space.to_unit(X.to_numpy(float)), 0.0, 1.0))
    out = {}
    for k, mask in zip(CLASSES, (~cls, cls)):
        if mask.sum() >= 2:
            out[k] = (Y[mask].reset_index(drop=True),
                      {n: p[mask].reset_index(drop=True) for n, p in P.items()})
    return out


def choice_table(models: dict, data) -> pd.DataFrame:
    """Per model and CTQ the scores the champion is chosen on (``judged_designs``): R^2,
    RMSE, max error and NRMSE inside the space and on its boundary, on how many designs
    (``n_interior``, ``n_boundary``), and ``worse``, the larger of the two NRMSEs."""
    from surrogate.metrics import score_frame
    rows = []
    sets = judged_designs(models, data)
    for name in models:
        parts = {k: score_frame(name, Y, P[name]).set_index("ctq") for k, (Y, P) in sets.items()}
        for c in CTQS:
            row = {"model": name, "ctq": c}
            for k, t in parts.items():
                row.update({f"{k}_{m}": float(t.loc[c, m])
                            for m in ("r2", "rmse", "max_error", "nrmse")})
                row[f"n_{k}"] = int(t.loc[c, "n"])
            row["worse"] = float(worse_nrmse(*(row[f"{k}_nrmse"] for k in parts)))
            rows.append(row)
    table = pd.DataFrame(rows)
    table.attrs["sets"] = sets
    return table


def not_worse_share(sets: dict, ctq: str, best: str, other: str, seed: int = 0) -> float:
    """The share of paired bootstrap resamples of the designs (each class resampled on its
    own) in which ``other``'s worse-of-interior-and-boundary NRMSE on ``ctq`` is not above
    ``best``'s: the two are told apart when it is under ``TOLD_APART``."""
    rng = np.random.default_rng(seed)
    worse_b, worse_r = np.zeros(BOOTSTRAP), np.zeros(BOOTSTRAP)
    for k, (Y, P) in sets.items():
        y = Y[ctq].to_numpy(float)
        eb = (P[best][ctq].to_numpy(float) - y) ** 2
        er = (P[other][ctq].to_numpy(float) - y) ** 2
        idx = rng.integers(0, len(y), (BOOTSTRAP, len(y)))
        sd = np.maximum(y[idx].std(axis=1), 1e-300)
        worse_b = worse_nrmse(worse_b, np.sqrt(eb[idx].mean(axis=1)) / sd)
        worse_r = worse_nrmse(worse_r, np.sqrt(er[idx].mean(axis=1)) / sd)
    return float(np.mean(worse_r <= worse_b))


def runner_up(table: pd.DataFrame, sets: dict, ctq: str, best: str,
              seed: int = 0) -> dict:
    """The runner-up of ``best`` for ``ctq`` (the next lowest worse NRMSE) and whether the
    designs tell them apart (``not_worse_share``: ``p``, ``told_apart``)."""
    t = table[table.ctq == ctq].sort_values("worse")
    others = [m for m in t.model if m != best]
    if not others:
        return {"runner_up": None, "p": None, "told_apart": None}
    p = not_worse_share(sets, ctq, best, others[0], seed)
    return {"runner_up": others[0], "p": p, "told_apart": p < TOLD_APART}


def preferred(table: pd.DataFrame, sets: dict, ctq: str, best: str) -> str:
    """The model that answers ``ctq``: the first of ``PREFERENCE`` that the designs cannot
    tell apart from ``best``, the lowest score (``best`` itself when it is told apart from
    every model it is preferred below, or not in ``PREFERENCE``). On a few designs the
    scores of a smooth physics model and of a rough network can sit in either order; the
    one preferred then answers, because it fails more gently outside the designs (issue 37:
    on the main job's ten training designs the physics MLP won every CTQ on a handful of
    calibration designs and was too rough for ``hst tolerance``'s response surface)."""
    if best not in PREFERENCE:
        return best
    fitted = set(table.loc[table.ctq == ctq, "model"])
    for name in PREFERENCE[:PREFERENCE.index(best)]:
        if name in fitted and not_worse_share(sets, ctq, best, name) >= TOLD_APART:
            return name
    return best


def compose_champion(models: dict, data):
    """(champion, table): the ``surrogate.champion.PerCTQChampion`` that answers each CTQ
    with the model whose worse of interior and boundary NRMSE is lowest (``choice_table``,
    on the training designs out of fold and the calibration halves; ties: the first in
    ``models``' order), or with a model preferred to it that the designs cannot tell
    apart from it (``preferred``; the table's ``lowest`` marks the lowest score), and that table with a ``chosen`` column and, on the chosen rows,
    the runner-up and whether the designs tell the two apart (``runner_up``)."""
    from surrogate.champion import PerCTQChampion
    table = choice_table(models, data)
    sets = table.attrs.pop("sets")
    key = table["worse"].astype(float).fillna(np.inf)    # a constant CTQ: NaN NRMSE
    best = table.loc[key.groupby(table["ctq"], sort=False).idxmin()]
    lowest = dict(zip(best["ctq"], best["model"]))
    choice = {c: preferred(table, sets, c, m) for c, m in lowest.items()}
    table["lowest"] = [lowest[c] == m for m, c in zip(table["model"], table["ctq"])]
    table["chosen"] = [choice[c] == m for m, c in zip(table["model"], table["ctq"])]
    apart = {c: runner_up(table, sets, c, m) for c, m in choice.items()}
    for key2 in ("runner_up", "p", "told_apart"):
        table[key2] = [apart[c][key2] if chosen else None
                       for c, chosen in zip(table["ctq"], table["chosen"])]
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


@dataclass
class TrainResult:
    """What ``train_directory`` did: ``data`` (the data set and its split), ``trained``
    (name -> Trained, the champion last), ``tracker`` (None without tracking) and
    ``not_logged`` (``NotLogged``: models saved but not logged, and why; None when all
    were logged or tracking was off)."""

    data: Data
    trained: dict
    tracker: object | None = None
    not_logged: object | None = None


def train_directory(cfg: TrainConfig, tracking_uri: str | None = None, tracking: bool = True,
                    progress: bool = False, on_data=None) -> TrainResult:
    """``hst train``'s one call: load ``cfg.dataset_dir`` with its split, then, holding
    the model directory's lock, ``train`` every model of ``cfg`` into ``cfg.models_dir``
    and log it to the MLflow store at ``tracking_uri``. A store that cannot be reached or
    fails on the way costs no model: they are saved and ``not_logged`` says which.

    Parameters
    ----------
    cfg : TrainConfig
    tracking_uri : str or None
    tracking : bool
        Log to MLflow (one run per model).
    progress : bool
        A progress bar over the models.
    on_data : callable or None
        Called with the loaded ``Data`` before the fits start (the command prints it).

    Returns
    -------
    TrainResult

    Raises
    ------
    OptionError
        ``test_fraction`` leaves too few designs for a held-out set.
    dataset.store.LockedError
        Another training writes into ``cfg.models_dir``.
    """
    from dataset import store

    from pipelines.jobs.evaluation import load_data
    from pipelines.jobs.mlflow_log import NotLogged
    from pipelines.jobs.options import OptionError
    from pipelines.tracking import store as tracking_store
    from pipelines.tracking.model_dir import lock_path

    split = cfg.split
    try:
        data = load_data(cfg.dataset_dir, split.test_fraction, split.split_seed,
                         split.require_settled)
    except ValueError as exc:
        if "too few for a held-out" in str(exc):
            raise OptionError(f"{{dataset}} {cfg.dataset_dir}: {exc} ({{test_fraction}})",
                              "dataset", "test_fraction") from None
        raise
    if on_data is not None:
        on_data(data)
    # one writer per model directory: a second training into it refuses at once
    with store.lock(cfg.models_dir, what=f"hst train into {cfg.models_dir}",
                    kind="model directory", file=lock_path(cfg.models_dir)):
        tracker, unreachable = None, None
        if tracking:
            try:
                tracker = tracking_store.setup(tracking_uri)
            except ValueError as exc:     # the store cannot be reached: train all the same
                unreachable = str(exc)
        out = TrainResult(data, {}, tracker)
        try:
            out.trained = train(cfg, data, tracker, progress=progress)
        except NotLogged as exc:
            out.trained, out.not_logged = exc.trained, exc
        if unreachable is not None:
            out.not_logged = NotLogged(list(out.trained), unreachable)
    return out
