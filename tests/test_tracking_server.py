"""Tracking through a real ``mlflow server`` that this test starts on loopback."""
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import free_port, stop, venv_env, wait_http
from surrogate.registry import DEFAULT_MODELS


@pytest.fixture()
def server(tmp_path):
    port = free_port()
    proc = start_server(tmp_path, port, db="s.db", art="art")
    try:
        yield {"uri": f"http://127.0.0.1:{port}", "art": tmp_path / "art", "proc": proc}
    finally:
        stop(proc)


@pytest.mark.slow   # 22 s; logging to a local store (test_tracking_cli) and an unreachable server stay in make test
def test_training_and_evaluation_log_through_a_tracking_server(job, server, tmp_path):
    from mlflow import MlflowClient
    from pipelines.tracking import registry as model_registry
    from pipelines.tracking import store as tracking
    from pipelines.jobs.evaluation import champion_score, evaluate_models, load_data
    from pipelines.jobs.config import JobConfig
    from pipelines.jobs.training import train
    from pipelines.jobs.mlflow_log import log_evaluation
    tk = tracking.setup(server["uri"])
    assert tk.uri.startswith("http://127.0.0.1:")
    cfg = JobConfig(dataset_dir=job["dataset"], models_dir=tmp_path / "models",
                    report_dir=tmp_path / "report", models=("rom", "gp"),
                    hyper={"rom": {}, "gp": {"n_restarts": 0}}, learning_curve=())
    data = load_data(cfg.dataset_dir)
    with tk.run("server test", "pipeline") as parent:
        trained = train(cfg.train_config(), data, tk, parent.info.run_id)
        ev = evaluate_models(trained, data, cfg.learning_curve)
        log_evaluation(tk, ev, data, register=True, plots_dir=cfg.report_dir / "plots")
    c = MlflowClient(server["uri"])
    runs = tk.model_runs(parent.info.run_id)
    assert sorted(r.data.tags["hst.model"] for r in runs) == ["champion", "gp", "rom"]
    for r in runs:
        assert np.isfinite(r.data.metrics["heldout.starting_torque_nm.r2"])
        assert np.isfinite(r.data.metrics["table4.710rpm.fn_error_pct"])
    versions = c.search_model_versions("name = 'hst-surrogate'")
    assert len(versions) == 3
    champ = c.get_model_version_by_alias("hst-surrogate", "champion")
    scores = {n: champion_score(ev.metrics[ev.metrics.model == n],
                                ev.boundary_metrics[ev.boundary_metrics.model == n])
              for n in ("rom", "gp", "champion")}
    holder = [n for n in scores if ev.models[n]["version"] == str(champ.version)]
    assert len(holder) == 1 and scores[holder[0]] == min(scores.values())
    # artifacts went through the server into its artifact store
    stored = [p for p in server["art"].rglob("model.json")]
    assert len(stored) >= 2
    # and come back through it
    model, info = model_registry.load_surrogate("champion", tk, dst=str(tmp_path / "dl"))
    X = data.test.X
    name = min(scores, key=scores.get)
    np.testing.assert_allclose(model.predict(X).to_numpy(),
                               trained[name].model.predict(X).to_numpy(), rtol=1e-12)
    assert info["manifest"]["space_hash"] == data.manifest["space_hash"]


def test_an_unreachable_server_is_a_usage_error(capsys):
    from pipelines.cli.main import main
    port = free_port()
    rc = main(["query", "--tracking-uri", f"http://127.0.0.1:{port}", "--set",
               "pump_speed_rpm=1500"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot reach" in err and "Traceback" not in err


def start_server(tmp_path, port, db="faults.db", art="fault_art"):
    """A real ``mlflow server`` on loopback with a SQLite store under ``tmp_path`` (the
    same ``db`` again: the store comes back with what it held)."""
    mlflow_bin = str(Path(sys.executable).parent / "mlflow")
    log = open(tmp_path / f"server-{port}-{time.time_ns()}.log", "w")
    proc = subprocess.Popen([mlflow_bin, "server", "--host", "127.0.0.1", "--port", str(port),
                             "--backend-store-uri", f"sqlite:///{tmp_path}/{db}",
                             "--artifacts-destination", str(tmp_path / art),
                             "--workers", "1"],
                            stdout=log, stderr=subprocess.STDOUT, env=venv_env(),
                            start_new_session=True)
    log.close()
    wait_http(f"http://127.0.0.1:{port}/health", proc)
    return proc


def run_hst(argv):
    import contextlib
    import io
    from pipelines.cli.main import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def registered(uri):
    from mlflow import MlflowClient
    c = MlflowClient(uri, registry_uri=uri)
    versions = c.search_model_versions("name = 'hst-surrogate'")
    for v in versions:                      # no half-registered version
        assert v.status == "READY" and v.run_id
        c.get_run(v.run_id)
    return c, versions


@pytest.mark.slow   # 27 s; a damaged and a read-only store (test_faults) stay in make test
def test_server_down_at_the_start_saves_the_models_and_evaluate_logs_them_later(job,
                                                                                tmp_path):
    ds, models = job["dataset"], tmp_path / "m"
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    rc, out, err = run_hst(["train", "--dataset", ds, "--model", "rom", "--out", models,
                            "--tracking-uri", uri])
    assert rc == 1, err
    assert "not logged to MLflow" in err and "rom" in err and "hst evaluate" in err
    assert "Traceback" not in err
    assert (models / "rom" / "model.json").exists()
    proc = start_server(tmp_path, port)
    try:
        rc, out, err = run_hst(["evaluate", "--dataset", ds, "--models", models,
                                "--tracking-uri", uri])
        assert rc == 0, err
        c, versions = registered(uri)
        # the reduced model and the per-CTQ champion made of it alone (a tie: the alias
        # stays with the version registered first)
        tags = {c.get_run(v.run_id).data.tags["hst.model"]: v for v in versions}
        assert sorted(tags) == ["champion", "rom"]
        assert c.get_model_version_by_alias("hst-surrogate", "champion").version == \
            min(v.version for v in versions)
        run = c.get_run(tags["rom"].run_id)
        assert "heldout.starting_torque_nm.r2" in run.data.metrics
    finally:
        stop(proc)


@pytest.mark.slow     # 100 s (every model trained twice through a server); the store
# down at the start (the test above) covers the same save-then-log-later path in 45 s
def test_server_going_away_mid_training_keeps_what_was_logged_and_evaluate_adds_the_rest(
        job, tmp_path):
    import json
    import threading
    ds, models = job["dataset"], tmp_path / "m"
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    proc = start_server(tmp_path, port)
    tracking_file = models / "tracking.json"

    def kill_after_the_first_run():
        t0 = time.time()
        while time.time() - t0 < 300:
            try:
                if json.loads(tracking_file.read_text()):
                    break
            except (OSError, ValueError):
                pass
            time.sleep(0.05)
        stop(proc)

    watcher = threading.Thread(target=kill_after_the_first_run, daemon=True)
    watcher.start()
    try:
        rc, out, err = run_hst(["train", "--dataset", ds, "--model", "default", "--out", models,
                                "--tracking-uri", uri])
        watcher.join(timeout=60)
        assert rc == 1, err
        assert "not logged to MLflow" in err and "Traceback" not in err
        logged = set(json.loads(tracking_file.read_text()))
        import re
        m = re.search(r", but (.+?) (?:was|were) not logged to MLflow", err)
        assert m, err
        missed = set(m.group(1).split(", "))
        assert logged and missed and not logged & missed
        assert logged | missed == {*DEFAULT_MODELS, "champion"}
        for n in (*DEFAULT_MODELS, "champion"):
            assert (models / n / "model.json").exists()
    finally:
        stop(proc)
    proc = start_server(tmp_path, port)     # the store is back (same database)
    try:
        rc, out, err = run_hst(["evaluate", "--dataset", ds, "--models", models,
                                "--tracking-uri", uri])
        assert rc == 0, err
        c, versions = registered(uri)
        assert sorted(c.get_run(v.run_id).data.tags["hst.model"] for v in versions) == \
            sorted([*DEFAULT_MODELS, "champion"])
        runs = json.loads(tracking_file.read_text())
        assert set(runs) == {*DEFAULT_MODELS, "champion"}
        # evaluating again registers no second version of the same models
        rc, out, err = run_hst(["evaluate", "--dataset", ds, "--models", models,
                                "--tracking-uri", uri])
        assert rc == 0, err
        assert len(registered(uri)[1]) == len(DEFAULT_MODELS) + 1     # and the champion
        assert "already registered as version" in out
    finally:
        stop(proc)
