"""Learning curves: each model refitted, with its own hyper-parameters, on nested subsets
of the training designs, scored on the interior test designs and on the boundary test set,
with the CPU its fit took (issue 37, item 4).

Where the curves flatten, more designs of that kind stop paying; where one model's curve
crosses another's, the cheaper one to grow changes (a GP's fit grows with the cube of its
designs, an MLP's with their number). The report draws them
(``pipelines.reports.learning.learning_plot``); ``benchmarks/learning_curves.py`` draws
them on large data sets for the documentation.
"""
from __future__ import annotations

import time
import warnings

import numpy as np
import pandas as pd

from surrogate.data import hash_order
from surrogate.metrics import score_frame
from surrogate.registry import make_model

COLUMNS = ["model", "n_train", "set", "ctq", "r2", "rmse", "cpu_s"]
"""One row per model, training size, test set ('interior', 'boundary') and CTQ; ``cpu_s``
is the process CPU of the fit [s] (every thread of this process)."""

SUBSET_SEED = 1
"""Seed of the hash order that makes the nested subsets (``surrogate.data.hash_order``):
the first k training designs in it are the subset of size k, for every model alike."""


def subset_sizes(n_train: int, fractions) -> list[int]:
    """Training sizes for ``fractions`` of ``n_train`` designs: at least 3 designs, at most
    all of them, each once, ascending.

    >>> subset_sizes(48, (0.25, 0.5, 1.0))
    [12, 24, 48]
    >>> subset_sizes(10, (0.1, 0.5))
    [3, 5]
    """
    out = {min(max(int(round(f * n_train)), 3), n_train) for f in fractions if 0 < f <= 1}
    return sorted(out)


def fit_cpu(name: str, params: dict, X, Y, space):
    """(model ``name`` with ``params`` fitted on ``X``, ``Y``, the process CPU seconds of
    that fit)."""
    model = make_model(name, **params)
    t0 = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a small subset's ROM bound
        model.fit(X, Y, space=space)
    return model, time.process_time() - t0


def learning_curve(name: str, model, data, fractions=(), sizes=(), progress=None) -> pd.DataFrame:
    """Rows ``COLUMNS`` of model ``name`` (``model``, fitted or not, gives the
    hyper-parameters) refitted on the first k training designs of ``data`` in the
    ``SUBSET_SEED`` hash order, for every k of ``subset_sizes(fractions)`` and of ``sizes``
    (designs; those above the training designs are left out), scored on ``data.test`` and,
    when there is one, ``data.boundary_test``. A fit that fails at a small k (too few
    designs for the model) is left out of the curve, not of the evaluation. ``progress``:
    called with (name, k) before each fit."""
    train = data.train
    order = hash_order(train.sample_id, seed=SUBSET_SEED)
    sets = {"interior": data.test}
    if data.boundary_test is not None:
        sets["boundary"] = data.boundary_test
    rows = []
    ks = set(subset_sizes(len(order), fractions)) | {int(k) for k in sizes if 3 <= k <= len(order)}
    for k in sorted(ks):
        if progress is not None:
            progress(name, k)
        sub = train.subset(np.isin(np.arange(len(order)), order[:k]))
        try:
            m, cpu = fit_cpu(name, model.get_params(), sub.X, sub.Y, data.ds.space)
        except ValueError:
            continue
        for set_name, d in sets.items():
            t = score_frame(name, d.Y, m.predict(d.X))
            t["n_train"], t["set"], t["cpu_s"] = k, set_name, cpu
            rows.append(t)
    if not rows:
        return pd.DataFrame(columns=COLUMNS)
    return pd.concat(rows, ignore_index=True)[COLUMNS]
