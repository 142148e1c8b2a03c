"""``hst serve`` (issue 16): the registered champion answers a design posted over HTTP
with the same CTQs the saved model predicts in-process, from a shell whose PATH does not
hold the project's environment."""
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from helpers import ROOT, champion_name, load_local, run_hst

STARTUP_S = 120.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def post(url: str, body: dict):
    req = urllib.request.Request(url, data=json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


@pytest.fixture
def server(job):
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MLFLOW_")}
    env["PATH"] = "/usr/bin:/bin"          # no activated environment, as a new user has
    proc = subprocess.Popen([sys.executable, "-m", "pipelines.cli", "serve", "--port",
                             str(port), "--tracking-uri", job["uri"]], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    t0 = time.monotonic()
    try:
        while True:
            if proc.poll() is not None:
                pytest.fail(f"hst serve exited {proc.returncode}:\n{proc.stdout.read().decode()}")
            try:
                urllib.request.urlopen(url + "/ping", timeout=2)
                break
            except (urllib.error.URLError, ConnectionError, OSError):
                if time.monotonic() - t0 > STARTUP_S:
                    pytest.fail("hst serve did not answer /ping in time")
                time.sleep(0.5)
        yield url
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def test_served_champion_answers_a_posted_design(job, server):
    model = load_local(job, champion_name(job))
    space = model.space_
    design = {d.name: 0.5 * (d.lo + d.hi) for d in space.dims}
    answer = post(server + "/invocations", {"dataframe_records": [design]})
    (row,) = answer["predictions"]
    import pandas as pd
    local = model.predict(pd.DataFrame([design], columns=space.names))
    for c in local.columns:
        assert np.isclose(row[c], local[c].iloc[0], rtol=1e-9, atol=0), c


def test_served_model_refuses_a_design_outside_its_space(job, server):
    model = load_local(job, champion_name(job))
    d0 = model.space_.dims[0]
    design = {d.name: 0.5 * (d.lo + d.hi) for d in model.space_.dims}
    design[d0.name] = d0.hi + 10 * (d0.hi - d0.lo)
    with pytest.raises(urllib.error.HTTPError) as info:
        post(server + "/invocations", {"dataframe_records": [design]})
    assert info.value.code == 400 and d0.name in info.value.read().decode()


def test_serve_names_a_missing_model(job):
    rc, _, err = run_hst(["serve", "--model", "@nosuchalias", "--tracking-uri", job["uri"]])
    assert rc == 2 and "@nosuchalias" in err and "not in the registry" in err
    rc, _, err = run_hst(["serve", "--port", "70000", "--tracking-uri", job["uri"]])
    assert rc == 2 and "--port = 70000" in err
