"""MLflow on the embedded SQLite default: one run per model with every metric, the data
set, pyfunc models from code, and the rule that moves the ``champion`` alias."""
import json
import math
import os

import numpy as np
import pandas as pd
import pytest
from mlflow import MlflowClient

from helpers import load_local
from surrogate.registry import DEFAULT_MODELS

CTQS = ["neutral_pressure_fn_psi", "neutral_pressure_rn_psi", "starting_torque_nm",
        "torque_ripple_pct"]
MODELS = list(DEFAULT_MODELS)
"""The models the job fits (its default set)."""


def client_of(job):
    c = MlflowClient(tracking_uri=job["uri"], registry_uri=job["uri"])
    return c, c.get_experiment_by_name("hst-surrogate")


def model_runs(job):
    c, exp = client_of(job)
    parent = job["state"]["parent_run"]
    return c, c.search_runs([exp.experiment_id], filter_string=
                            f"tags.`hst.stage` = 'model' and tags.`mlflow.parentRunId` = '{parent}'")


def test_one_run_per_model_with_every_metric(job):
    c, runs = model_runs(job)
    assert sorted(r.data.tags["hst.model"] for r in runs) == sorted(MODELS + ["champion"])
    for r in runs:
        m = r.data.metrics
        for ctq in CTQS:
            for k in ("r2", "rmse", "mae", "max_error"):
                assert math.isfinite(m[f"heldout.{ctq}.{k}"]), (r.info.run_name, ctq, k)
        for rpm in (710, 1525):
            for k in ("fn_error_pct", "rn_error_pct", "fn_psi", "rn_psi"):
                assert math.isfinite(m[f"table4.{rpm}rpm.{k}"])
        for k in ("fit_s", "predict_us_per_design", "full_model_s_per_design", "speedup",
                  "heldout.mean_nrmse"):
            assert m[k] > 0, k
        assert m["speedup"] == pytest.approx(m["full_model_s_per_design"]
                                             / (m["predict_us_per_design"] * 1e-6), rel=1e-6)
        # learning curve: one step per training size, the last the whole training set
        hist = c.get_metric_history(r.info.run_id, "learning_curve.starting_torque_nm.rmse")
        if r.data.tags["hst.model"] != "champion":      # composed, never refitted on subsets
            assert len(hist) >= 2 and max(h.step for h in hist) == int(r.data.params["n_train"])
        arts = {a.path for a in c.list_artifacts(r.info.run_id, "plots")}
        name = r.data.tags["hst.model"]
        assert {f"plots/parity_{name}.png", f"plots/residuals_{name}.png"} <= arts
        if name != "champion":
            assert f"plots/learning_curve_{name}.png" in arts
        assert "report/report.html" in {a.path for a in c.list_artifacts(r.info.run_id,
                                                                           "report")}


def test_the_heldout_metrics_in_mlflow_are_the_models_on_the_heldout_designs(job):
    split = json.loads((job["models"] / "split.json").read_text())
    rows = pd.concat([pd.read_parquet(f) for f in sorted(job["dataset"].glob("batch-*.parquet"))])
    test = rows[rows.sample_id.isin(split["test_ids"])]
    _, runs = model_runs(job)
    for r in runs:
        model = load_local(job, r.data.tags["hst.model"])
        P = model.predict(test[list(model.space_.names)])
        for ctq in CTQS:
            err = P[ctq].to_numpy() - test[ctq].to_numpy()
            assert r.data.metrics[f"heldout.{ctq}.rmse"] == pytest.approx(
                float(np.sqrt(np.mean(err ** 2))), rel=1e-9)
            assert r.data.metrics[f"heldout.{ctq}.mae"] == pytest.approx(
                float(np.mean(np.abs(err))), rel=1e-9)


def test_runs_record_hyper_parameters_and_the_data_set(job):
    c, runs = model_runs(job)
    manifest = json.loads((job["dataset"] / "_manifest.json").read_text())
    for r in runs:
        name = r.data.tags["hst.model"]
        doc = json.loads((job["models"] / name / "model.json").read_text())
        for k, v in doc["params"].items():
            if not isinstance(v, dict):
                key = f"hp.{k}"
                assert key in r.data.params, key
        inputs = {i.dataset.name: i for i in r.inputs.dataset_inputs}
        assert {"dataset", "dataset-train", "dataset-heldout"} <= set(inputs)
        full = inputs["dataset"].dataset
        assert full.digest == r.data.params["dataset.digest"]
        assert full.source_type == "local" or "dataset" in full.source
        logged = json.loads(open(c.download_artifacts(r.info.run_id,
                                                      "dataset/manifest.json")).read())
        assert logged["space_hash"] == manifest["space_hash"]
        assert logged["seed"] == manifest["seed"]
        assert r.data.params["dataset.git_commit"] == manifest["git_commit"]


def test_models_are_pyfunc_from_code_without_pickles(job):
    import mlflow
    from mlflow.models import Model
    mlflow.set_tracking_uri(job["uri"])
    mlflow.set_registry_uri(job["uri"])
    for name, version in job["state"]["versions"].items():
        local = mlflow.artifacts.download_artifacts(f"models:/hst-surrogate/{version}",
                                                    tracking_uri=job["uri"])
        mm = Model.load(local)
        flavor = mm.flavors["python_function"]
        assert flavor["loader_module"] == "mlflow.pyfunc.loaders.code_model"
        files = [os.path.join(d, f) for d, _, fs in os.walk(local) for f in fs]
        assert not [f for f in files if f.endswith((".pkl", ".pickle", ".cloudpickle"))]
        assert any(f.endswith("model.json") for f in files)
        inputs = [col["name"] for col in json.loads(mm.signature.to_dict()["inputs"])]
        model = load_local(job, name)
        assert inputs == list(model.space_.names)
        assert os.path.isfile(os.path.join(local, "input_example.json"))
        pf = mlflow.pyfunc.load_model(f"models:/hst-surrogate/{version}")
        X = pd.DataFrame(json.load(open(os.path.join(local, "input_example.json")))["data"],
                         columns=inputs)
        np.testing.assert_allclose(pf.predict(X)[CTQS].to_numpy(),
                                   model.predict(X)[CTQS].to_numpy(), rtol=1e-12)


def test_champion_is_the_best_held_out_model_of_the_first_job(job):
    c, runs = model_runs(job)
    score = {r.data.tags["hst.model"]: r.data.metrics["heldout.mean_nrmse"] for r in runs}
    # recomputed from the per-CTQ metrics, not the logged score: the mean over the CTQs
    # of the worse of the interior and the boundary NRMSE
    recomputed = {r.data.tags["hst.model"]: np.mean(
        [max(r.data.metrics[f"heldout.{ctq}.nrmse"], r.data.metrics[f"boundary.{ctq}.nrmse"])
         for ctq in CTQS]) for r in runs}
    assert recomputed == pytest.approx(score, rel=1e-9)
    champ = c.get_model_version_by_alias("hst-surrogate", "champion")
    holder = [n for n, v in job["state"]["versions"].items() if v == str(champ.version)]
    # the alias holds a best-scored version (a tie, e.g. the per-CTQ champion composed of
    # one model only, leaves it with the version registered first)
    assert len(holder) == 1 and score[holder[0]] == min(score.values())


def test_alias_moves_only_on_improvement(job, tmp_path):
    """A worse version leaves the champion; a tie leaves it; a better one takes it."""
    import mlflow
    from pipelines.tracking import registry as model_registry
    from pipelines.tracking import store as tracking
    tk = tracking.setup(f"sqlite:///{tmp_path}/alias.db")
    _, runs = model_runs(job)
    score = {r.data.tags["hst.model"]: r.data.metrics["heldout.mean_nrmse"] for r in runs}
    order = sorted(score, key=score.get)              # best first
    if score[order[0]] == score[order[-1]]:
        pytest.skip("all models scored the same")
    mid, worst, best = order[len(order) // 2], order[-1], order[0]

    def log_and_register(name, s, digest="same-heldout"):
        model = load_local(job, name)
        rows = pd.concat([pd.read_parquet(f) for f in
                          sorted(job["dataset"].glob("batch-*.parquet"))])
        ex = rows[rows.status == "ok"][list(model.space_.names)].iloc[:2]
        with tk.run(f"model:{name}", "model"):
            info = tracking.log_pyfunc(model, str(job["models"] / name), ex)
            mlflow.log_metric(tracking.SCORE, s)
        return model_registry.register(tk, info.model_uri, s, digest)

    d1 = log_and_register(mid, score[mid])
    assert d1.promoted and d1.champion_before is None
    d2 = log_and_register(worst, score[worst])
    assert not d2.promoted
    assert str(model_registry.champion_version(tk).version) == d1.version
    d3 = log_and_register(mid, score[mid])               # a tie is no improvement
    assert not d3.promoted and str(model_registry.champion_version(tk).version) == d1.version
    d4 = log_and_register(best, score[best])
    assert d4.promoted and d4.champion_before == d1.version
    assert str(model_registry.champion_version(tk).version) == d4.version
    tags = MlflowClient(tk.uri).get_model_version("hst-surrogate", d2.version).tags
    assert "does not beat" in tags["hst.champion_decision"]


def test_champion_rescored_when_heldout_designs_differ(job, tmp_path):
    """Scores on other held-out designs are not compared as they are: the champion is
    scored again on the candidate's designs."""
    import mlflow
    from pipelines.tracking import registry as model_registry
    from pipelines.tracking import store as tracking
    from pipelines.jobs.evaluation import mean_nrmse
    from surrogate.metrics import score_frame
    tk = tracking.setup(f"sqlite:///{tmp_path}/rescore.db")
    rows = pd.concat([pd.read_parquet(f) for f in sorted(job["dataset"].glob("batch-*.parquet"))])
    ok = rows[rows.status == "ok"]
    rom = load_local(job, "rom")
    names = list(rom.space_.names)
    with tk.run("model:rom", "model"):
        info = tracking.log_pyfunc(rom, str(job["models"] / "rom"), ok[names].iloc[:2])
        mlflow.log_metric(tracking.SCORE, 1e-6)        # claimed on other designs
    model_registry.register(tk, info.model_uri, 1e-6, "other-heldout")
    seen = {}

    def rescore(champ):
        seen["n"] = len(ok)
        return mean_nrmse(score_frame("c", ok, champ.predict(ok[names])))

    with tk.run("model:rom", "model"):
        info = tracking.log_pyfunc(rom, str(job["models"] / "rom"), ok[names].iloc[:2])
        mlflow.log_metric(tracking.SCORE, 1e-3)
    d = model_registry.register(tk, info.model_uri, 1e-3, "candidate-heldout", rescore=rescore)
    assert seen and "re-scored" in d.basis
    # the same model re-scored on real designs is far worse than the candidate's claim
    assert d.champion_score > 1e-3 and d.promoted


def test_embedded_default_and_overrides(tmp_path, monkeypatch):
    from pipelines.tracking import store as tracking
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert tracking.resolve_uri() == f"sqlite:///{tmp_path.resolve()}/mlruns.db"
    tk = tracking.setup()
    assert (tmp_path / "mlruns.db").is_file()
    exp = MlflowClient(tk.uri).get_experiment(tk.experiment_id)
    assert exp.artifact_location == (tmp_path / "mlartifacts").resolve().as_uri()
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/env.db")
    assert tracking.resolve_uri() == f"sqlite:///{tmp_path}/env.db"
    assert tracking.resolve_uri("http://127.0.0.1:1") == "http://127.0.0.1:1"
    for bad in (str(tmp_path / "mlruns"), f"file://{tmp_path}/mlruns"):
        with pytest.raises(ValueError, match="file store"):
            tracking.resolve_uri(bad)
