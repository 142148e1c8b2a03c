"""The adaptive rule wired to a surrogate: ``hst dataset generate --adaptive REF`` and the
pipeline's ``sampling = "adaptive"``.

``adaptive_planner`` loads a model (a saved model directory or a registry reference such
as ``champion``), checks it was trained on this data set's design space and gives
uncertainty, and returns the planner ``dataset.generate.generate`` calls for each new
batch: space-filling until the data set holds ``space_filling`` designs, then
``dataset.adaptive.plan_adaptive_batch`` on the model's standard deviations.
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from dataset import store
from dataset.adaptive import CANDIDATES, plan_adaptive_batch
from dataset.generate import lhs_planner
from highfid.specs import ParameterError
from surrogate.data import CTQS

from pipelines.tracking import registry as model_registry
from pipelines.tracking import store as tracking

log = logging.getLogger("hst.adaptive")


def load_reference_model(ref: str, tracking_uri: str | None = None):
    """(model, info) of ``ref``: a model directory, or a registry reference."""
    tracker = None if os.path.isdir(ref) else tracking.setup(tracking_uri)
    return model_registry.load_surrogate(ref, tracker)


def check_model(model, info: dict, manifest: dict, ref: str) -> None:
    """The model must take this data set's design parameters and give uncertainty."""
    iv = getattr(model, "interval_", None)
    if not model.supports_std or (iv is not None and iv.get("kind") == "constant"):
        # a calibrated constant (the reduced model's conformal band) is one number per
        # class of design: it says nothing about where the model is unsure
        raise ParameterError("adaptive", f"{ref}: model {model.name!r} gives no uncertainty "
                             "of its own (at most a calibrated constant band); use a model "
                             "that does (gp, mlp or hybrid)")
    names = [p["name"] for p in manifest["space"]]
    if list(model.space_.names) != names:
        raise ParameterError("adaptive", f"{ref}: the model takes {list(model.space_.names)}, "
                             f"the data set's design parameters are {names}")
    theirs = (info.get("manifest") or {}).get("space_hash")
    if theirs is not None and theirs != manifest["space_hash"]:
        raise ParameterError("adaptive", f"{ref}: the model was trained on design space "
                             f"{theirs}, the data set's is {manifest['space_hash']}")


def model_record(model, info: dict, ref: str) -> dict:
    """What a batch record keeps of the model that chose it."""
    return {"ref": ref, "name": model.name, "version": info.get("version"),
            "run_id": info.get("run_id"), "uri": info.get("uri") or info.get("dir")}


def uncertainty_of(model):
    """``X -> (n, k)``: the model's predictive standard deviation of each CTQ."""
    def sd(X):
        P = model.predict(X, return_std=True)
        return np.column_stack([P[f"{c}_std"].to_numpy(float) for c in CTQS])
    return sd


def adaptive_planner(directory, ref: str, tracking_uri: str | None = None,
                     n_candidates: int = CANDIDATES, space_filling: int = 0, model=None,
                     info: dict | None = None, manifest: dict | None = None):
    """The planner of ``generate(planner=...)`` for data set ``directory``: LHS below
    ``space_filling`` designs, the adaptive rule on model ``ref`` above. The model is
    loaded now (a bad reference fails before any work) unless ``model`` is given, and
    checked against ``manifest`` now when it is given (else at its first batch)."""
    directory = Path(directory)
    if model is None:
        model, info = load_reference_model(ref, tracking_uri)
    info = info or {}
    record = model_record(model, info, ref)
    checked = []
    if manifest is not None:
        check_model(model, info, manifest, ref)
        checked.append(True)

    def planner(space, m, k, n, values, ids):
        if values is None or len(values) < max(space_filling, 2):
            return lhs_planner(space, m, k, n, values, ids)
        if not checked:
            check_model(model, info, m, ref)
            checked.append(True)
        labels = store.load_dataset(directory, columns=list(CTQS))[list(CTQS)].to_numpy(float)
        plan = plan_adaptive_batch(space, m["seed"], k, n, values, ids, labels,
                                   uncertainty_of(model), record, n_candidates,
                                   boundary_share=float((m.get("boundary") or {})
                                                        .get("train_share", 0.0)))
        log.info("batch %05d: adaptive on %s (version %s): mean score %.3g of the chosen, "
                 "%.3g of the candidates", k, record["name"], record["version"],
                 plan.rule["score_chosen_mean"], plan.rule["score_candidates_mean"])
        return plan

    return planner
