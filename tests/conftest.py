import json
import os
import tempfile
import time

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# Tests never write into the project's own MLflow store: a throw-away SQLite store per
# session unless a test sets its own URI.
_MLFLOW_TMP = tempfile.mkdtemp(prefix="hst-test-mlflow-")
os.environ.setdefault("MLFLOW_TRACKING_URI", f"sqlite:///{_MLFLOW_TMP}/mlruns.db")


from helpers import N_DESIGNS, TINY_HYPER, _CACHE, mlflow_env_restored, run_hst  # noqa: E402


@pytest.fixture(autouse=True)
def no_mlflow_env_leak():
    with mlflow_env_restored():
        yield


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
