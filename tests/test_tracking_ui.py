"""What the MLflow UI shows of a job: the experiment is a model-training one with a saved
view of the model runs, the runs are named by model and data set, every run that used
the data set has it as input, and the headline metrics (held-out R^2 per CTQ, table-4
error) are on every model run."""
import json
import math

from mlflow import MlflowClient

from pipelines.tracking import store as tracking
from surrogate.registry import DEFAULT_MODELS

CTQS = ["neutral_pressure_fn_psi", "neutral_pressure_rn_psi", "starting_torque_nm",
        "torque_ripple_pct"]


def job_runs(job):
    """The client, experiment and runs (by ``hst.stage``) of the job's parent run."""
    c = MlflowClient(tracking_uri=job["uri"], registry_uri=job["uri"])
    exp = c.get_experiment_by_name(tracking.EXPERIMENT)
    parent = job["state"]["parent_run"]
    runs = c.search_runs([exp.experiment_id],
                         filter_string=f"tags.`mlflow.parentRunId` = '{parent}'")
    by_stage: dict = {}
    for r in runs:
        by_stage.setdefault(r.data.tags[tracking.TAG_STAGE], []).append(r)
    by_stage["pipeline"] = [c.get_run(parent)]
    return c, exp, by_stage


def inputs_of(client, run_id) -> dict:
    """context -> data-set names of a run's ``mlflow.data`` inputs."""
    out: dict = {}
    for i in client.get_run(run_id).inputs.dataset_inputs:
        for t in i.tags:
            if t.key == "mlflow.data.context":
                out.setdefault(t.value, []).append(i.dataset)
    return out


def test_the_experiment_is_model_training_with_a_view_of_the_model_runs(job):
    _, exp, _ = job_runs(job)
    assert exp.tags[tracking.EXPERIMENT_KIND_TAG] == "custom_model_development"
    view = json.loads(exp.tags[tracking.VIEW_TAG_PREFIX + tracking.RUNS_VIEW])
    assert view["searchFilter"] == "tags.`hst.stage` = 'model'"
    first = [f"metrics.`R2_heldout.{c}`" for c in CTQS] + ["metrics.`Table4_max_error_pct`"]
    assert view["selectedColumns"][:5] == first
    assert view["columnOrder"][:5] == first
    assert view["orderByKey"] == f"metrics.`{tracking.SCORE}`" and view["orderByAsc"]
    page = f"#/experiments/{exp.experiment_id}/runs?workflowType=machine_learning" \
           f"&viewStateShareKey={tracking.RUNS_VIEW}"
    assert page in job["stdout"]


def test_each_run_is_named_by_model_or_stage_and_data_set(job):
    _, _, by_stage = job_runs(job)
    ds = job["dataset"].name
    assert len(by_stage["model"]) == len(DEFAULT_MODELS) + 1    # and the per-CTQ champion
    for r in by_stage["model"]:
        assert r.info.run_name == f"{r.data.tags[tracking.TAG_MODEL]} on {ds}"
    for stage, what in (("generate", "generate"), ("report", "report"),
                        ("pipeline", "hst run")):
        assert [r.info.run_name for r in by_stage[stage]] == [f"{what} on {ds}"]


def test_training_and_evaluation_runs_have_the_data_set_as_input(job):
    c, _, by_stage = job_runs(job)
    ds = job["dataset"].name
    for r in by_stage["model"] + by_stage["report"]:
        got = inputs_of(c, r.info.run_id)
        assert [d.name for d in got["dataset"]] == [ds], r.info.run_name
        assert [d.name for d in got["training"]] == [f"{ds}-train"], r.info.run_name
        assert [d.name for d in got["heldout"]] == [f"{ds}-heldout"], r.info.run_name
    for r in by_stage["model"]:
        assert inputs_of(c, r.info.run_id)["dataset"][0].digest == \
            r.data.params["dataset.digest"]
    assert [d.name for d in inputs_of(c, by_stage["generate"][0].info.run_id)["generated"]] \
        == [ds]
    assert [d.name for d in inputs_of(c, by_stage["pipeline"][0].info.run_id)["dataset"]] \
        == [ds]


def test_heldout_r2_per_ctq_and_table4_error_are_on_each_model_run(job):
    _, _, by_stage = job_runs(job)
    for r in by_stage["model"]:
        m = r.data.metrics
        for ctq in CTQS:
            assert m[f"R2_heldout.{ctq}"] == m[f"heldout.{ctq}.r2"], (r.info.run_name, ctq)
        t4 = [abs(v) for k, v in m.items()
              if k.startswith("table4.") and k.endswith("_error_pct")]
        assert len(t4) == 4, r.info.run_name           # two speeds x fn, rn
        assert math.isfinite(m["Table4_max_error_pct"])
        assert m["Table4_max_error_pct"] == max(t4)


def test_a_kind_chosen_by_hand_stays_and_the_view_is_brought_up_to_date(tmp_path):
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    tk = tracking.setup(uri)
    c = tk.client
    c.set_experiment_tag(tk.experiment_id, tracking.EXPERIMENT_KIND_TAG, "genai_development")
    c.set_experiment_tag(tk.experiment_id, tracking.VIEW_TAG_PREFIX + tracking.RUNS_VIEW, "{}")
    tracking.setup(uri)
    tags = c.get_experiment(tk.experiment_id).tags
    assert tags[tracking.EXPERIMENT_KIND_TAG] == "genai_development"
    assert json.loads(tags[tracking.VIEW_TAG_PREFIX + tracking.RUNS_VIEW]) == \
        tracking.runs_view_state()
    assert tracking.ui_command(uri, tk.experiment_id) == (
        f"mlflow ui --backend-store-uri {uri}, then open http://127.0.0.1:5000/"
        f"{tracking.ui_page(tk.experiment_id)}")
    assert tracking.ui_command("http://h:5000/", "3") == \
        f"open http://h:5000/{tracking.ui_page('3')} in a browser"
