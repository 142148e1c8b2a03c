"""The scheduled ``hst pipeline run`` runs every stage: generate, train, evaluate, report."""
import json
import shutil

from mlflow import MlflowClient

from helpers import N_DESIGNS, run_hst


def write_pipeline(tmp_path, job, uri):
    shutil.copytree(job["dataset"], tmp_path / "data")
    p = tmp_path / "nightly.toml"
    p.write_text(f"""
[pipeline]
name = "stages"
log_file = "logs/pipeline.log"

[generate]
dir = "data"
target = {N_DESIGNS}
workers = 2

[train]
out = "models"
models = ["rom", "gp"]
hyper = {{ gp = {{ n_restarts = 0 }} }}
tracking_uri = "{uri}"

[evaluate]
learning_curve = [0.5]

[report]
dir = "report"
spot_check = 1
""")
    return p


def test_pipeline_runs_all_stages_then_nothing_when_nothing_changed(job, tmp_path):
    uri = f"sqlite:///{tmp_path}/pipe.db"
    pipe = write_pipeline(tmp_path, job, uri)
    rc, out, err = run_hst(["pipeline", "run", str(pipe)])
    assert rc == 0, err
    assert (tmp_path / "report" / "report.html").is_file()
    rep = json.loads((tmp_path / "report" / "report.json").read_text())
    assert len(rep["spot_check"]["designs"]) == 1
    assert sorted(m for m in rep["models"]) == ["champion", "gp", "rom"]
    c = MlflowClient(uri)
    exp = c.get_experiment_by_name("hst-surrogate")
    runs = c.search_runs([exp.experiment_id], "tags.`hst.stage` = 'model'")
    assert sorted(r.data.tags["hst.model"] for r in runs) == ["champion", "gp", "rom"]
    logged = (tmp_path / "logs" / "pipeline.log").read_text()
    assert "report" in logged and "train" in logged
    # a second scheduled run: the data set is complete and unchanged -> no new runs
    rc, out, err = run_hst(["pipeline", "run", str(pipe)])
    assert rc == 0, err
    assert len(c.search_runs([exp.experiment_id], "tags.`hst.stage` = 'model'")) == 3
    assert "up to date" in (tmp_path / "logs" / "pipeline.log").read_text()


def test_bad_stage_keys_name_the_file_and_key(job, tmp_path):
    p = write_pipeline(tmp_path, job, f"sqlite:///{tmp_path}/x.db")
    p.write_text(p.read_text().replace("spot_check = 1", "spot_checks = 1"))
    rc, out, err = run_hst(["pipeline", "run", str(p)])
    assert rc == 2 and "spot_checks" in err and str(p) in err and "Traceback" not in err
