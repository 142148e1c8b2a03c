"""MLflow logging of the stages: the generation, each model's run (its parameters, data
sets, fit and pyfunc model), the evaluation (metrics, plots, learning curve, then the
registry and the champion rule), the report; and the hooks of ``hst train`` and ``hst
evaluate`` (``log_training``, ``attach_runs``). Each takes the job's typed objects
(``pipelines.jobs.config``), never the command line's arguments.

mlflow is imported inside the functions: importing it takes seconds, and the commands
load this module before they know whether tracking is on."""
from __future__ import annotations

import contextlib
import logging
import os
import time
from pathlib import Path

import numpy as np

from surrogate.metrics import score_frame

from pipelines.jobs.config import SplitConfig
from pipelines.jobs.evaluation import (Data, Evaluation, Trained, champion_score, mean_nrmse,
                                       rom_fit_report)
from pipelines.tracking.model_dir import read_tracking_file, write_tracking_file
from pipelines.reports import accuracy as report
from pipelines.tracking import registry as model_registry
from pipelines.tracking import store as tracking

log = logging.getLogger("pipelines.jobs.mlflow_log")


def log_generation(tracker, did: dict, manifest: dict, parent_run_id: str | None,
                   data: Data | None = None) -> None:
    """The generation's run: where and how the data set was drawn, how many designs were
    evaluated and failed; ``data``, the data set it made, as its input."""
    import mlflow
    name = tracking.run_name("generate", tracking.dataset_name(did["dir"]))
    with tracker.run(name, "generate", parent_run_id):
        if data is not None:
            tracking.log_dataset(data.ds, None, "generated")
        mlflow.log_params({"dataset.path": os.path.abspath(did["dir"]),
                           "dataset.seed": manifest.get("seed"),
                           "dataset.space_hash": manifest.get("space_hash"),
                           "dataset.batch_size": manifest.get("batch_size")})
        mlflow.log_metrics({"n_designs": did["n_designs"], "n_ok": did["n_ok"],
                            "n_failed": did["n_failed"], "evaluated": did["evaluated"],
                            "evaluated_failed": did["failed"], "wall_s": did["wall_s"]})
        mlflow.log_dict(manifest, tracking.MANIFEST_ARTIFACT)


def model_run_name(name: str, data: Data) -> str:
    """A model run's name: the model and its data set (``rom on dataset``)."""
    return tracking.run_name(name, tracking.dataset_name(data.ds.path))


def log_model_run(tracker, t: Trained, split: SplitConfig, data: Data,
                  parent_run_id: str | None = None) -> None:
    """One model's run: its parameters, the split, the data sets it learnt and is scored
    on, the fit and the pyfunc model (``t.run_id`` and ``t.model_uri`` are set)."""
    import mlflow
    d = data.describe()
    with tracker.run(model_run_name(t.name, data), "model", parent_run_id,
                     tags={tracking.TAG_MODEL: t.name}):
        mlflow.log_params({"model": t.name, "split.test_fraction": split.test_fraction,
                           "split.seed": split.split_seed, "n_train": d["n_train"],
                           "n_heldout": d["n_heldout"], "dataset.path": d["path"],
                           "dataset.digest": d["digest"], "dataset.space_hash": d["space_hash"],
                           "dataset.seed": d["seed"], "dataset.git_commit": d["git_commit"],
                           "dataset.n_rows": d["n_rows"], "dataset.n_usable": d["n_usable"]})
        log_dataset_inputs(data)
        log_trained(t, data)


def log_dataset_inputs(data: Data) -> None:
    """The data set, its training designs and its held-out designs as inputs of the
    active run (the runs table's Dataset column)."""
    ds_name = tracking.dataset_name(data.ds.path)
    tracking.log_dataset(data.ds, data.manifest, "dataset", name=ds_name)
    tracking.log_dataset(data.train, data.manifest, "training", name=f"{ds_name}-train")
    tracking.log_dataset(data.test, None, "heldout", name=f"{ds_name}-heldout")


def rom_coefficient_metrics(report: dict | None) -> dict[str, float]:
    """MLflow metrics of a reduced model's fit: rom.<k>, rom.<k>.ci95_lo / _hi, at_bound."""
    out = {}
    for rep in (report or {}).values():
        for k, v in rep["coefficients"].items():
            out[f"rom.{k}"] = float(v)
            lo, hi = rep.get("ci95", {}).get(k, (float("nan"), float("nan")))
            out[f"rom.{k}.ci95_lo"], out[f"rom.{k}.ci95_hi"] = float(lo), float(hi)
            out[f"rom.{k}.at_bound"] = float(k in rep.get("at_bound", []))
    return {k: v for k, v in out.items() if np.isfinite(v)}


def log_trained(t: Trained, data: Data) -> None:
    """Hyper-parameters, fit time, the reduced model's coefficients and the pyfunc model
    into the active run."""
    import mlflow
    mlflow.log_params({"class": type(t.model).__name__,
                       **tracking.flat_params("hp.", t.model.get_params())})
    mlflow.log_metric("fit_s", t.fit_s)
    coefs = rom_coefficient_metrics(rom_fit_report(t.model))
    if coefs:
        mlflow.log_metrics(coefs)
    info = tracking.log_pyfunc(t.model, t.dir, data.test.X.iloc[:2])
    t.run_id = mlflow.active_run().info.run_id
    t.model_uri = info.model_uri


# --- evaluate ------------------------------------------------------------------------------
def model_metrics(ev: Evaluation, name: str) -> dict[str, float]:
    """The MLflow metrics of one model's run (the headline ones, ``R2_heldout.<ctq>``
    and ``Table4_max_error_pct``, listed first by the UI)."""
    out: dict[str, float] = {}
    mt = ev.metrics[ev.metrics.model == name]
    for _, r in mt.iterrows():
        out[tracking.R2_METRIC.format(ctq=r.ctq)] = float(r["r2"])
        for k in ("r2", "rmse", "mae", "max_error", "nrmse", "coverage95"):
            if k in r:
                out[f"heldout.{r.ctq}.{k}"] = float(r[k])
    bt = (ev.boundary_metrics[ev.boundary_metrics.model == name]
          if ev.boundary_metrics is not None else None)
    if bt is not None:
        for _, r in bt.iterrows():
            out[f"R2_boundary.{r.ctq}"] = float(r["r2"])
            for k in ("r2", "rmse", "mae", "max_error", "nrmse", "coverage95"):
                out[f"boundary.{r.ctq}.{k}"] = float(r[k])
        out["boundary.mean_nrmse"] = mean_nrmse(bt)
    out["heldout.mean_nrmse_interior"] = mean_nrmse(mt)
    out[tracking.SCORE] = champion_score(mt, bt)
    out["heldout.mean_r2"] = float(mt["r2"].mean())
    for _, r in ev.table4[ev.table4.model == name].iterrows():
        tag = f"table4.{int(r.pump_speed_rpm)}rpm"
        out[f"{tag}.fn_psi"] = float(r.fn_psi)
        out[f"{tag}.rn_psi"] = float(r.rn_psi)
        out[f"{tag}.fn_error_pct"] = float(r.fn_error_pct)
        out[f"{tag}.rn_error_pct"] = float(r.rn_error_pct)
        out[f"{tag}.extrapolated"] = float(r.extrapolated)
    t4 = ev.table4[ev.table4.model == name]
    if len(t4):
        out[tracking.TABLE4_METRIC] = float(
            np.max(np.abs(t4[["fn_error_pct", "rn_error_pct"]].to_numpy())))
    tm = ev.timing[ev.timing.model == name].iloc[0]
    for k in ("fit_s", "predict_us_per_design", "predict_ms_one_design",
              "full_model_s_per_design", "speedup"):
        if tm[k] is not None and np.isfinite(tm[k]):
            out[k] = float(tm[k])
    return {k: v for k, v in out.items() if np.isfinite(v)}

NOT_REGISTRABLE = ("its data set has no generator manifest (format hst-dataset: space "
                   "hash, seed, base design, solver settings, commit)")


def registrable(manifest: dict) -> bool:
    """Only models of generated data sets enter the registry: its users (the report,
    ``hst optimize``'s full-model check) need the base design and solver settings the
    manifest pins, and the champion must be traceable to its data."""
    return manifest.get("format") == "hst-dataset" and "base_params" in manifest \
        and "space_hash" in manifest


def _registered_version(client, run_id: str) -> str | None:
    """The registry version ``run_id``'s model was registered as (its tag), if that
    version still exists."""
    v = client.get_run(run_id).data.tags.get("hst.registered_version")
    if not v:
        return None
    try:
        client.get_model_version(tracking.REGISTERED_MODEL, v)
    except Exception:  # noqa: BLE001 - deleted by hand: register again
        return None
    return v


def log_evaluation(tracker, ev: Evaluation, data: Data, register: bool = True,
                   plots_dir: Path | None = None) -> None:
    """Metrics, plots and learning curve into every model's run; register the models
    and apply the champion rule."""
    from mlflow.entities import Metric
    client = tracker.client
    now = int(time.time() * 1000)
    test = data.test
    plots_dir = Path(plots_dir or (Path(ev.models[next(iter(ev.models))]["dir"]).parent
                                   / "plots"))
    plots_dir.mkdir(parents=True, exist_ok=True)
    for name, info in ev.models.items():
        run_id = info["run_id"]
        if run_id is None:
            continue
        metrics = [Metric(k, v, now, 0) for k, v in model_metrics(ev, name).items()]
        lc = ev.learning[ev.learning.model == name]
        for _, r in lc.iterrows():     # step: training designs; boundary rows named so
            key = "learning_curve" + ("" if r.set == "interior" else f".{r.set}")
            metrics.append(Metric(f"{key}.{r.ctq}.rmse", float(r.rmse), now, int(r.n_train)))
            if np.isfinite(r.r2):
                metrics.append(Metric(f"{key}.{r.ctq}.r2", float(r.r2), now, int(r.n_train)))
        for i in range(0, len(metrics), 500):
            client.log_batch(run_id, metrics=metrics[i:i + 500])
        for path in report.model_plots(ev, name, plots_dir):
            client.log_artifact(run_id, str(path), "plots")
        if register and info.get("model_uri") and not registrable(data.manifest):
            client.set_tag(run_id, "hst.registered", "no: " + NOT_REGISTRABLE)
            log.info("registry: %s not registered: %s", name, NOT_REGISTRABLE)
            info.update(decision=f"not registered: {NOT_REGISTRABLE}")
        elif register and info.get("model_uri") and (done := _registered_version(client,
                                                                               run_id)):
            # this run's model is in the registry already (an earlier evaluate, perhaps
            # one the store failed in after it): no second version of the same model
            info.update(version=done, champion=False,
                        decision=f"already registered as version {done}")
        elif register and info.get("model_uri"):
            bm = ev.boundary_metrics
            score = champion_score(ev.metrics[ev.metrics.model == name],
                                   None if bm is None else bm[bm.model == name])
            heldout_digest = tracking.digest_of(ev.heldout)
            edge = data.boundary_test

            def rescore(champ, X=test.X, Y=test.Y):
                return champion_score(
                    score_frame("champion", Y, champ.predict(X)),
                    None if edge is None else score_frame("champion", edge.Y,
                                                          champ.predict(edge.X)))

            d = model_registry.register(tracker, info["model_uri"], score, heldout_digest,
                                  rescore=rescore, tags={tracking.TAG_MODEL: name,
                                                         "hst.run_id": run_id})
            info.update(version=d.version, champion=d.promoted, decision=d.describe())
            client.set_tag(run_id, "hst.registered_version", d.version)
    champ = model_registry.champion_version(tracker)
    for info in ev.models.values():
        info["champion"] = champ is not None and info.get("version") == str(champ.version)


# --- report --------------------------------------------------------------------------------
def log_report(tracker, ev: Evaluation, paths: dict, parent_run_id: str | None,
               data: Data | None = None) -> None:
    """The report into every model's run (and its own run, with ``data``'s data set as
    input); spot-check metrics too."""
    import mlflow
    from mlflow.entities import Metric
    client = tracker.client
    now = int(time.time() * 1000)
    rdir = str(paths["dir"])
    for name, info in ev.models.items():
        if not info.get("run_id"):
            continue
        if ev.spot is not None and len(ev.spot.metrics):
            ms = []
            for _, r in ev.spot.metrics[ev.spot.metrics.model == name].iterrows():
                for k in ("rmse", "mae", "max_error", "r2"):
                    if np.isfinite(r[k]):
                        ms.append(Metric(f"spot.{r.ctq}.{k}", float(r[k]), now, 0))
            ms.append(Metric("spot.n_ok", float(len(ev.spot.ok)), now, 0))
            client.log_batch(info["run_id"], metrics=ms)
        client.log_artifacts(info["run_id"], rdir, "report")
    name = tracking.run_name("report", tracking.dataset_name(ev.dataset["path"]))
    with tracker.run(name, "report", parent_run_id):
        if data is not None:
            log_dataset_inputs(data)
        mlflow.log_params({"dataset.path": ev.dataset["path"],
                           "dataset.digest": ev.dataset["digest"],
                           "spot_check.k": 0 if ev.spot is None else len(ev.spot.designs)})
        if ev.spot is not None:
            mlflow.log_metric("spot.n_ok", len(ev.spot.ok))
            mlflow.log_metric("spot.n_failed", len(ev.spot.results) - len(ev.spot.ok))
        if ev.full_table4 is not None:
            for _, r in ev.full_table4.iterrows():
                if np.isfinite(r.fn_error_pct):
                    tag = f"full_model.table4.{int(r.pump_speed_rpm)}rpm"
                    mlflow.log_metrics({f"{tag}.fn_error_pct": float(r.fn_error_pct),
                                        f"{tag}.rn_error_pct": float(r.rn_error_pct)})
        mlflow.log_artifacts(rdir, "report")


# --- the runs of a model directory ------------------------------------------------------
class NotLogged(RuntimeError):
    """Models were saved but (some) not logged to MLflow: ``names`` and why; ``trained``,
    every model of the training (name -> Trained)."""

    def __init__(self, names: list[str], why: str, trained: dict | None = None):
        super().__init__(why)
        self.names = list(names)
        self.why = why
        self.trained = trained or {}


def log_training(tracker, trained: dict[str, Trained], split: SplitConfig, data: Data,
                 models_dir, parent_run_id: str | None = None) -> dict:
    """One MLflow run per trained model (``log_model_run``); the runs go to
    ``MODELDIR/tracking.json`` after each model, so a store that goes away mid-way keeps
    what was logged. Raises ``NotLogged`` with the models not logged when the store fails
    on the way; a later ``hst evaluate`` logs them (``attach_runs``)."""
    runs = read_tracking_file(models_dir)
    names = list(trained)
    for i, (name, t) in enumerate(trained.items()):
        try:
            log_model_run(tracker, t, split, data, parent_run_id)
        except Exception as exc:  # noqa: BLE001 - the store failed: keep what was logged
            raise NotLogged(names[i:], f"the MLflow store {tracker.uri} failed while "
                            f"logging {name} ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0][:160] if str(exc) else ''})",
                            trained) from None
        runs[name] = {"run_id": t.run_id, "model_uri": t.model_uri, "tracking_uri": tracker.uri}
        write_tracking_file(models_dir, runs)
    return runs


def attach_runs(tracker, trained: dict[str, Trained], models_dir, split: SplitConfig | None = None,
                data: Data | None = None) -> None:
    """Give each of ``trained`` its run in this store: the one ``MODELDIR/tracking.json``
    records (its fit time too), else, with ``split`` and ``data``, a new run
    (``log_model_run``: a model ``hst train`` could not log); without them it stays
    without a run."""
    runs = read_tracking_file(models_dir)
    for name, t in trained.items():
        r = runs.get(name, {})
        run = None
        if r.get("run_id") and r.get("tracking_uri", tracker.uri) == tracker.uri:
            with contextlib.suppress(Exception):    # a run deleted from the store
                run = tracker.client.get_run(r["run_id"])
        if run is not None:
            t.run_id, t.model_uri = r["run_id"], r.get("model_uri")
            t.fit_s = run.data.metrics.get("fit_s", t.fit_s)
        elif data is not None and split is not None:
            log_model_run(tracker, t, split, data)
            runs[name] = {"run_id": t.run_id, "model_uri": t.model_uri,
                          "tracking_uri": tracker.uri}
    if data is not None and split is not None:
        write_tracking_file(models_dir, runs)


def registry_status(tracker, ev: Evaluation) -> None:
    """Each model's registry version and champion flag, as the runs' tags say (a report
    of models an earlier evaluation registered)."""
    champ = model_registry.champion_version(tracker)
    for info in ev.models.values():
        if not info.get("run_id"):
            continue
        try:
            mv = tracker.client.get_run(info["run_id"]).data.tags.get("hst.registered_version")
        except Exception:  # noqa: BLE001 - a run deleted from the store
            mv = None
        info.update(version=mv, champion=bool(mv and champ is not None
                                               and str(champ.version) == mv))
