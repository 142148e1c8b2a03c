"""The pipeline's stages: generate -> train -> evaluate -> report, each logged to MLflow.

* ``generate_stage``: ``dataset.generate.generate`` brings the data set to its size.
* train: ``pipelines.jobs.training.train``, as ``hst train`` runs it: the shared held-out
  split (``surrogate.data.split_mask``, written to ``MODELDIR/split.json``), then one
  MLflow run per model: its hyper-parameters, the data set (``mlflow.data``, digest,
  manifest), the fit and the pyfunc model (``tracking.log_pyfunc``).
* evaluate: ``pipelines.jobs.evaluation.evaluate_models``, as ``hst evaluate`` runs it:
  per model, on the held-out high-fidelity designs, R^2, RMSE, MAE, max |error| and RMSE
  over the CTQ's spread for every CTQ; the error against the paper's test data (table 4,
  both speeds: the data set's base design at that pump speed and load pressure);
  prediction time and speed-up over the full model; learning curve; then
  ``pipelines.jobs.mlflow_log.log_evaluation``: parity plot and residual histogram, the
  model registered and the alias rule applied (``pipelines.tracking.registry.register``).
* ``report_stage``: a fresh spot check (the full model at K new designs inside the space
  and absent from the data set, ``pipelines.jobs.spot``), the full model on table 4, and the
  report (``pipelines.reports.accuracy``), attached to every model's run.

``run_job`` chains them (``hst run``); ``run_planned`` runs the stages a pipeline file
asks for after its generation (``hst pipeline run``); ``report_models`` is ``hst report``. Both skip the work when the data
set has not changed since the last completed run (``config.STATE_FILE``). The job's
configuration is ``pipelines.jobs.config``; the MLflow side ``pipelines.jobs.mlflow_log``.

mlflow is imported inside ``run_job``: importing it takes seconds, and ``hst`` loads
this module's callers at start-up.
"""
from __future__ import annotations

import json
import logging
import os
import time
import warnings
from pathlib import Path

from dataset import store
from dataset.generate import generate as _generate, project_boundary
from dataset.space import DesignSpace

from pipelines.reports import accuracy as report
from pipelines.reports import history
from pipelines.tracking import store as tracking
from pipelines.jobs.config import STATE_FILE, JobConfig, ReportConfig, read_state
from pipelines.jobs.evaluation import (Data, Evaluation, Trained, evaluate_models, load_data,
                                       load_split_data, load_trained)
from pipelines.jobs.spot import spot_check
from pipelines.jobs.training import train
from pipelines.jobs.mlflow_log import (attach_runs, log_evaluation, log_generation, log_report,
                                    registry_status)

log = logging.getLogger("pipelines.jobs.stages")


# --- generate ------------------------------------------------------------------------------
def generate_stage(cfg: JobConfig, tracker=None, parent_run_id: str | None = None) -> dict:
    """Bring the data set to ``cfg.n_designs`` designs in all, its boundary test set among
    them (a no-op when it has them)."""
    space = DesignSpace.load(cfg.space) if cfg.space else None
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
        r = _generate(cfg.dataset_dir, cfg.n_designs, space=space, seed=cfg.seed,
                      batch_size=cfg.batch_size, scheduler=cfg.scheduler,
                      n_workers=cfg.workers, progress=cfg.progress,
                      **project_boundary(cfg.dataset_dir, cfg.boundary_share,
                                         cfg.boundary_test))
    m = store.read_manifest(cfg.dataset_dir)
    did = {"dir": str(cfg.dataset_dir), "n_designs": m.get("n_designs", 0),
           "n_ok": m.get("n_ok", 0), "n_failed": m.get("n_failed", 0),
           "evaluated": r.evaluated, "failed": r.failed, "batches": r.batches,
           "wall_s": r.wall_s}
    if tracker is not None:
        log_generation(tracker, did, m, parent_run_id)
    return did


# --- report ------------------------------------------------------------------------------
def report_stage(cfg: ReportConfig, ev: Evaluation, trained: dict[str, Trained], tracker=None,
                 parent_run_id: str | None = None, data: Data | None = None) -> dict:
    """Spot check, full model on table 4, the report; attached to the model runs (and
    to a report run with ``data`` as its input)."""
    manifest = store.read_manifest(cfg.dataset_dir)
    ev.spot, ev.full_table4 = spot_check(cfg.dataset_dir, manifest, {
        n: t.model for n, t in trained.items()}, cfg.spot_check, cfg.spot_seed,
        cfg.workers, cfg.scheduler)
    ev.batches = manifest.get("batches", [])
    ev.history = ev.history or history.read(cfg.models_dir)
    paths = report.write_report(ev, cfg.report_dir)
    if tracker is not None:
        log_report(tracker, ev, paths, parent_run_id, data)
    return paths


def report_models(cfg: ReportConfig, tracker=None) -> dict:
    """``hst report``: score every model of ``cfg.models_dir`` on the held-out designs of
    its split (``evaluation.load_split_data``; with ``cfg.repeat`` their R^2 ceilings),
    then the spot check and the report (``report_stage``) into ``cfg.report_dir``. With a
    ``tracker``, each model's run (``tracking.json``) gives its fit time, registry version
    and champion flag, and gets the report."""
    data = load_split_data(cfg.dataset_dir, cfg.models_dir)
    trained = load_trained(cfg.models_dir)
    if tracker is not None:
        attach_runs(tracker, trained, cfg.models_dir)
    ev = evaluate_models(trained, data, repeat=cfg.repeat)
    if tracker is not None:
        registry_status(tracker, ev)
    return report_stage(cfg, ev, trained, tracker, data=data)


# --- the whole job ---------------------------------------------------------------------------
def up_to_date(state: dict, data: Data, cfg: JobConfig, tracker,
               with_report: bool = True) -> bool:
    """The last completed run used this data set and configuration, its model directory is
    whole, and its report and model runs are still there."""
    from pipelines.tracking.model_dir import check_complete
    if not state or state.get("dataset_digest") != data.digest or \
            state.get("config") != cfg.key() or state.get("tracking_uri") != tracker.uri:
        return False
    try:
        check_complete(cfg.models_dir)
    except ValueError:            # incomplete, mixed, or from before manifests: train
        return False
    html = state.get("report", {}).get("html")
    if html is not None and not Path(html).is_file():
        return False
    if with_report and html is None:
        return False
    try:
        return all(tracker.client.get_run(rid) for rid in state.get("runs", {}).values())
    except Exception:  # noqa: BLE001 - a run deleted from the store
        return False


def run_job(cfg: JobConfig, state_path: Path, force: bool = False,
            run_name: str = "hst run", generate: bool = True, with_report: bool = True) -> dict:
    """generate -> train -> evaluate -> report, under one parent MLflow run."""
    import mlflow
    tracker = tracking.setup(cfg.tracking_uri)
    t0 = time.perf_counter()
    gen = None
    if generate:
        log.info("generate: data set %s to %d designs", cfg.dataset_dir, cfg.n_designs)
        gen = generate_stage(cfg)
    data = load_data(cfg.dataset_dir, cfg.test_fraction, cfg.split_seed, cfg.require_settled)
    state = read_state(state_path)
    if not force and up_to_date(state, data, cfg, tracker, with_report):
        log.info("up to date: data set %s (digest %s) is the one of the last run",
                 cfg.dataset_dir, data.digest)
        return {**state, "skipped": True, "tracker": tracker, "generate": gen,
                "wall_s": time.perf_counter() - t0}
    with tracker.run(tracking.run_name(run_name, tracking.dataset_name(cfg.dataset_dir)),
                     "pipeline") as parent:
        pid = parent.info.run_id
        tracking.log_dataset(data.ds, None, "dataset")
        mlflow.log_params({"dataset.path": os.path.abspath(cfg.dataset_dir),
                           "n_designs": cfg.n_designs, "models": ",".join(cfg.models),
                           "spot_check": cfg.spot_check, "config": cfg.key()})
        if gen is not None:
            log_generation(tracker, gen, store.read_manifest(cfg.dataset_dir), pid, data)
        t1 = time.perf_counter()
        trained = train(cfg.train_config(), data, tracker, pid)
        t2 = time.perf_counter()
        ev = evaluate_models(trained, data, cfg.learning_curve)
        log_evaluation(tracker, ev, data, register=True, plots_dir=cfg.report_dir / "plots")
        history.append(cfg.models_dir, history.record(ev, store.read_manifest(cfg.dataset_dir)))
        t3 = time.perf_counter()
        paths = report_stage(cfg.report_config(), ev, trained, tracker, pid, data) \
            if with_report else {}
        t4 = time.perf_counter()
        mlflow.log_metrics({"train_s": t2 - t1, "evaluate_s": t3 - t2, "report_s": t4 - t3,
                            "generate_s": gen["wall_s"] if gen else 0.0})
    state = {"dataset": str(cfg.dataset_dir), "dataset_digest": data.digest,
             "config": cfg.key(), "tracking_uri": tracker.uri, "parent_run": pid,
             "runs": {n: t.run_id for n, t in trained.items()},
             "versions": {n: i.get("version") for n, i in ev.models.items()},
             "champion": [n for n, i in ev.models.items() if i.get("champion")],
             "report": {k: str(v) for k, v in paths.items()}, "with_report": with_report,
             "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
    Path(state_path).parent.mkdir(parents=True, exist_ok=True)
    Path(state_path).write_text(json.dumps(state, indent=1))
    return {**state, "skipped": False, "tracker": tracker, "generate": gen, "evaluation": ev,
            "wall_s": time.perf_counter() - t0}


def run_planned(cfg: JobConfig, planned: list[str], workers=None, scheduler=None) -> dict:
    """The stages after generation that a pipeline file asks for: train and evaluate (a
    trained model is always scored and registered), and the report when ``[report]`` is
    there. Skipped when the data set has not changed since the last completed run."""
    if not planned:
        return {"skipped": True, "stages": []}
    cfg.workers = workers or cfg.workers
    cfg.scheduler = scheduler
    did = run_job(cfg, cfg.models_dir / STATE_FILE, run_name="hst pipeline run",
                  generate=False, with_report="report" in planned)
    return {k: v for k, v in did.items() if k not in ("tracker", "evaluation", "generate")}
