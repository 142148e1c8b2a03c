"""Fitting models on a data set's training designs, the one way ``hst train`` and the
train stage do it: the shared held-out split written to ``MODELDIR/split.json``
(``write_split``, read back by ``hst evaluate``) and one model fitted and timed
(``fit_model``)."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

from surrogate.registry import make_model

from .model_dir import SPLIT_FILE


def write_split(dataset_dir, ds, test_mask, models_dir, test_fraction: float,
                split_seed: int, require_settled: bool) -> dict:
    """``MODELDIR/split.json``: the data set, the split settings and the held-out ids."""
    split = {"dataset": os.path.abspath(dataset_dir), "test_fraction": test_fraction,
             "split_seed": split_seed, "require_settled": require_settled,
             "n_usable": len(ds.X), "n_rows": ds.n_rows, "n_dropped": ds.n_failed,
             "n_train": int((~test_mask).sum()), "n_test": int(test_mask.sum()),
             "test_ids": sorted(ds.sample_id[test_mask].tolist())}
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
