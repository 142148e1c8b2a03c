"""The main job (``hst run``): a small real pipeline, end to end, on a SQLite store.

The session fixture ``job`` runs ``hst run`` once: 16 real high-fidelity designs on a
local Dask cluster of 2 workers, every model trained with small hyper-parameters,
MLflow on a SQLite store in tmp, a 2-design spot check and the report. The tracking,
report, query and serving tests read what it made (``from test_main_job import job``).
"""
import contextlib
import io
import json
import os
import shutil
import time
from pathlib import Path

import pytest

from pipelines.cli import main

N_DESIGNS = 12
TINY_HYPER = {"mlp": {"n_members": 2, "max_epochs": 300, "patience": 100, "hidden": [16, 16]},
              "gp": {"n_restarts": 0},
              "hybrid": {"mlp_params": {"n_members": 2, "max_epochs": 200, "patience": 100,
                                        "hidden": [8]}}}
_CACHE: dict = {}


MLFLOW_ENV = ("MLFLOW_TRACKING_URI", "MLFLOW_REGISTRY_URI")


@contextlib.contextmanager
def mlflow_env_restored():
    """MLflow exports the URIs it is pointed at to os.environ (for its subprocesses);
    keep that from leaking out of a test."""
    saved = {k: os.environ.get(k) for k in MLFLOW_ENV}
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture(autouse=True)
def no_mlflow_env_leak():
    with mlflow_env_restored():
        yield


def run_hst(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="session")
def job(tmp_path_factory):
    """Everything one ``hst run`` made: paths, the store's URI, its output and state."""
    if "job" in _CACHE:
        return _CACHE["job"]
    base = tmp_path_factory.mktemp("main_job")
    root = base / "run"
    uri = f"sqlite:///{base}/mlruns.db"
    argv = ["run", "--root", str(root), "--n", str(N_DESIGNS), "--workers", "2",
            "--spot-check", "2", "--tracking-uri", uri, "--hyper", json.dumps(TINY_HYPER)]
    t0 = time.perf_counter()
    with mlflow_env_restored():
        rc, out, err = run_hst(argv)
    assert rc == 0, f"hst run failed:\n{out}\n{err}"
    state = json.loads((root / "state.json").read_text())
    info = {"base": base, "root": root, "uri": uri, "argv": argv, "stdout": out,
            "stderr": err, "state": state, "wall_s": time.perf_counter() - t0,
            "dataset": root / "dataset", "models": root / "models",
            "report": root / "report"}
    _CACHE["job"] = info
    return info


def test_the_job_prints_the_report_the_ui_and_the_main_table(job):
    out = job["stdout"]
    html = job["report"] / "report.html"
    assert html.is_file() and (job["report"] / "report.md").is_file()
    assert f"report:    {html.resolve()}" in out
    assert f"MLflow UI: mlflow ui --backend-store-uri {job['uri']}" in out
    # the main table: one line per model and CTQ
    lines = [ln for ln in out.splitlines() if ln.strip().startswith(("rom ", "mlp ", "gp ",
                                                                    "hybrid "))]
    assert len(lines) == 4 * 4


def test_the_data_set_is_real_and_complete(job):
    import pandas as pd
    m = json.loads((job["dataset"] / "_manifest.json").read_text())
    assert m["n_designs"] == N_DESIGNS
    rows = pd.concat([pd.read_parquet(p) for p in sorted(job["dataset"].glob("batch-*.parquet"))])
    assert len(rows) == N_DESIGNS and rows["sample_id"].is_unique
    ok = rows[rows.status == "ok"]
    assert len(ok) >= 6, f"only {len(ok)} of {N_DESIGNS} designs ran through the full model"
    assert (ok["wall_s"] > 0.1).all()          # each one a real simulation


def test_a_second_run_reuses_everything(job):
    from mlflow import MlflowClient
    client = MlflowClient(job["uri"])
    exp = client.get_experiment_by_name("hst-surrogate")
    before = len(client.search_runs([exp.experiment_id], max_results=1000))
    files = {p: p.stat().st_mtime for p in job["dataset"].glob("batch-*.parquet")}
    rc, out, _ = run_hst(job["argv"])
    assert rc == 0 and "nothing changed" in out
    assert len(client.search_runs([exp.experiment_id], max_results=1000)) == before
    assert {p: p.stat().st_mtime for p in job["dataset"].glob("batch-*.parquet")} == files
    assert json.loads((job["dataset"] / "_manifest.json").read_text())["n_designs"] == N_DESIGNS


def test_bad_options_are_usage_errors(tmp_path, capsys):
    assert main(["run", "--root", str(tmp_path), "--n", "3"]) == 2
    err = capsys.readouterr().err
    assert "--n = 3" in err and "[8, 100000]" in err and "Traceback" not in err
    assert main(["run", "--root", str(tmp_path), "--tracking-uri", str(tmp_path / "mlruns")]) == 2
    err = capsys.readouterr().err
    assert "file store" in err and "sqlite:///" in err
    assert not (tmp_path / "dataset").exists()


def copy_job_models(job, dst: Path) -> Path:
    """A copy of the job's model directory (tests that must not touch the original)."""
    shutil.copytree(job["models"], dst)
    return dst


def champion_name(job) -> str:
    (name,) = job["state"]["champion"]
    return name


def load_local(job, name):
    from surrogate.registry import load_model
    return load_model(os.path.join(job["models"], name))
