"""The pipeline's stages: generate -> train -> evaluate -> report, each logged to MLflow.

* ``generate_stage``: ``dataset.generate.generate`` brings the data set to its size.
* ``train_stage``: the shared held-out split (``surrogate.data.split_mask``, written to
  ``MODELDIR/split.json`` as ``hst train`` does), then one MLflow run per model: its
  hyper-parameters, the data set (``mlflow.data``, digest, manifest), the fit and the
  pyfunc model (``tracking.log_pyfunc``).
* ``evaluate_stage``: per model, on the held-out high-fidelity designs, R^2, RMSE, MAE,
  max |error| and RMSE over the CTQ's spread for every CTQ; the error against the
  paper's test data (table 4, both speeds: the data set's base design at that pump
  speed and load pressure); prediction time and speed-up over the full model; parity
  plot, residual histogram and learning curve; then the model is registered and the
  alias rule applied (``tracking.register``).
* ``report_stage``: a fresh spot check (the full model at K new designs inside the space
  and absent from the data set, ``spot_check``), the full model on table 4, and the
  report (``pipelines.report``), attached to every model's run.

``run_job`` chains them (``hst run``); ``run_planned`` runs the stages a pipeline file
asks for after its generation (``hst pipeline run``). Both skip the work when the data
set has not changed since the last run that completed (``state.json``).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from surrogate.metrics import score_frame  # noqa: F401  (re-exported: the one scoring)

from .model_dir import (SPLIT_FILE, TRACKING_FILE, read_tracking_file,  # noqa: F401
                        write_tracking_file)

log = logging.getLogger("pipelines.stages")

STATE_FILE = "state.json"
"""``MODELDIR/tracking.json``: per model, the MLflow run, logged model and version."""

FAST_HYPER: dict[str, dict] = {
    "rom": {},
    "mlp": {"n_members": 3, "max_epochs": 1500, "patience": 200},
    "gp": {"n_restarts": 2},
    "hybrid": {"mlp_params": {"n_members": 3, "max_epochs": 1500, "patience": 200}},
}
"""Hyper-parameters of the main job (``hst run``): sized for a small data set on two cores."""


@dataclass
class JobConfig:
    """What the stages do and where they write."""

    dataset_dir: Path
    models_dir: Path
    report_dir: Path
    n_designs: int = 48
    seed: int = 0
    batch_size: int | None = None
    workers: int | None = 2
    scheduler: str | None = None
    space: Path | None = None
    models: tuple[str, ...] = ("rom", "mlp", "gp", "hybrid")
    hyper: dict = field(default_factory=lambda: json.loads(json.dumps(FAST_HYPER)))
    test_fraction: float = 0.2
    split_seed: int = 0
    model_seed: int = 0
    require_settled: bool = False
    learning_curve: tuple[float, ...] = (0.5,)
    spot_check: int = 4
    spot_seed: int | None = None
    tracking_uri: str | None = None
    progress: bool | None = None

    def key(self) -> str:
        """Hash of what decides the models and the report (not where they go)."""
        d = {k: v for k, v in asdict(self).items()
             if k not in ("dataset_dir", "models_dir", "report_dir", "workers", "scheduler",
                          "progress", "tracking_uri", "n_designs", "batch_size", "space")}
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


# --- small helpers ---------------------------------------------------------------------------
def ctqs() -> tuple[str, ...]:
    from surrogate.data import CTQS
    return CTQS


def mean_nrmse(table: pd.DataFrame) -> float:
    """The champion score (``tracking.SCORE``): mean of ``nrmse`` over the CTQs."""
    return float(table["nrmse"].mean())


def git_info() -> dict:
    from dataset.generate import provenance
    return provenance()


# --- data ----------------------------------------------------------------------------------
@dataclass
class Data:
    """A loaded data set, its manifest and the shared split."""

    ds: object                   # surrogate.data.Dataset (usable rows)
    manifest: dict
    test_mask: np.ndarray
    digest: str

    @property
    def train(self):
        return self.ds.subset(~self.test_mask)

    @property
    def test(self):
        return self.ds.subset(self.test_mask)

    def describe(self) -> dict:
        m = self.manifest
        return {"path": os.path.abspath(self.ds.path), "digest": self.digest,
                "n_rows": int(self.ds.n_rows), "n_usable": int(len(self.ds.X)),
                "n_failed": int(self.ds.n_failed), "n_train": int((~self.test_mask).sum()),
                "n_heldout": int(self.test_mask.sum()), "space_name": m.get("space_name"),
                "space_hash": m.get("space_hash"), "seed": m.get("seed"),
                "n_parameters": len(self.ds.space.names),
                "git_commit": m.get("git_commit"), "git_dirty": m.get("git_dirty"),
                "created": m.get("created"), "updated": m.get("updated"),
                "full_model_s_per_design": self.full_model_s()}

    def full_model_s(self) -> float | None:
        w = self.ds.wall_s
        return None if w is None or not len(w) else float(w.mean())


def load_data(dataset_dir, test_fraction: float = 0.2, split_seed: int = 0,
              require_settled: bool = False) -> Data:
    from surrogate.data import load_dataset, read_manifest, split_mask
    from . import tracking
    ds = load_dataset(str(dataset_dir), require_settled=require_settled)
    mask = split_mask(ds.sample_id, test_fraction, split_seed)
    return Data(ds, read_manifest(str(dataset_dir)), mask,
                tracking.digest_of(tracking.dataset_frame(ds)))


def base_params(manifest: dict) -> dict:
    """The data set's base design (pinned in its manifest; the nominal one otherwise)."""
    import highfid
    return dict(manifest.get("base_params") or highfid.Params.nominal().to_dict())


def write_split(data: Data, models_dir: Path, cfg: JobConfig) -> dict:
    """``MODELDIR/split.json`` in the layout of ``hst train`` (read by ``hst evaluate``)."""
    ds = data.ds
    split = {"dataset": os.path.abspath(ds.path), "test_fraction": cfg.test_fraction,
             "split_seed": cfg.split_seed, "require_settled": cfg.require_settled,
             "n_usable": len(ds.X), "n_rows": ds.n_rows, "n_dropped": ds.n_failed,
             "n_train": int((~data.test_mask).sum()), "n_test": int(data.test_mask.sum()),
             "test_ids": sorted(ds.sample_id[data.test_mask].tolist())}
    models_dir.mkdir(parents=True, exist_ok=True)
    (models_dir / SPLIT_FILE).write_text(json.dumps(split, indent=1))
    return split


# --- generate ------------------------------------------------------------------------------
def generate_stage(cfg: JobConfig, tracker=None, parent_run_id: str | None = None) -> dict:
    """Bring the data set to ``cfg.n_designs`` designs (a no-op when it has them)."""
    from dataset.generate import generate as _generate
    from dataset.space import DesignSpace
    space = DesignSpace.load(cfg.space) if cfg.space else None
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
        r = _generate(cfg.dataset_dir, cfg.n_designs, space=space, seed=cfg.seed,
                      batch_size=cfg.batch_size, scheduler=cfg.scheduler,
                      n_workers=cfg.workers, progress=cfg.progress)
    from dataset.store import read_manifest
    m = read_manifest(cfg.dataset_dir)
    did = {"dir": str(cfg.dataset_dir), "n_designs": m.get("n_designs", 0),
           "n_ok": m.get("n_ok", 0), "n_failed": m.get("n_failed", 0),
           "evaluated": r.evaluated, "failed": r.failed, "batches": r.batches,
           "wall_s": r.wall_s}
    if tracker is not None:
        log_generation(tracker, did, m, parent_run_id)
    return did


def log_generation(tracker, did: dict, manifest: dict, parent_run_id: str | None) -> None:
    import mlflow
    from . import tracking
    with tracker.run("generate", "generate", parent_run_id):
        mlflow.log_params({"dataset.path": os.path.abspath(did["dir"]),
                           "dataset.seed": manifest.get("seed"),
                           "dataset.space_hash": manifest.get("space_hash"),
                           "dataset.batch_size": manifest.get("batch_size")})
        mlflow.log_metrics({"n_designs": did["n_designs"], "n_ok": did["n_ok"],
                            "n_failed": did["n_failed"], "evaluated": did["evaluated"],
                            "evaluated_failed": did["failed"], "wall_s": did["wall_s"]})
        mlflow.log_dict(manifest, tracking.MANIFEST_ARTIFACT)


# --- train ---------------------------------------------------------------------------------
@dataclass
class Trained:
    name: str
    model: object
    fit_s: float
    dir: str
    run_id: str | None = None
    model_uri: str | None = None


def fit_model(name: str, hyper: dict, seed: int, X, Y, space):
    from surrogate.registry import make_model
    params = dict(hyper or {})
    if name != "rom":
        params.setdefault("random_state", seed)
    model = make_model(name, **params)
    t0 = time.perf_counter()
    model.fit(X, Y, space=space)
    return model, time.perf_counter() - t0


def train_stage(cfg: JobConfig, data: Data, tracker=None,
                parent_run_id: str | None = None) -> dict[str, Trained]:
    """Fit every model of ``cfg.models`` on the training designs; one run per model."""
    write_split(data, cfg.models_dir, cfg)
    out: dict[str, Trained] = {}
    train = data.train
    for name in cfg.models:
        log.info("train: %s on %d designs", name, len(train.X))
        with (tracker.run(f"model:{name}", "model", parent_run_id,
                          tags=_model_tags(name)) if tracker else contextlib.nullcontext()) as r:
            if tracker is not None:
                _log_training_inputs(name, cfg, data)
            model, fit_s = fit_model(name, cfg.hyper.get(name, {}), cfg.model_seed,
                                     train.X, train.Y, data.ds.space)
            mdir = str(cfg.models_dir / name)
            model.save(mdir)
            t = Trained(name, model, fit_s, mdir)
            if tracker is not None:
                log_trained(t, data)
            out[name] = t
        log.info("train: %s fitted in %.1f s", name, fit_s)
    if tracker is not None:
        write_tracking_file(cfg.models_dir, {n: {"run_id": t.run_id, "model_uri": t.model_uri,
                                                 "tracking_uri": tracker.uri}
                                             for n, t in out.items()})
    return out


def _model_tags(name: str) -> dict:
    from . import tracking
    return {tracking.TAG_MODEL: name}


def _log_training_inputs(name: str, cfg_or_split, data: Data) -> None:
    """Parameters and data sets of the active model run."""
    import mlflow
    from . import tracking
    d = data.describe()
    test_fraction = getattr(cfg_or_split, "test_fraction", None)
    split_seed = getattr(cfg_or_split, "split_seed", None)
    mlflow.log_params({"model": name, "split.test_fraction": test_fraction,
                       "split.seed": split_seed, "n_train": d["n_train"],
                       "n_heldout": d["n_heldout"], "dataset.path": d["path"],
                       "dataset.digest": d["digest"], "dataset.space_hash": d["space_hash"],
                       "dataset.seed": d["seed"], "dataset.git_commit": d["git_commit"],
                       "dataset.n_rows": d["n_rows"], "dataset.n_usable": d["n_usable"]})
    tracking.log_dataset(data.ds, data.manifest, "dataset",
                         name=f"{os.path.basename(os.path.normpath(data.ds.path))}")
    tracking.log_dataset(data.train, data.manifest, "training",
                         name=f"{os.path.basename(os.path.normpath(data.ds.path))}-train")
    tracking.log_dataset(data.test, None, "heldout",
                         name=f"{os.path.basename(os.path.normpath(data.ds.path))}-heldout")


def rom_fit_report(model) -> dict | None:
    """The fitted coefficients of a reduced model (itself, or the prior of a hybrid):
    group -> {coefficients, stderr, ci95, at_bound, ...}; None for other models."""
    rom = model if getattr(model, "name", "") == "rom" else getattr(model, "rom_", None)
    return getattr(rom, "fit_report_", None) if rom is not None else None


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
    from . import tracking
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
@dataclass
class Evaluation:
    """Everything the report shows, computed once."""

    dataset: dict
    heldout: pd.DataFrame                      # sample_id, X, Y of the held-out designs
    predictions: dict[str, pd.DataFrame]       # model -> held-out predictions
    metrics: pd.DataFrame                      # model, ctq, n, r2, rmse, mae, max_error, nrmse
    table4: pd.DataFrame                       # model rows on the paper's test data
    timing: pd.DataFrame                       # model, fit_s, predict_us_per_design, ...
    learning: pd.DataFrame                     # model, n_train, ctq, r2, rmse
    models: dict[str, dict] = field(default_factory=dict)   # model -> run, version, params
    spot: "SpotCheck | None" = None
    full_table4: pd.DataFrame | None = None    # the full model on the paper's test data
    commit: dict = field(default_factory=dict)


def table4_designs(space_names, manifest: dict) -> tuple[list, pd.DataFrame]:
    """(test cases, designs): the data set's base design at each table-4 pump speed and
    load pressure, in the model's design parameters."""
    from highfid.calibration import load_tests
    base = base_params(manifest)
    tests = load_tests()
    rows = []
    for tc in tests:
        d = {n: float(base[n]) for n in space_names}
        d["pump_speed_rpm"], d["load_pressure_psi"] = tc.pump_speed_rpm, tc.load_pressure_psi
        rows.append(d)
    return tests, pd.DataFrame(rows, columns=list(space_names))


def table4_rows(label: str, tests, fn, rn, outside=None) -> list[dict]:
    """Rows of the test-data table; ``outside[i]`` lists the design parameters of case
    ``i`` that lie outside the model's trained space (extrapolated when not empty)."""
    rows = []
    for i, tc in enumerate(tests):
        f, r = float(fn[i]), float(rn[i])
        rows.append({"model": label, "case": tc.case, "pump_speed_rpm": tc.pump_speed_rpm,
                     "load_pressure_psi": tc.load_pressure_psi, "test_avg_psi": tc.test_avg_psi,
                     "fn_psi": f, "rn_psi": r,
                     "fn_error_pct": 100.0 * (f / tc.test_avg_psi - 1.0),
                     "rn_error_pct": 100.0 * (r / tc.test_avg_psi - 1.0),
                     "extrapolated": bool(outside[i]) if outside is not None else False,
                     "outside": ", ".join(outside[i]) if outside is not None else ""})
    return rows


def surrogate_table4(name: str, model, manifest: dict) -> list[dict]:
    """A model's neutral pressures at the table-4 designs (extrapolating where a pump
    speed lies outside the trained space, flagged)."""
    space = model.space_
    tests, X = table4_designs(space.names, manifest)
    P = model.predict(X, extrapolate=True)
    mask = space.outside(X[space.names].to_numpy())
    outside = [[n for n, o in zip(space.names, row) if o] for row in mask]
    return table4_rows(name, tests, P["neutral_pressure_fn_psi"], P["neutral_pressure_rn_psi"],
                       outside)


def timing_of(model, space, n: int = 1024, seed: int = 0, repeats: int = 3) -> dict:
    """Prediction time (``surrogate.metrics.predict_time``): per design in a batch of
    ``n`` designs spread over the space, and the latency of one design."""
    from surrogate.metrics import predict_time
    per_design, one = predict_time(model, uniform_designs(space, n, seed), repeats)
    return {"predict_us_per_design": per_design * 1e6, "predict_ms_one_design": one * 1e3}


def uniform_designs(space, n: int, seed: int = 0) -> pd.DataFrame:
    """``n`` random designs inside a model's space (``surrogate.data.InputSpace``),
    uniform on each dimension's scale."""
    u = np.random.default_rng(seed).random((n, len(space.dims)))
    return pd.DataFrame(space.from_unit(u), columns=space.names)


def learning_curve(name: str, model, data: Data, fractions) -> pd.DataFrame:
    """Held-out error of the model refitted (same hyper-parameters) on nested subsets of
    the training designs (the first k in a second hash order), and of the model itself."""
    from surrogate.data import hash_order
    train, test = data.train, data.test
    order = hash_order(train.sample_id, seed=1)
    rows = []
    for frac in sorted(f for f in fractions if 0 < f < 1):
        k = max(int(round(frac * len(order))), 3)
        if k >= len(order):
            continue
        sub = train.subset(np.isin(np.arange(len(order)), order[:k]))
        params = model.get_params()
        from surrogate.registry import make_model
        m = make_model(name, **params).fit(sub.X, sub.Y, space=data.ds.space)
        t = score_frame(name, test.Y, m.predict(test.X))
        t["n_train"] = k
        rows.append(t)
    t = score_frame(name, test.Y, model.predict(test.X))
    t["n_train"] = len(train.X)
    rows.append(t)
    return pd.concat(rows, ignore_index=True)[["model", "n_train", "ctq", "r2", "rmse"]]


def evaluate_models(trained: dict[str, Trained], data: Data,
                    fractions=()) -> Evaluation:
    """Held-out metrics, table-4 errors, timings and learning curves of every model."""
    test = data.test
    heldout = pd.concat([test.sample_id.rename("sample_id"), test.X, test.Y], axis=1)
    preds, metrics, t4, timing, learning = {}, [], [], [], []
    full_s = data.full_model_s()
    for name, t in trained.items():
        m = t.model
        P = m.predict(test.X, return_std=m.supports_std)
        preds[name] = P
        metrics.append(score_frame(name, test.Y, P))
        t4 += surrogate_table4(name, m, data.manifest)
        tm = timing_of(m, m.space_)
        tm.update(model=name, fit_s=t.fit_s, full_model_s_per_design=full_s,
                  speedup=(full_s / (tm["predict_us_per_design"] * 1e-6)) if full_s else None)
        timing.append(tm)
        if fractions:
            learning.append(learning_curve(name, m, data, fractions))
    timing_df = pd.DataFrame(timing)[["model", "fit_s", "predict_us_per_design",
                                      "predict_ms_one_design", "full_model_s_per_design",
                                      "speedup"]]
    return Evaluation(
        dataset=data.describe(), heldout=heldout, predictions=preds,
        metrics=pd.concat(metrics, ignore_index=True), table4=pd.DataFrame(t4),
        timing=timing_df,
        learning=(pd.concat(learning, ignore_index=True) if learning else
                  pd.DataFrame(columns=["model", "n_train", "ctq", "r2", "rmse"])),
        models={n: {"class": type(t.model).__name__, "params": t.model.get_params(),
                    "dir": t.dir, "run_id": t.run_id, "model_uri": t.model_uri,
                    "version": None, "champion": False,
                    "rom_fit": rom_fit_report(t.model)}
                for n, t in trained.items()},
        commit=git_info())


def model_metrics(ev: Evaluation, name: str) -> dict[str, float]:
    """The MLflow metrics of one model's run."""
    from . import tracking
    out: dict[str, float] = {}
    mt = ev.metrics[ev.metrics.model == name]
    for _, r in mt.iterrows():
        for k in ("r2", "rmse", "mae", "max_error", "nrmse", "coverage95"):
            if k in r:
                out[f"heldout.{r.ctq}.{k}"] = float(r[k])
    out[tracking.SCORE] = mean_nrmse(mt)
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
        out["table4.max_abs_error_pct"] = float(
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
    from . import tracking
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
    from . import report, tracking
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
        for _, r in lc.iterrows():
            metrics.append(Metric(f"learning_curve.{r.ctq}.rmse", float(r.rmse), now,
                                  int(r.n_train)))
            if np.isfinite(r.r2):
                metrics.append(Metric(f"learning_curve.{r.ctq}.r2", float(r.r2), now,
                                      int(r.n_train)))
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
            score = mean_nrmse(ev.metrics[ev.metrics.model == name])
            heldout_digest = tracking.digest_of(ev.heldout)

            def rescore(champ, X=test.X, Y=test.Y):
                return mean_nrmse(score_frame("champion", Y, champ.predict(X)))

            d = tracking.register(tracker, info["model_uri"], score, heldout_digest,
                                  rescore=rescore, tags={tracking.TAG_MODEL: name,
                                                         "hst.run_id": run_id})
            info.update(version=d.version, champion=d.promoted, decision=d.describe())
            client.set_tag(run_id, "hst.registered_version", d.version)
    champ = tracking.champion_version(tracker)
    for info in ev.models.values():
        info["champion"] = champ is not None and info.get("version") == str(champ.version)


def evaluate_stage(cfg: JobConfig, trained: dict[str, Trained], data: Data,
                   tracker=None) -> Evaluation:
    ev = evaluate_models(trained, data, cfg.learning_curve)
    if tracker is not None:
        log_evaluation(tracker, ev, data, register=True, plots_dir=cfg.report_dir / "plots")
    return ev


# --- spot check and the full model on table 4 -----------------------------------------------
@dataclass
class SpotCheck:
    """The full model at K new designs, and every model on them."""

    designs: pd.DataFrame          # sample_id + design parameters
    results: pd.DataFrame          # sample_id, status, error, CTQs, wall_s
    predictions: dict[str, pd.DataFrame]
    metrics: pd.DataFrame          # model, ctq, n, r2, rmse, mae, max_error, nrmse
    seed: int
    batch: int

    @property
    def ok(self) -> pd.DataFrame:
        return self.results[self.results.status == "ok"].reset_index(drop=True)


def spot_designs(dataset_dir, manifest: dict, k: int, seed: int | None = None):
    """(plan, space): ``k`` new Latin-hypercube designs inside the data set's space that
    repeat none of its designs (``dataset.sample.plan_batch`` against the store)."""
    from dataset import store
    from dataset.sample import plan_batch
    from dataset.space import DesignSpace
    space = DesignSpace.from_manifest(manifest, f"{dataset_dir}/_manifest.json")
    ids, values = store.existing_designs(dataset_dir, space.names)
    seed = manifest.get("seed", 0) if seed is None else seed
    batch = 1_000_000 + len(ids)     # never one of the data set's own batch indices
    plan = plan_batch(space, int(seed) + 7919, batch, k, values, ids)
    return plan, space


def run_full_model(jobs: list[tuple], workers: int | None = 2, scheduler: str | None = None,
                   client=None) -> list:
    """Run ``fn(*args)`` for each ``(fn, *args)`` on a Dask cluster (inline for one job)."""
    if not jobs:
        return []
    if client is None and len(jobs) == 1 and not scheduler:
        fn, *args = jobs[0]
        return [fn(*args)]
    from dataset.generate import dask_client
    with warnings.catch_warnings(), (contextlib.nullcontext(client) if client is not None
                                     else dask_client(scheduler,
                                                      min(workers or 2, len(jobs)))) as c:
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
        futs = [c.submit(fn, *args, pure=False) for fn, *args in jobs]
        return c.gather(futs)


def full_table4(manifest: dict, case_index: int):
    """The full model's (F-to-N, R-to-N) neutral pressures at table-4 case ``case_index``
    on the data set's base design (``highfid.calibration.table``)."""
    import highfid
    from highfid.calibration import load_tests, table
    tc = load_tests()[case_index]
    prm = highfid.Params(base_params(manifest))
    try:
        row = table(prm, [tc])[0]
        return {"ok": True, "fn": row["model_f_to_n_psi"], "rn": row["model_r_to_n_psi"]}
    except Exception as exc:  # noqa: BLE001 - reported in the table, not fatal
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"[:300]}


def spot_check(dataset_dir, manifest: dict, models: dict, k: int, seed: int | None = None,
               workers: int | None = 2, scheduler: str | None = None,
               with_table4: bool = True) -> tuple[SpotCheck, pd.DataFrame | None]:
    """Run the full model at ``k`` new designs (and, with ``with_table4``, at the two
    table-4 designs), then score every model of ``models`` on the new designs."""
    from dataset.generate import evaluate_design
    from highfid.calibration import load_tests
    base = base_params(manifest)
    settings = manifest.get("solver_settings")
    jobs = []
    plan = None
    if k > 0:
        plan, space = spot_designs(dataset_dir, manifest, k, seed)
        jobs = [(evaluate_design, space.changes_for(plan.design(i)), base, settings)
                for i in range(plan.n)]
    n_spot = len(jobs)
    tests = load_tests() if with_table4 else []
    keys = [_table4_key(manifest, i) for i in range(len(tests))]
    todo4 = [i for i, k in enumerate(keys) if k not in _TABLE4_DONE]
    jobs += [(full_table4, manifest, i) for i in todo4]
    log.info("spot check: full model at %d new designs%s", n_spot,
             " and the table-4 designs" if tests else "")
    t0 = time.perf_counter()
    out = run_full_model(jobs, workers, scheduler)
    log.info("spot check: done in %.1f s", time.perf_counter() - t0)
    recs = out[:n_spot]
    fresh = dict(zip(todo4, out[n_spot:]))
    for i, r in fresh.items():
        if r["ok"]:
            _TABLE4_DONE[keys[i]] = r
    t4 = [fresh[i] if i in fresh else _TABLE4_DONE[keys[i]] for i in range(len(tests))]
    full = _full_table4_frame(tests, t4) if tests else None
    if plan is None:
        return None, full
    designs = pd.DataFrame(plan.values, columns=plan.names)
    designs.insert(0, "sample_id", plan.sample_ids)
    results = pd.DataFrame([{"sample_id": sid, "status": r["status"], "error": r["error"],
                             **{c: r.get(c) for c in ctqs()}, "wall_s": r.get("wall_s")}
                            for sid, r in zip(plan.sample_ids, recs)])
    ok = results.status.to_numpy() == "ok"
    preds, metrics = {}, []
    Xok = designs.loc[ok, plan.names].reset_index(drop=True)
    Yok = results.loc[ok, list(ctqs())].astype(float).reset_index(drop=True)
    for name, m in models.items():
        if len(Xok):
            P = m.predict(Xok[m.space_.names])
            preds[name] = P
            metrics.append(score_frame(name, Yok, P))
    sc = SpotCheck(designs, results, preds,
                   pd.concat(metrics, ignore_index=True) if metrics else
                   pd.DataFrame(columns=["model", "ctq", "n", "r2", "rmse", "mae",
                                         "max_error", "nrmse"]),
                   plan.seed, plan.batch)
    return sc, full


_TABLE4_DONE: dict[str, dict] = {}
"""The full model's table-4 results already computed in this process, by design (the
simulator is deterministic and its code fixed once imported): a process that reports
twice on one base design simulates it once."""


def _table4_key(manifest: dict, case_index: int) -> str:
    return json.dumps([base_params(manifest), manifest.get("solver_settings"), case_index],
                      sort_keys=True, default=str)


def _full_table4_frame(tests, results) -> pd.DataFrame:
    rows = []
    for tc, r in zip(tests, results):
        if r["ok"]:
            rows += table4_rows("full model", [tc], [r["fn"]], [r["rn"]])
        else:
            rows.append({"model": "full model", "case": tc.case,
                         "pump_speed_rpm": tc.pump_speed_rpm,
                         "load_pressure_psi": tc.load_pressure_psi,
                         "test_avg_psi": tc.test_avg_psi, "fn_psi": np.nan,
                         "rn_psi": np.nan, "fn_error_pct": np.nan, "rn_error_pct": np.nan,
                         "extrapolated": False, "outside": "", "error": r["error"]})
    return pd.DataFrame(rows)


# --- report --------------------------------------------------------------------------------
def report_stage(cfg: JobConfig, ev: Evaluation, trained: dict[str, Trained], tracker=None,
                 parent_run_id: str | None = None) -> dict:
    """Spot check, full model on table 4, the report; attached to the model runs."""
    from . import report
    ev.spot, ev.full_table4 = spot_check(cfg.dataset_dir, ev_manifest(cfg), {
        n: t.model for n, t in trained.items()}, cfg.spot_check, cfg.spot_seed,
        cfg.workers, cfg.scheduler)
    paths = report.write_report(ev, cfg.report_dir)
    if tracker is not None:
        log_report(tracker, ev, paths, parent_run_id)
    return paths


def ev_manifest(cfg: JobConfig) -> dict:
    from surrogate.data import read_manifest
    return read_manifest(str(cfg.dataset_dir))


def log_report(tracker, ev: Evaluation, paths: dict, parent_run_id: str | None) -> None:
    """The report into every model's run (and its own run); spot-check metrics too."""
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
    with tracker.run("report", "report", parent_run_id):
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


# --- the whole job ---------------------------------------------------------------------------
def read_state(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}


def up_to_date(state: dict, data: Data, cfg: JobConfig, tracker,
               with_report: bool = True) -> bool:
    """The last completed run used this data set and configuration, and its report and
    model runs are still there."""
    if not state or state.get("dataset_digest") != data.digest or \
            state.get("config") != cfg.key() or state.get("tracking_uri") != tracker.uri:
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
    from . import tracking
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
    with tracker.run(run_name, "pipeline") as parent:
        pid = parent.info.run_id
        mlflow.log_params({"dataset.path": os.path.abspath(cfg.dataset_dir),
                           "n_designs": cfg.n_designs, "models": ",".join(cfg.models),
                           "spot_check": cfg.spot_check, "config": cfg.key()})
        if gen is not None:
            from dataset.store import read_manifest
            log_generation(tracker, gen, read_manifest(cfg.dataset_dir), pid)
        t1 = time.perf_counter()
        trained = train_stage(cfg, data, tracker, pid)
        t2 = time.perf_counter()
        ev = evaluate_stage(cfg, trained, data, tracker)
        t3 = time.perf_counter()
        paths = report_stage(cfg, ev, trained, tracker, pid) if with_report else {}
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


# --- the stages of a pipeline file ----------------------------------------------------------------
_STAGE_KEYS = {
    "train": {"out", "models", "model", "test_fraction", "split_seed", "seed", "require_settled",
              "hyper", "tracking_uri"},
    "evaluate": {"learning_curve"},
    "report": {"dir", "spot_check", "spot_seed"},
}


def parse_stage_tables(tables: dict, base: Path, where: str, dataset_dir: Path) -> JobConfig:
    """A ``JobConfig`` from a pipeline file's ``[train]``, ``[evaluate]`` and ``[report]``
    tables (relative paths against ``base``); errors name the file, key and value."""
    from surrogate.registry import MODEL_NAMES
    for sec, t in tables.items():
        if not isinstance(t, dict):
            raise ValueError(f"{where}: [{sec}] must be a table")
        unknown = set(t) - _STAGE_KEYS[sec]
        if unknown:
            raise ValueError(f"{where}: [{sec}] unknown key(s) {sorted(unknown)} "
                             f"(allowed: {', '.join(sorted(_STAGE_KEYS[sec]))})")
    tr, ev, rp = (tables.get(s, {}) for s in ("train", "evaluate", "report"))

    def path(t, key, default):
        v = t.get(key, default)
        if not isinstance(v, str) or not v.strip():
            raise ValueError(f"{where}: {key} = {v!r} must be a non-empty path")
        p = Path(os.path.expanduser(v))
        return Path(os.path.normpath(p if p.is_absolute() else base / p))

    if "model" in tr and "models" in tr:
        raise ValueError(f"{where}: [train] give models or model, not both")
    models = tr.get("models", tr.get("model", list(MODEL_NAMES)))
    if isinstance(models, str):
        models = list(MODEL_NAMES) if models == "all" else [models]
    bad = [m for m in models if m not in MODEL_NAMES]
    if bad or not models:
        raise ValueError(f"{where}: [train] models = {models!r}: choose from "
                         f"{', '.join(MODEL_NAMES)}")
    hyper = json.loads(json.dumps(FAST_HYPER))
    for k, v in (tr.get("hyper") or {}).items():
        if k not in MODEL_NAMES or not isinstance(v, dict):
            raise ValueError(f"{where}: [train.hyper] {k} = {v!r}: a table per model "
                             f"({', '.join(MODEL_NAMES)})")
        hyper[k] = v

    def num(t, key, default, lo, hi, kind=float):
        v = t.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
            raise ValueError(f"{where}: {key} = {v!r} is out of range: a number in "
                             f"[{lo}, {hi}]")
        return kind(v)

    fractions = ev.get("learning_curve", [0.5])
    if not isinstance(fractions, list) or not all(
            isinstance(f, (int, float)) and 0 < f <= 1 for f in fractions):
        raise ValueError(f"{where}: [evaluate] learning_curve = {fractions!r} must be a list "
                         "of training fractions in (0, 1]")
    rdir = path(rp, "dir", str(dataset_dir.parent / "report"))
    return JobConfig(
        dataset_dir=dataset_dir, models_dir=path(tr, "out", str(dataset_dir.parent / "models")),
        report_dir=rdir, models=tuple(models), hyper=hyper,
        test_fraction=num(tr, "test_fraction", 0.2, 0.01, 0.9),
        split_seed=num(tr, "split_seed", 0, 0, 2**31, int),
        model_seed=num(tr, "seed", 0, 0, 2**31, int),
        require_settled=bool(tr.get("require_settled", False)),
        learning_curve=tuple(float(f) for f in fractions),
        spot_check=num(rp, "spot_check", 4, 0, 1000, int) if "report" in tables else 0,
        spot_seed=rp.get("spot_seed"), tracking_uri=tr.get("tracking_uri"))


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


# --- hooks of `hst train` and `hst evaluate` ----------------------------------------------------
class NotLogged(RuntimeError):
    """Models were saved but (some) not logged to MLflow: ``names`` and why."""

    def __init__(self, names: list[str], why: str):
        super().__init__(why)
        self.names = list(names)
        self.why = why


def track_training(args, ds, test_mask, fitted: dict) -> dict:
    """Log what ``hst train`` fitted: one MLflow run per model (``fitted``: name ->
    (fit seconds, model)), its parameters, the data set and the pyfunc model; the runs
    go to ``MODELDIR/tracking.json`` for ``hst evaluate``, after each model (so a store
    that goes away mid-way keeps what was logged). Raises ``NotLogged`` with the models
    not logged when the store cannot be reached at the start or fails on the way; a
    later ``hst evaluate`` logs them (it makes the runs ``tracking.json`` lacks)."""
    from surrogate.data import read_manifest
    from . import tracking
    try:
        tracker = tracking.setup(getattr(args, "tracking_uri", None))
    except ValueError as exc:
        raise NotLogged(list(fitted), str(exc)) from None
    data = Data(ds, read_manifest(args.dataset), np.asarray(test_mask, bool),
                tracking.digest_of(tracking.dataset_frame(ds)))
    runs = read_tracking_file(args.out)
    names = list(fitted)
    for i, (name, (fit_s, model)) in enumerate(fitted.items()):
        t = Trained(name, model, fit_s, os.path.join(args.out, name))
        try:
            with tracker.run(f"model:{name}", "model", tags=_model_tags(name)) as r:
                _log_training_inputs(name, args, data)
                log_trained(t, data)
        except Exception as exc:  # noqa: BLE001 - the store failed: keep what was logged
            raise NotLogged(names[i:], f"the MLflow store {tracker.uri} failed while "
                            f"logging {name} ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0][:160] if str(exc) else ''})") from None
        runs[name] = {"run_id": t.run_id, "model_uri": t.model_uri, "tracking_uri": tracker.uri}
        write_tracking_file(args.out, runs)
    print(f"MLflow: {len(fitted)} run(s) in {tracker.uri} ({tracking.ui_command(tracker.uri)})")
    return runs


def track_evaluation(args, names: list[str]) -> Evaluation:
    """Log what ``hst evaluate`` scored into each model's run (the one ``hst train``
    made in this store, else a new one), register the models and apply the champion
    rule; prints the registry's decisions."""
    from surrogate.registry import load_model
    from . import tracking
    tracker = tracking.setup(getattr(args, "tracking_uri", None))
    split = json.loads(Path(args.models, SPLIT_FILE).read_text())
    data = load_data(args.dataset, split["test_fraction"], split["split_seed"],
                     split.get("require_settled", False))
    runs = read_tracking_file(args.models)
    trained = {}
    for name in names:
        mdir = os.path.join(args.models, name)
        r = runs.get(name, {})
        fit_s = float("nan")
        run = None
        if r.get("run_id") and r.get("tracking_uri") == tracker.uri:
            with contextlib.suppress(Exception):
                run = tracker.client.get_run(r["run_id"])
        t = Trained(name, load_model(mdir), fit_s, mdir)
        if run is not None:
            t.run_id, t.model_uri = r["run_id"], r.get("model_uri")
            t.fit_s = run.data.metrics.get("fit_s", fit_s)
        else:
            with tracker.run(f"model:{name}", "model", tags=_model_tags(name)) as new:
                _log_training_inputs(name, argparse_like(split), data)
                log_trained(t, data)
            runs[name] = {"run_id": t.run_id, "model_uri": t.model_uri,
                          "tracking_uri": tracker.uri}
        trained[name] = t
    write_tracking_file(args.models, runs)
    ev = evaluate_models(trained, data)
    log_evaluation(tracker, ev, data, register=True, plots_dir=Path(args.models) / "plots")
    for name, info in ev.models.items():
        print(f"MLflow: {name}: run {info['run_id']}; {info.get('decision', '')}")
    return ev


def argparse_like(split: dict):
    """The split settings of ``split.json`` with the attribute names of ``hst train``."""
    from types import SimpleNamespace
    return SimpleNamespace(test_fraction=split["test_fraction"], split_seed=split["split_seed"])
