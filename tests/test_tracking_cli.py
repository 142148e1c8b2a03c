"""``hst train`` / ``hst evaluate`` / ``hst report`` log to MLflow: one run per model that
training opens and evaluation completes, then registration and the report."""
import json

import numpy as np
import pandas as pd
from mlflow import MlflowClient

from helpers import run_hst


def test_train_evaluate_report_share_one_run_per_model(job, tmp_path):
    uri = f"sqlite:///{tmp_path}/cli.db"
    models = tmp_path / "models"
    rc, out, err = run_hst(["train", "--dataset", str(job["dataset"]), "--model", "rom",
                            "--out", str(models), "--tracking-uri", uri])
    assert rc == 0, err
    runs = json.loads((models / "tracking.json").read_text())
    run_id = runs["rom"]["run_id"]
    c = MlflowClient(uri, registry_uri=uri)
    r = c.get_run(run_id)
    assert r.data.params["model"] == "rom" and r.data.metrics["fit_s"] > 0
    assert "heldout.mean_nrmse" not in r.data.metrics          # not evaluated yet

    rc, out, err = run_hst(["evaluate", "--dataset", str(job["dataset"]), "--models",
                            str(models), "--tracking-uri", uri])
    assert rc == 0, err
    r = c.get_run(run_id)                                       # the same run, now scored
    split = json.loads((models / "split.json").read_text())
    rows = pd.concat([pd.read_parquet(f) for f in sorted(job["dataset"].glob("batch-*.parquet"))])
    test = rows[rows.sample_id.isin(split["test_ids"])]
    from surrogate.registry import load_model
    m = load_model(str(models / "rom"))
    e = m.predict(test[list(m.space_.names)])["starting_torque_nm"].to_numpy() - \
        test["starting_torque_nm"].to_numpy()
    assert np.isclose(r.data.metrics["heldout.starting_torque_nm.rmse"],
                      float(np.sqrt(np.mean(e ** 2))), rtol=1e-9)
    champ = c.get_model_version_by_alias("hst-surrogate", "champion")
    assert champ.run_id == run_id

    rc, out, err = run_hst(["report", "--dataset", str(job["dataset"]), "--models",
                            str(models), "--out", str(tmp_path / "report"),
                            "--spot-check", "0", "--tracking-uri", uri])
    assert rc == 0, err
    assert (tmp_path / "report" / "report.html").is_file()
    assert "report/report.md" in {a.path for a in c.list_artifacts(run_id, "report")}
    md = (tmp_path / "report" / "report.md").read_text()
    assert run_id in md and "version 1 (champion)" in md


def test_no_tracking_leaves_no_store(job, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    rc, _, err = run_hst(["train", "--dataset", str(job["dataset"]), "--model", "rom",
                          "--out", str(tmp_path / "m"), "--no-tracking"])
    assert rc == 0, err
    assert not (tmp_path / "mlruns.db").exists()
    assert not (tmp_path / "m" / "tracking.json").exists()


def test_models_of_a_data_set_without_its_manifest_are_tracked_not_registered(job, tmp_path):
    import shutil
    ds = tmp_path / "ds"
    shutil.copytree(job["dataset"], ds)
    m = json.loads((ds / "_manifest.json").read_text())
    # the store's format, without what the generator pins (base design, space hash, seeds)
    (ds / "_manifest.json").write_text(json.dumps({k: m[k] for k in (
        "format", "format_version", "space", "derived")}))
    uri = f"sqlite:///{tmp_path}/bare.db"
    for argv in (["train", "--dataset", str(ds), "--model", "rom", "--out", str(tmp_path / "m")],
                 ["evaluate", "--dataset", str(ds), "--models", str(tmp_path / "m")]):
        rc, out, err = run_hst(argv + ["--tracking-uri", uri])
        assert rc == 0, err
    assert "not registered" in out
    c = MlflowClient(uri, registry_uri=uri)
    run_id = json.loads((tmp_path / "m" / "tracking.json").read_text())["rom"]["run_id"]
    r = c.get_run(run_id)
    assert np.isfinite(r.data.metrics["heldout.starting_torque_nm.rmse"])
    assert r.data.tags["hst.registered"].startswith("no:")
    assert c.search_model_versions("name = 'hst-surrogate'") == []
