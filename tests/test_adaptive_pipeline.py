"""The scheduled pipeline grows a data set adaptively (issue 15): space-filling until
``space_filling`` designs, then two runs in a row whose batches the registry champion
chooses, each recorded with the champion's version; the report shows the batches and the
accuracy after each run."""
import json

import pytest
from mlflow import MlflowClient

from dataset import adaptive

from helpers import markdown_table

from helpers import run_hst


def write_pipeline(tmp_path, uri):
    p = tmp_path / "adaptive.toml"
    p.write_text(f"""
[pipeline]
name = "adaptive"
log_file = "logs/pipeline.log"

[generate]
dir = "data"
target = 40
batches_per_run = 1
batch_size = 8
sampling = "adaptive"
space_filling = 16
candidates = 1024
workers = 2

[train]
out = "models"
models = ["gp"]
hyper = {{ gp = {{ n_restarts = 0 }} }}
tracking_uri = "{uri}"

[evaluate]
learning_curve = [0.5]

[report]
dir = "report"
spot_check = 0
""")
    return p


@pytest.mark.slow
def test_two_adaptive_runs_in_a_row_after_the_space_filling_start(tmp_path):
    """Slow (four pipeline runs of 8 full-model designs each): the adaptive rule, its
    manifest records and resumption are covered by test_adaptive.py on a stand-in model,
    the stages of a pipeline run by test_report_pipeline.py."""
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    pipe = write_pipeline(tmp_path, uri)
    for _ in range(4):
        rc, out, err = run_hst(["pipeline", "run", str(pipe), "-q"])
        assert rc == 0, err
    m = json.loads((tmp_path / "data" / "_manifest.json").read_text())
    rules = [b["sampling"]["rule"] for b in m["batches"]]
    assert rules == ["lhs", "lhs", adaptive.RULE, adaptive.RULE]
    client = MlflowClient(tracking_uri=uri, registry_uri=uri)
    versions = {str(v.version) for v in client.search_model_versions("name='hst-surrogate'")}
    for b in m["batches"][2:]:
        chosen_by = b["sampling"]["model"]
        assert chosen_by["ref"] == "champion" and chosen_by["version"] in versions
        assert len(b["values"]) == b["n"] == 8
    history = (tmp_path / "models" / "history.jsonl").read_text().splitlines()
    assert [json.loads(h)["n_adaptive_batches"] for h in history] == [0, 0, 1, 2]
    assert len({json.loads(h)["n_heldout"] for h in history[1:]}) == 1, \
        "the held-out designs stay the space-filling ones"
    md = (tmp_path / "report" / "report.md").read_text()
    _, batches = markdown_table(md, "Data set growth: batches and accuracy after each run")
    assert [r[3] for r in batches] == rules
    _, runs = markdown_table(md, "Accuracy after each run")
    assert [r[1] for r in runs] == ["8", "16", "24", "32"]
    log = (tmp_path / "logs" / "pipeline.log").read_text()
    assert log.count("adaptive batches chosen by the registry champion") == 2
