import json
import os
import tempfile
import time
from pathlib import Path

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
def job(tmp_path_factory, worker_id):
    """Everything one ``hst run`` made: paths, the store's URI, its output and state.

    Made once per test session: the first xdist worker that needs it runs the job (on
    both cores) in the directory all workers share, the others wait on its lock and read
    its record. (Made per worker, two concurrent jobs took 140-160 s where one takes 85.)
    Tests read the job; one that changes its files works on a copy (``copy_job_models``).
    """
    if "job" in _CACHE:
        return _CACHE["job"]
    from filelock import FileLock
    shared = tmp_path_factory.getbasetemp()
    if worker_id != "master":
        shared = shared.parent
    record = shared / "main_job.json"
    with FileLock(str(shared / "main_job.lock")):
        if record.exists():
            info = json.loads(record.read_text())
            for k in ("base", "root", "dataset", "models", "report"):
                info[k] = Path(info[k])
        else:
            info = _run_job(shared / "main_job")
            record.write_text(json.dumps({k: str(v) if isinstance(v, Path) else v
                                          for k, v in info.items()}))
    _CACHE["job"] = info
    return info


def _run_job(base: Path) -> dict:
    """``hst run`` on N_DESIGNS designs in ``base``, with its own SQLite store."""
    base.mkdir(parents=True, exist_ok=True)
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
    return info
