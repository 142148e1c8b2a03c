"""An optimum the full model confirms (issue 22): optimise, check, add data there, refit.

``confirm_optimum`` runs ``queries.optimize`` on the per-CTQ champion of a models
directory (written by ``hst train``), then the full model at the optimum. The optimum is
*confirmed* (``confirmation_verdict``) when the full model labels it, every CTQ of the full model lies
inside the surrogate's 95 % interval, a neutral pressure within ``NEUTRAL_TOL_PSI`` as
well, and every constraint holds on the full model. Otherwise the checked design and
``INFILL - 1`` designs around it (``infill_designs``: the free coordinates moved by a
normal step of ``STEP`` in the unit cube) are labelled into the data set as one batch
(``add_infill``, sampling rule ``infill`` with the query that chose it and the round),
every model of the directory is refitted with its own hyper-parameters and the champion
composed again (``retrain``), and the optimiser runs again, up to ``rounds`` times.
Infill designs are never interior held-out designs (``Dataset.heldout_mask``: space-filling
designs only) and do not grow the boundary test set.
"""
from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field

import numpy as np

from highfid.ctq import NEUTRAL_CTQS
from surrogate.data import CTQS
from surrogate.metrics import Z95

log = logging.getLogger("pipelines.design.infill")

ROUNDS = 4
"""Default optimisation rounds (the first plus up to three after infill)."""
INFILL = 4
"""Designs of an infill batch: the checked optimum and three around it."""
STEP = 0.04
"""Standard deviation of the infill designs' offsets, in the unit cube of the space."""
NEUTRAL_TOL_PSI = 0.5
"""Largest full-model/surrogate difference on a neutral pressure for a confirmation."""


@dataclass
class Round:
    """One optimisation round: the optimiser's answer and the verdict on it."""

    number: int
    result: dict
    confirmed: bool
    reasons: list[str] = field(default_factory=list)
    infill_batch: int | None = None


def confirmation_verdict(res: dict) -> tuple[bool, list[str]]:
    """(confirmed, what disagrees) of one ``queries.optimize`` result (verified)."""
    full = res.get("full_model") or {}
    if full.get("status") != "ok":
        return False, [f"the full model did not label the optimum ({full.get('error')})"]
    why = []
    std = res.get("surrogate_std") or {}
    for c, s in res["surrogate"].items():
        d = full[c] - s
        sd = std.get(c)
        if sd is not None and math.isfinite(sd) and abs(d) > Z95 * sd:
            why.append(f"{c}: full model {full[c]:.4g}, surrogate {s:.4g} +- {Z95 * sd:.2g} "
                       "(outside its 95 % interval)")
        if c in NEUTRAL_CTQS and abs(d) > NEUTRAL_TOL_PSI:
            why.append(f"{c}: full model {full[c]:.4g}, surrogate {s:.4g} (more than "
                       f"{NEUTRAL_TOL_PSI} psi off)")
    for con in res.get("constraints", []):
        if not con.get("satisfied_full_model", False):
            why.append(f"constraint {con['ctq']} {con['op']} {con['value']:g} fails on the "
                       f"full model ({con.get('full_model')})")
    return not why, why


def infill_designs(space, design: dict, fixed: dict, n: int = INFILL, seed: int = 0,
                   step: float = STEP) -> np.ndarray:
    """``n`` designs (rows in ``space.names`` order): ``design`` itself, then ``n - 1``
    normal steps of ``step`` from it in the unit cube (clipped to the space), the
    ``fixed`` parameters held."""
    x0 = np.array([[design[nm] for nm in space.names]], float)
    u0 = np.clip(space.to_unit(x0), 0.0, 1.0)
    rng = np.random.default_rng(seed)
    U = np.repeat(u0, n, axis=0)
    free = np.array([nm not in fixed for nm in space.names])
    U[1:, free] = np.clip(U[1:, free] + rng.normal(0.0, step, (n - 1, int(free.sum()))),
                          0.0, 1.0)
    X = space.from_unit(U)
    X[0] = x0[0]
    return X


def add_infill(dataset_dir, X: np.ndarray, query: dict, workers: int | None = None) -> int:
    """Label designs ``X`` into the data set as one infill batch; returns its number."""
    return _infill_batch(dataset_dir, X, query, workers=workers)


def _infill_batch(dataset_dir, X: np.ndarray, query: dict, workers: int | None = None,
                  **generate_kw) -> int:
    from dataset import store
    from dataset.generate import generate
    from dataset.sample import BatchPlan, space_filling
    from dataset.space import sample_id

    def planner(space, m, k, n, values, ids):
        ids_new = [sample_id(dict(zip(space.names, row)), space.names) for row in X]
        keep = [i for i, s in enumerate(ids_new) if s not in ids]
        Xk = X[keep]
        return BatchPlan(k, int(query.get("seed", 0)), 0, space.hash, list(space.names),
                         [ids_new[i] for i in keep], [[float(v) for v in r] for r in Xk],
                         space_filling(space.to_unit(Xk)), {**query, "rule": "infill"})

    m = store.read_manifest(dataset_dir)
    ids = set(store.existing_designs(dataset_dir, [p["name"] for p in m["space"]])[0])
    new = len({sample_id(dict(zip([p["name"] for p in m["space"]], r)),
                         [p["name"] for p in m["space"]]) for r in X} - ids)
    if new == 0:
        raise ValueError("every infill design is in the data set already")
    r = generate(dataset_dir, m["n_designs"] + m.get("n_boundary_test", 0) + new,
                 planner=planner, n_workers=workers, progress=False,
                 batch_size=max(new, 1), infill=True, **generate_kw)
    return r.batches[0]


def add_labelled(dataset_dir, source_dir, query: dict, ids=None) -> int | None:
    """Copy the ok designs of data set ``source_dir`` (labelled by the full model on the
    same base design and solver settings, e.g. the units of ``hst tolerance --verify``;
    ``ids``: only these sample ids) into ``dataset_dir`` as one infill batch, their labels
    as they are (nothing is run again); returns the batch number, None when every one is
    there already."""
    from dataset import store
    from dataset.space import sample_id

    m, src = store.read_manifest(dataset_dir), store.read_manifest(source_dir)
    for key in ("base_params", "solver_settings"):
        if m.get(key) != src.get(key):
            raise ValueError(f"{source_dir} was labelled on other {key} than {dataset_dir}; "
                             "its labels cannot join that data set")
    names = [p["name"] for p in m["space"]]
    if [p["name"] for p in src["space"]] != names:
        raise ValueError(f"{source_dir} has other design parameters than {dataset_dir}")
    rows = store.load_dataset(source_dir)
    rows = rows[rows.status == "ok"].drop_duplicates("sample_id")
    if ids is not None:
        rows = rows[rows.sample_id.isin(set(ids))]
    have = set(store.existing_designs(dataset_dir, names)[0])
    rows = rows[~rows.sample_id.isin(have)]
    if not len(rows):
        return None
    labels = {r.sample_id: {"status": "ok", "error": "", "wall_s": float(r.wall_s),
                            **{c: float(getattr(r, c)) for c in CTQS}}
              for r in rows.itertuples()}

    def lookup(changes, base, settings):
        return dict(labels[sample_id({k: changes[k] for k in names}, names)])

    X = rows[names].to_numpy(float)
    return _infill_batch(dataset_dir, X, query, evaluator=lookup, inline=True)


def retrain(models_dir: str) -> object:
    """Refit every model of a models directory on its data set (the split and each
    model's hyper-parameters as ``hst train`` wrote them), calibrate and compose the
    champion again (``training.finish_training``); returns the champion."""
    from surrogate.model_json import read_model_json
    from surrogate.registry import MODEL_NAMES, model_class

    from pipelines.jobs.evaluation import load_data
    from pipelines.jobs.training import finish_training, fit_model, write_split
    from pipelines.tracking import model_dir

    split = model_dir.read_split(models_dir)
    data = load_data(split["dataset"], split["test_fraction"], split["split_seed"],
                     split.get("require_settled", False))
    models = {}
    with model_dir.staging(models_dir) as tmp:     # the old models stay whole until done
        for name in MODEL_NAMES:
            mdir = os.path.join(models_dir, name)
            if not os.path.isfile(os.path.join(mdir, "model.json")):
                continue
            params = model_class(name).saved_params(read_model_json(mdir).get("params", {}))
            seed = params.pop("random_state", 0)
            model, _ = fit_model(name, params, seed, data.train.X, data.train.Y,
                                 data.ds.space)
            model.save(os.path.join(tmp, name))
            models[name] = model
        write_split(split["dataset"], data.ds, data.test_mask, tmp,
                    split["test_fraction"], split["split_seed"],
                    split.get("require_settled", False), data)
        champ, _ = finish_training(models, data, tmp)
        model_dir.write_manifest(tmp, split["dataset"], data.digest, [*models, "champion"])
    return champ


def models_dir_of(ref: str) -> str | None:
    """The models directory (with ``split.json``) behind the model reference ``ref``, or
    None (a registry reference)."""
    from pipelines.tracking.model_dir import SPLIT_FILE
    d = os.path.abspath(ref)
    if os.path.basename(d) == "champion":
        d = os.path.dirname(d)
    if os.path.isfile(os.path.join(d, SPLIT_FILE)) and \
            os.path.isfile(os.path.join(d, "champion", "model.json")):
        return d
    return None


def confirm_optimum(models_dir: str, objective: str, maximize: bool = False,
                    constraints=(), fixed=None, rounds: int = ROUNDS, seed: int = 0,
                    maxiter: int = 150, workers: int | None = None, on_round=None
                    ) -> list[Round]:
    """Optimise on the champion of ``models_dir`` until the full model confirms the
    optimum or ``rounds`` rounds are done (see the module docstring). ``on_round(Round)``
    is called after each round (the command prints it). Returns the rounds."""
    from pipelines.design.queries import load, optimize

    out: list[Round] = []
    from pipelines.tracking.model_dir import read_split
    split = read_split(models_dir)
    for k in range(1, rounds + 1):
        lm = load(os.path.join(models_dir, "champion"))
        res = optimize(lm, objective, maximize=maximize, constraints=constraints,
                       fixed=fixed, verify=True, seed=seed, maxiter=maxiter, workers=workers)
        ok, why = confirmation_verdict(res)
        rnd = Round(k, res, ok, why)
        out.append(rnd)
        if not ok and k < rounds:
            space = lm.model.space_
            query = {"objective": objective, "sense": "max" if maximize else "min",
                     "constraints": [list(c) if not isinstance(c, str) else c
                                     for c in constraints],
                     "fixed": dict(res["fixed"]), "round": k, "seed": seed + k,
                     "model": os.path.abspath(models_dir)}
            X = infill_designs(space, res["design"], res["fixed"], INFILL, seed + k)
            try:
                rnd.infill_batch = add_infill(split["dataset"], X, query, workers)
            except ValueError as exc:          # nothing new to learn from: stop here
                rnd.reasons.append(f"no infill: {exc}")
                if on_round is not None:
                    on_round(rnd)
                break
            if on_round is not None:
                on_round(rnd)
            retrain(models_dir)
        elif on_round is not None:
            on_round(rnd)
        if ok:
            break
    return out
