"""The registered champion answers a real HTTP request with its own predictions, served
both ways the README shows: ``hst serve`` from a shell with no activated environment, and
``mlflow models serve -m models:/hst-surrogate@champion`` from an activated one."""
import json
import os
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from helpers import champion_name, load_local, run_hst
from helpers import free_port, stop, venv_env, wait_http

CTQS = ["neutral_pressure_fn_psi", "neutral_pressure_rn_psi", "starting_torque_nm",
        "torque_ripple_pct"]


def post(url: str, doc: dict):
    req = urllib.request.Request(url, data=json.dumps(doc).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"{}")


def serve_argv(how: str, port: int, uri: str) -> tuple[list[str], dict]:
    """The two ways the README shows: ``hst serve`` from a shell with no activated
    environment (PATH without the venv), and ``mlflow models serve`` from an activated one."""
    if how == "hst serve":
        env = {k: v for k, v in os.environ.items() if not k.startswith("MLFLOW_")}
        env["PATH"] = "/usr/bin:/bin"
        return [sys.executable, "-m", "pipelines.cli", "serve", "--port", str(port),
                "--tracking-uri", uri], env
    return ([str(Path(sys.executable).parent / "mlflow"), "models", "serve", "-m",
             "models:/hst-surrogate@champion", "--env-manager", "local", "--host",
             "127.0.0.1", "-p", str(port)],
            venv_env(MLFLOW_TRACKING_URI=uri, MLFLOW_REGISTRY_URI=uri))


@pytest.fixture(scope="module", params=["hst serve", "mlflow models serve"])
def served(job, tmp_path_factory, request):
    tmp_path = tmp_path_factory.mktemp("serve")
    port = free_port()
    log = open(tmp_path / "serve.log", "w")
    argv, env = serve_argv(request.param, port, job["uri"])
    proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, env=env, cwd=str(tmp_path))
    try:
        wait_http(f"http://127.0.0.1:{port}/ping", proc, timeout=180)
        yield f"http://127.0.0.1:{port}"
    finally:
        stop(proc)
        log.close()


def test_served_champion_predicts_what_the_model_predicts(job, served):
    name = champion_name(job)
    model = load_local(job, name)
    rows = pd.concat([pd.read_parquet(f) for f in sorted(job["dataset"].glob("batch-*.parquet"))])
    X = rows[rows.status == "ok"][list(model.space_.names)].iloc[:5].reset_index(drop=True)
    split = X.to_dict(orient="split")
    split.pop("index")
    status, doc = post(f"{served}/invocations", {"dataframe_split": split})
    assert status == 200, doc
    got = pd.DataFrame(doc["predictions"])
    assert list(got.columns) == CTQS
    np.testing.assert_allclose(got[CTQS].to_numpy(), model.predict(X)[CTQS].to_numpy(),
                               rtol=1e-12)


def test_served_champion_refuses_designs_outside_its_space(job, served):
    model = load_local(job, champion_name(job))
    d = model.space_.dims[0]
    x = {n.name: (n.lo + n.hi) / 2 for n in model.space_.dims}
    x[d.name] = d.hi * 2
    status, doc = post(f"{served}/invocations",
                       {"dataframe_split": {"columns": list(x), "data": [list(x.values())]}})
    assert status >= 400
    assert d.name in doc.get("message", "") and f"{d.hi:g}" in doc["message"]


def test_serve_names_a_missing_model_and_a_bad_port(job):
    rc, _, err = run_hst(["serve", "--model", "@nosuchalias", "--tracking-uri", job["uri"]])
    assert rc == 2 and "@nosuchalias" in err and "not in the registry" in err
    rc, _, err = run_hst(["serve", "--port", "70000", "--tracking-uri", job["uri"]])
    assert rc == 2 and "--port = 70000 is out of range" in err
